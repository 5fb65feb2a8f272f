"""Trajectory files: TUM (``t tx ty tz qx qy qz qw``) and KITTI odometry poses (3x4 row-major).

TUM files are parsed by the data layer's :func:`sfmbench.data.tum_format.read_tum_file`
(one parser in the project). It is stricter than the benchmark's ``read_trajectory``: a line
with NaN or a zero quaternion is an InputError naming ``file:line`` where the script skips it
silently, and so are a repeated or decreasing stamp (the script sorts them and keeps the last
pose of a repeated one) unless ``StampPolicy.AS_EVALUATE_RPE`` asks for the script's reading,
which :attr:`Trajectory.note` then reports. KITTI pose and time files likewise by
:mod:`sfmbench.data.kitti_format`, the loader's parser (times strictly increasing). The metrics
take arrays.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..metrics.pose import StampPolicy

#: What a stamp error of ``sfmbench evaluate pose`` adds: the flag that reads as the script does.
AS_EVALUATE_RPE_HINT = ("--as-evaluate-rpe sorts them and keeps the last pose of a repeated stamp, as "
                        "evaluate_rpe.py does, and says so in the output")


@dataclass(frozen=True)
class Trajectory:
    """Timestamps (N,) seconds and world_from_cam poses (N, 4, 4), in file order."""

    stamps: np.ndarray
    poses: np.ndarray
    path: str
    #: what reading the file as evaluate_rpe.py changed (StampPolicy.AS_EVALUATE_RPE), else None
    note: str | None = None

    def __len__(self) -> int:
        return int(self.stamps.shape[0])


def read_tum_trajectory(path: str | Path, policy: StampPolicy = StampPolicy.STRICT) -> Trajectory:
    """Read a TUM trajectory file (world_from_cam poses; stamps strictly increasing, or sorted and
    unique as evaluate_rpe.py reads them under ``StampPolicy.AS_EVALUATE_RPE``)."""
    from ..data.tum_format import read_tum_file

    traj = read_tum_file(path, InputError, policy, AS_EVALUATE_RPE_HINT)
    if traj.stamps.shape[0] == 0:
        raise InputError(f"{path}: no poses found (expected lines 'timestamp tx ty tz qx qy qz qw')")
    return Trajectory(traj.stamps, traj.poses, str(path), traj.note())


def read_kitti_poses(path: str | Path, times: str | Path | None = None) -> Trajectory:
    """Read a KITTI odometry pose file (one 3x4 row-major world_from_cam per line), with
    :func:`sfmbench.data.kitti_format.read_kitti_poses` (the loader's parser: poses as printed, a
    3x3 block that is not a rotation refused at its line).

    Stamps come from ``times`` (KITTI ``times.txt``: one number per line, as many as poses)
    or, without it, the frame index 0..N-1 (so a delta in seconds means frames then).
    """
    from ..data.kitti_format import read_kitti_poses as _read_poses
    from ..data.kitti_format import read_kitti_times_lines

    poses = _read_poses(path, InputError)
    if poses.shape[0] == 0:
        raise InputError(f"{path}: no poses found (expected lines of 12 numbers)")
    if times is None:
        stamps = np.arange(poses.shape[0], dtype=np.float64)
    else:
        stamps, linenos = read_kitti_times_lines(times, InputError)
        if stamps.shape[0] != poses.shape[0]:
            raise InputError(f"{times}: {stamps.shape[0]} timestamps for {poses.shape[0]} poses in {path}")
        bad = np.nonzero(np.diff(stamps) <= 0)[0]
        if bad.size:
            k = int(bad[0]) + 1
            raise InputError(f"{times}:{linenos[k]}: timestamp {stamps[k]:.6f} does not follow line "
                             f"{linenos[k - 1]}'s {stamps[k - 1]:.6f} (expected strictly increasing times, one per pose)")
    return Trajectory(stamps, poses, str(path))
