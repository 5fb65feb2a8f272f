"""``sfmbench evaluate pose``: trajectory files -> :class:`sfmbench.metrics.pose.RpeResult`."""
from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..metrics import pose as pm
from .trajectory_io import Trajectory, read_kitti_poses, read_tum_trajectory

FORMATS = ("tum", "kitti")


def read_trajectory(path: str | Path, fmt: str, times: str | Path | None = None,
                    policy: pm.StampPolicy = pm.StampPolicy.STRICT) -> Trajectory:
    """A TUM or KITTI trajectory file (``times`` only for KITTI: one stamp per pose; ``policy``
    for TUM stamps, see :func:`sfmbench.evaluate.trajectory_io.read_tum_trajectory`)."""
    if fmt == "tum":
        if times is not None:
            raise InputError("--times applies to KITTI pose files; TUM files carry their own timestamps")
        return read_tum_trajectory(path, policy)
    if fmt == "kitti":
        return read_kitti_poses(path, times)
    raise InputError(f"unknown trajectory format {fmt!r}; expected one of {', '.join(FORMATS)}")


def evaluate_pose_files(
    gt: str | Path,
    est: str | Path,
    *,
    fmt: str = "tum",
    times: str | Path | None = None,
    delta: float = 1,
    delta_unit: str = "f",
    association: str = "tum",
    scale: str = "metric",
    max_pairs: int = 0,
    as_evaluate_rpe: bool = False,
    allow_partial: bool = False,
) -> tuple[pm.RpeResult, list[str]]:
    """(RPE of ``est`` against ``gt``, notes for the output); see sfmbench.metrics.pose for every rule.

    For KITTI files both trajectories get the stamps of ``times`` (or frame indices).
    ``as_evaluate_rpe``: TUM stamps read as evaluate_rpe.py does (sorted, a repeated stamp keeps
    its last pose; tum association only), noted with what it changed. ``allow_partial``: score an
    estimate covering less than ``MIN_TIME_COVERAGE`` of the ground truth's time span, noted.
    """
    try:
        unit = pm.DeltaUnit(delta_unit)
        assoc = pm.Association(association)
        scale_protocol = pm.ScaleProtocol(scale)
    except ValueError as exc:
        raise InputError(str(exc)) from exc
    policy = pm.StampPolicy.AS_EVALUATE_RPE if as_evaluate_rpe else pm.StampPolicy.STRICT
    if as_evaluate_rpe and (assoc is not pm.Association.TUM or fmt != "tum"):
        raise InputError("--as-evaluate-rpe reproduces evaluate_rpe.py's reading of TUM files: it needs --format tum "
                         "and --association tum")
    g = read_trajectory(gt, fmt, times, policy)
    e = read_trajectory(est, fmt, times, policy)
    result = pm.relative_pose_error(g.stamps, g.poses, e.stamps, e.poses, delta=delta, delta_unit=unit,
                                    association=assoc, scale=scale_protocol, max_pairs=max_pairs, stamps=policy,
                                    allow_partial=allow_partial)
    notes = [n for n in (g.note, e.note) if n]
    if result.partial:
        notes.append(f"partial: the estimate {est} covers {100 * result.coverage:.1f} % of the ground truth's time "
                     f"span (below {100 * pm.MIN_TIME_COVERAGE:g} %, scored on the overlap because of --allow-partial)")
    return result, notes


def evaluate_kitti_odometry_files(
    gt: str | Path, est: str | Path, *, fmt: str = "kitti", times: str | Path | None = None, scale: str = "metric"
) -> pm.KittiOdometryResult:
    """KITTI devkit segment errors of two trajectories with one pose per frame (same count)."""
    try:
        scale_protocol = pm.ScaleProtocol(scale)
    except ValueError as exc:
        raise InputError(str(exc)) from exc
    g = read_trajectory(gt, fmt, times)
    e = read_trajectory(est, fmt, times)
    return pm.kitti_odometry_errors(g.poses, e.poses, scale=scale_protocol)
