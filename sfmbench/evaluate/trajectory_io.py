"""Trajectory files: TUM (``t tx ty tz qx qy qz qw``) and KITTI odometry poses (3x4 row-major).

TUM files are parsed by the data layer's :func:`sfmbench.data.tum_format.read_tum_trajectory`
(one parser in the project). It is stricter than the benchmark's ``read_trajectory``: a line
with NaN or a zero quaternion is an InputError naming ``file:line`` where the script skips it
silently. KITTI pose files are parsed here. The metrics take arrays.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

KITTI_FIELDS = 12  # 3x4 row-major
#: Largest accepted ``max |R^T R - I|`` of a KITTI pose's 3x3 block (R read as printed). The
#: official ground truth is printed as ``%e`` (7 significant digits): rounding each entry of a
#: rotation by at most 5e-7 moves ``R^T R`` by at most about 2e-6, and 5 significant digits by
#: about 2e-5, both accepted. Files printed with 3 significant digits (and some with 4) are
#: refused, and so are a scale folded into R (``|s^2 - 1|`` above this) and blocks that are
#: not rotations at all: at this deviation the trace alone, from which the KITTI devkit takes
#: a rotation error, moves by as much as a good estimate's error over a segment.
KITTI_ROTATION_ORTHONORMALITY_TOL = 1e-4


@dataclass(frozen=True)
class Trajectory:
    """Timestamps (N,) seconds and world_from_cam poses (N, 4, 4), in file order."""

    stamps: np.ndarray
    poses: np.ndarray
    path: str

    def __len__(self) -> int:
        return int(self.stamps.shape[0])


def _numbers(path: Path, lineno: int, line: str) -> list[float]:
    try:
        return [float(v) for v in line.replace(",", " ").replace("\t", " ").split()]
    except ValueError as exc:
        raise InputError(f"{path}:{lineno}: not a list of numbers ({exc})") from exc


def _read_lines(path: str | Path) -> tuple[Path, list[str]]:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: trajectory file not found")
    try:
        return p, p.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: cannot read trajectory file ({exc})") from exc


def read_tum_trajectory(path: str | Path) -> Trajectory:
    """Read a TUM trajectory file (stamps in file order, world_from_cam poses)."""
    from ..data.tum_format import read_tum_trajectory as _read

    stamps, poses = _read(path, InputError)
    if stamps.shape[0] == 0:
        raise InputError(f"{path}: no poses found (expected lines 'timestamp tx ty tz qx qy qz qw')")
    return Trajectory(stamps, poses, str(path))


def _check_rotations(path: Path, linenos: list[int], R: np.ndarray) -> None:
    """InputError at the first line whose (3, 3) block of R (N, 3, 3) is not a rotation."""
    deviation = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.nonzero((deviation > KITTI_ROTATION_ORTHONORMALITY_TOL) | (det <= 0))[0]
    if bad.size == 0:
        return
    k = int(bad[0])
    if deviation[k] > KITTI_ROTATION_ORTHONORMALITY_TOL:
        raise InputError(f"{path}:{linenos[k]}: the 3x3 block is not a rotation: max |R^T R - I| = {deviation[k]:.3g} "
                         f"> {KITTI_ROTATION_ORTHONORMALITY_TOL:g} (print poses with at least 5 significant digits, "
                         "as the ground truth's %e; a scale belongs in the translation)")
    raise InputError(f"{path}:{linenos[k]}: the 3x3 block is a reflection (det {det[k]:.6g}), not a rotation")


def read_kitti_poses(path: str | Path, times: str | Path | None = None) -> Trajectory:
    """Read a KITTI odometry pose file (one 3x4 row-major world_from_cam per line).

    Stamps come from ``times`` (KITTI ``times.txt``: one number per line, as many as poses)
    or, without it, the frame index 0..N-1 (so a delta in seconds means frames then).

    The poses are returned as printed (not re-orthonormalised: the metrics reproduce tools
    that read them so). A line whose 3x3 block is not a rotation, ``max |R^T R - I|`` above
    :data:`KITTI_ROTATION_ORTHONORMALITY_TOL` or ``det R <= 0`` (a reflection), is an
    InputError naming ``file:line``.
    """
    p, lines = _read_lines(path)
    rows, linenos = [], []
    for lineno, line in enumerate(lines, 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        vals = _numbers(p, lineno, line)
        if len(vals) != KITTI_FIELDS:
            raise InputError(f"{p}:{lineno}: expected {KITTI_FIELDS} values (a 3x4 pose, row-major), got {len(vals)}")
        rows.append(vals)
        linenos.append(lineno)
    if not rows:
        raise InputError(f"{p}: no poses found (expected lines of 12 numbers)")
    arr = np.array(rows, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        bad = linenos[int(np.nonzero(~np.all(np.isfinite(arr), axis=1))[0][0])]
        raise InputError(f"{p}:{bad}: NaN or infinite values in the pose")
    poses = np.zeros((arr.shape[0], 4, 4))
    poses[:, :3, :] = arr.reshape(-1, 3, 4)
    poses[:, 3, 3] = 1.0
    _check_rotations(p, linenos, poses[:, :3, :3])
    if times is None:
        stamps = np.arange(arr.shape[0], dtype=np.float64)
    else:
        tp, tlines = _read_lines(times)
        vals = []
        for lineno, line in enumerate(tlines, 1):
            if line.strip():
                v = _numbers(tp, lineno, line)
                if len(v) != 1:
                    raise InputError(f"{tp}:{lineno}: expected one timestamp per line, got {len(v)} values")
                vals.append(v[0])
        if len(vals) != arr.shape[0]:
            raise InputError(f"{tp}: {len(vals)} timestamps for {arr.shape[0]} poses in {p}")
        stamps = np.array(vals, dtype=np.float64)
    return Trajectory(stamps, poses, str(p))
