"""Trajectory files: TUM (``t tx ty tz qx qy qz qw``) and KITTI odometry poses (3x4 row-major).

TUM files are parsed by the data layer's :func:`sfmbench.data.tum_format.read_tum_trajectory`
(one parser in the project). It is stricter than the benchmark's ``read_trajectory``: a line
with NaN or a zero quaternion is an InputError naming ``file:line`` where the script skips it
silently. KITTI pose and time files likewise by :mod:`sfmbench.data.kitti_format`, the loader's
parser. The metrics take arrays.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class Trajectory:
    """Timestamps (N,) seconds and world_from_cam poses (N, 4, 4), in file order."""

    stamps: np.ndarray
    poses: np.ndarray
    path: str

    def __len__(self) -> int:
        return int(self.stamps.shape[0])


def read_tum_trajectory(path: str | Path) -> Trajectory:
    """Read a TUM trajectory file (stamps in file order, world_from_cam poses)."""
    from ..data.tum_format import read_tum_trajectory as _read

    stamps, poses = _read(path, InputError)
    if stamps.shape[0] == 0:
        raise InputError(f"{path}: no poses found (expected lines 'timestamp tx ty tz qx qy qz qw')")
    return Trajectory(stamps, poses, str(path))


def read_kitti_poses(path: str | Path, times: str | Path | None = None) -> Trajectory:
    """Read a KITTI odometry pose file (one 3x4 row-major world_from_cam per line), with
    :func:`sfmbench.data.kitti_format.read_kitti_poses` (the loader's parser: poses as printed, a
    3x3 block that is not a rotation refused at its line).

    Stamps come from ``times`` (KITTI ``times.txt``: one number per line, as many as poses)
    or, without it, the frame index 0..N-1 (so a delta in seconds means frames then).
    """
    from ..data.kitti_format import read_kitti_poses as _read_poses
    from ..data.kitti_format import read_kitti_times

    poses = _read_poses(path, InputError)
    if poses.shape[0] == 0:
        raise InputError(f"{path}: no poses found (expected lines of 12 numbers)")
    if times is None:
        stamps = np.arange(poses.shape[0], dtype=np.float64)
    else:
        stamps = read_kitti_times(times, InputError)
        if stamps.shape[0] != poses.shape[0]:
            raise InputError(f"{times}: {stamps.shape[0]} timestamps for {poses.shape[0]} poses in {path}")
    return Trajectory(stamps, poses, str(path))
