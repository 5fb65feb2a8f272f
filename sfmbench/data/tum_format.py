"""TUM trajectory files: one pose a line, ``timestamp tx ty tz qx qy qz qw``.

The pose is ``world_from_cam`` (the camera's position and orientation in the world, the
quaternion scalar-last). Lines starting with ``#`` and blank lines are skipped; commas and
tabs count as spaces (as the benchmark's tools read them). A malformed line raises
:class:`~sfmbench.errors.InputError` naming ``file:line`` (or the error class the caller
asks for, e.g. DatasetError for a dataset's ``groundtruth.txt``): a wrong number of fields, a
value that is not a number, NaN or inf, a quaternion whose norm is further than
:data:`QUAT_NORM_TOL` from 1.

Stamps (:class:`~sfmbench.metrics.pose.StampPolicy`): ``STRICT`` (default) wants them strictly
increasing, and a repeated or decreasing stamp is an error at its line; ``AS_EVALUATE_RPE``
reads them as the benchmark's ``evaluate_rpe.py`` does (a dict keyed by stamp: sorted, a
repeated stamp keeps the pose of its last line), and :class:`TumTrajectory` counts what that
changed, for the note that must go with the number.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, SfmbenchError
from ..geometry.transforms import make_se3, quat_to_rotmat, rotmat_to_quat
from ..io.atomic import write_text
from ..metrics.pose import StampPolicy, sort_unique_keep_last, stamp_order_problem

FIELDS = 8                     # t, tx, ty, tz, qx, qy, qz, qw
MIN_QUAT_NORM = 1e-9
#: Largest accepted ``| |q| - 1 |``. A unit quaternion printed with d decimals is off by at most
#: 10^-d (four rounding errors of 0.5 * 10^-d), so any file printed with 2 or more decimals
#: passes (the TUM ground truth has 4); a norm further off is not a rounded unit quaternion
#: (other fields in those columns, Euler angles, a scale folded in) and normalising it would hide that.
QUAT_NORM_TOL = 1e-2


@dataclass(frozen=True)
class TumTrajectory:
    """A TUM trajectory as read: ``stamps`` (N,) seconds and ``poses`` (N, 4, 4) world_from_cam
    in file order (``STRICT``) or sorted and unique (``AS_EVALUATE_RPE``, which also counts the
    lines it dropped as ``repeated`` and the lines whose stamp fell below the previous line's
    as ``out_of_order``)."""

    stamps: np.ndarray
    poses: np.ndarray
    source: str
    policy: StampPolicy = StampPolicy.STRICT
    repeated: int = 0
    out_of_order: int = 0

    def note(self) -> str | None:
        """What reading as evaluate_rpe.py changed, for the output (None under STRICT)."""
        if self.policy is StampPolicy.STRICT:
            return None
        return (f"{self.source} read as evaluate_rpe.py does (stamps sorted, a repeated stamp keeps its last "
                f"line): {self.repeated} repeated-stamp line(s) dropped, {self.out_of_order} line(s) out of order")


def parse_tum_text(text: str, source: str, error: type[SfmbenchError] = InputError,
                   policy: StampPolicy = StampPolicy.STRICT, hint: str = "") -> TumTrajectory:
    """Parse TUM trajectory text (see the module docstring); ``hint`` ends a stamp error (how to
    ask for the script's reading where the caller offers it)."""
    stamps, rows, linenos = [], [], []
    for no, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        tokens = stripped.replace(",", " ").replace("\t", " ").split()
        if len(tokens) != FIELDS:
            raise error(f"{source}:{no}: expected {FIELDS} numbers 'timestamp tx ty tz qx qy qz qw', got {len(tokens)}")
        try:
            values = [float(v) for v in tokens]
        except ValueError:
            raise error(f"{source}:{no}: expected numbers 'timestamp tx ty tz qx qy qz qw', got {stripped!r}") from None
        if not all(np.isfinite(values)):
            raise error(f"{source}:{no}: NaN or inf in {stripped!r}")
        norm = float(np.linalg.norm(values[4:]))
        if norm < MIN_QUAT_NORM:
            raise error(f"{source}:{no}: zero quaternion (qx qy qz qw)")
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise error(f"{source}:{no}: quaternion (qx qy qz qw) has norm {norm:.6g}, expected 1 within "
                        f"{QUAT_NORM_TOL:g} (a unit quaternion, scalar last: 'timestamp tx ty tz qx qy qz qw')")
        stamps.append(values[0])
        rows.append(values[1:])
        linenos.append(no)
    t = np.asarray(stamps, dtype=np.float64)
    if not rows:
        return TumTrajectory(t.reshape(0), np.zeros((0, 4, 4)), source, policy)
    arr = np.asarray(rows, dtype=np.float64)
    poses = make_se3(quat_to_rotmat(arr[:, 3:7]), arr[:, 0:3])
    if policy is StampPolicy.STRICT:
        problem = stamp_order_problem(t)
        if problem:
            k = problem[0]
            earlier = np.nonzero(t[:k] == t[k])[0]
            what = (f"repeats line {linenos[int(earlier[0])]}" if earlier.size else
                    f"is earlier than line {linenos[k - 1]}'s {t[k - 1]:.6f}")
            raise error(f"{source}:{linenos[k]}: timestamp {t[k]:.6f} {what} (expected strictly increasing "
                        f"timestamps{'; ' + hint if hint else ''})")
        return TumTrajectory(t, poses, source, policy)
    sorted_stamps, sorted_poses = sort_unique_keep_last(t, poses)
    return TumTrajectory(sorted_stamps, sorted_poses, source, policy, repeated=int(t.size - sorted_stamps.size),
                         out_of_order=int(np.sum(np.diff(t) < 0)))


def parse_tum_lines(text: str, source: str, error: type[SfmbenchError] = InputError) -> tuple[np.ndarray, np.ndarray]:
    """Parse TUM trajectory text with strictly increasing stamps -> (timestamps N float64,
    world_from_cam Nx4x4 float64)."""
    traj = parse_tum_text(text, source, error)
    return traj.stamps, traj.poses


def read_tum_file(path: str | Path, error: type[SfmbenchError] = InputError,
                  policy: StampPolicy = StampPolicy.STRICT, hint: str = "") -> TumTrajectory:
    """Read a TUM trajectory file (:func:`parse_tum_text`)."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: trajectory file not found")
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc})") from exc
    return parse_tum_text(text, str(path), error, policy, hint)


def read_tum_trajectory(path: str | Path, error: type[SfmbenchError] = InputError) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory file with strictly increasing stamps -> (timestamps N float64
    seconds, world_from_cam Nx4x4)."""
    traj = read_tum_file(path, error)
    return traj.stamps, traj.poses


def format_tum_lines(timestamps: np.ndarray, world_from_cam: np.ndarray) -> str:
    """(N timestamps, Nx4x4 poses) -> TUM text (quaternions with qw >= 0, 9 significant decimals)."""
    t = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    poses = np.asarray(world_from_cam, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or poses.shape[0] != t.shape[0]:
        raise ValueError(f"expected N timestamps and Nx4x4 poses, got {t.shape} and {poses.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(poses))):
        raise ValueError("timestamps and poses must be finite")
    lines = []
    if t.shape[0]:
        q = rotmat_to_quat(poses[:, :3, :3])
        for ti, pose, qi in zip(t, poses, q):
            vals = [*pose[:3, 3], *qi]
            lines.append(f"{ti:.9f} " + " ".join(f"{v:.12f}" for v in vals))
    return "# timestamp tx ty tz qx qy qz qw\n" + "".join(line + "\n" for line in lines)


def write_tum_trajectory(path: str | Path, timestamps: np.ndarray, world_from_cam: np.ndarray) -> None:
    """Write a TUM trajectory file atomically."""
    write_text(path, format_tum_lines(timestamps, world_from_cam))
