"""KITTI odometry pose and time files: ``poses/NN.txt`` (12 numbers a line, the row-major 3x4
``world_from_cam0``) and ``times.txt`` (one timestamp in seconds a line).

One parser for the dataset loader (ground truth, errors as :class:`~sfmbench.errors.DatasetError`)
and ``sfmbench evaluate pose --format kitti`` (estimates, :class:`~sfmbench.errors.InputError`).
Blank lines and lines starting with ``#`` are skipped; commas and tabs count as spaces. Poses
are returned as printed (not re-orthonormalised: the metrics reproduce tools that read them
so), but a 3x3 block that is not a rotation is refused at its line.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError, SfmbenchError

POSE_FIELDS = 12  # 3x4 row-major
#: Largest accepted ``max |R^T R - I|`` of a pose's 3x3 block (R read as printed). The official
#: ground truth is printed as ``%e`` (7 significant digits): rounding each entry of a rotation by
#: at most 5e-7 moves ``R^T R`` by at most about 2e-6, and 5 significant digits by about 2e-5,
#: both accepted. Files printed with 3 significant digits (and some with 4) are refused, and so
#: are a scale folded into R (``|s^2 - 1|`` above this) and blocks that are not rotations at all:
#: at this deviation the trace alone, from which the KITTI devkit takes a rotation error, moves by
#: as much as a good estimate's error over a segment.
ROTATION_ORTHONORMALITY_TOL = 1e-4


def _read_text(path: Path, error: type[SfmbenchError]) -> str:
    if not path.is_file():
        raise error(f"{path}: file not found")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read ({exc})") from exc


def _number_lines(path: Path, error: type[SfmbenchError], count: int, what: str) -> tuple[np.ndarray, list[int]]:
    """(rows x count float64, their 1-based line numbers) of a file of ``count`` numbers a line."""
    rows, linenos = [], []
    for no, line in enumerate(_read_text(path, error).splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        try:
            vals = [float(v) for v in stripped.replace(",", " ").replace("\t", " ").split()]
        except ValueError:
            raise error(f"{path}:{no}: expected {what}, got {stripped!r}") from None
        if len(vals) != count:
            raise error(f"{path}:{no}: expected {what}, got {len(vals)} values")
        if not np.all(np.isfinite(vals)):
            raise error(f"{path}:{no}: NaN or infinite values, expected {what}")
        rows.append(vals)
        linenos.append(no)
    return np.asarray(rows, dtype=np.float64).reshape(-1, count), linenos


def check_rotations(path: Path, linenos: list[int], R: np.ndarray, error: type[SfmbenchError] = InputError) -> None:
    """``error`` at the first line whose 3x3 block of ``R`` (N, 3, 3) is not a rotation:
    ``max |R^T R - I|`` above :data:`ROTATION_ORTHONORMALITY_TOL`, or ``det R <= 0``."""
    if R.shape[0] == 0:
        return
    deviation = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.nonzero((deviation > ROTATION_ORTHONORMALITY_TOL) | (det <= 0))[0]
    if bad.size == 0:
        return
    k = int(bad[0])
    if deviation[k] > ROTATION_ORTHONORMALITY_TOL:
        raise error(f"{path}:{linenos[k]}: the 3x3 block is not a rotation: max |R^T R - I| = {deviation[k]:.3g} "
                    f"> {ROTATION_ORTHONORMALITY_TOL:g} (print poses with at least 5 significant digits, "
                    "as the ground truth's %e; a scale belongs in the translation)")
    raise error(f"{path}:{linenos[k]}: the 3x3 block is a reflection (det {det[k]:.6g}), not a rotation")


def read_kitti_poses(path: str | Path, error: type[SfmbenchError] = InputError) -> np.ndarray:
    """A KITTI pose file -> (N, 4, 4) float64 poses as printed (rotation blocks checked)."""
    path = Path(path)
    rows, linenos = _number_lines(path, error, POSE_FIELDS, f"{POSE_FIELDS} numbers (a 3x4 pose, row-major)")
    poses = np.tile(np.eye(4), (rows.shape[0], 1, 1))
    poses[:, :3, :] = rows.reshape(-1, 3, 4)
    check_rotations(path, linenos, poses[:, :3, :3], error)
    return poses


def read_kitti_times(path: str | Path, error: type[SfmbenchError] = InputError) -> np.ndarray:
    """``times.txt`` -> (N,) float64 seconds."""
    return read_kitti_times_lines(path, error)[0]


def read_kitti_times_lines(path: str | Path, error: type[SfmbenchError] = InputError) -> tuple[np.ndarray, list[int]]:
    """``times.txt`` -> ((N,) float64 seconds, their 1-based line numbers)."""
    rows, linenos = _number_lines(Path(path), error, 1, "one timestamp in seconds")
    return rows[:, 0], linenos
