"""Pose metrics: relative pose error (RPE), absolute trajectory error (ATE), KITTI odometry errors.

Pure numpy functions on arrays; trajectory files are read in ``sfmbench.evaluate``.
Poses are ``world_from_cam`` 4x4 matrices (camera-to-world, as TUM and KITTI files store
them): ``Q`` ground truth, ``P`` estimate. Translations in metres, angles in degrees unless
a name says otherwise. Rotation angle of a rotation R: ``arccos(clip((trace(R) - 1) / 2, -1, 1))``.

Relative pose error
-------------------
For a pair of estimated poses (i, j), with ``A = Q_i^-1 Q_j`` (ground-truth motion) and
``B = P_i^-1 P_j`` (estimated motion), the error transform is

* ``ErrorForm.PAPER``: ``E = A^-1 B = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`` (Sturm et al., IROS 2012,
  eq. 2; evo's ``RPE.rpe_base``). ``|t(E)| = |t_B - t_A|``.
* ``ErrorForm.TUM_SCRIPT``: ``E = B A^-1 = (P_j^-1 P_i)^-1 (Q_j^-1 Q_i)``, what the benchmark's
  ``evaluate_rpe.py`` computes (``ominus(ominus(est_1, est_0), ominus(gt_1, gt_0))`` with
  ``ominus(a, b) = a^-1 b``). ``|t(E)| = |t_B - R_B R_A^T t_A|``.

The two are conjugate (``B A^-1 = B (A^-1 B) B^-1``): the rotation angle is identical, the
translation differs by the rotation of the estimated motion acting on the ground-truth one
(sub-millimetre frame to frame on TUM, larger for large deltas). ``Association.TUM`` uses
``TUM_SCRIPT`` so that it reproduces the script; ``Association.EVO`` is evo's own code (PAPER).

Timestamps and coverage (checked before any pair is formed, both associations)
---------------------------------------------------------------------------
* ``StampPolicy.STRICT`` (default): each trajectory's stamps must increase strictly; a repeated
  or decreasing stamp is an error (a file with a duplicated stamp otherwise scores whichever
  pose the repair keeps). ``StampPolicy.AS_EVALUATE_RPE`` (TUM association only) does what the
  script does: stamps sorted and made unique, a repeated stamp keeping its last pose (the
  script keys a dict by stamp); the result says so.
* Coverage (:func:`time_coverage`): the fraction of the ground truth's time span that the
  estimate's span overlaps, ``|[e_first, e_last] & [g_first, g_last]| / (g_last - g_first)``.
  Below :data:`MIN_TIME_COVERAGE` the estimate is refused (an estimate that lost track after a
  third of the sequence would be scored on the part it kept) unless ``allow_partial``, which the
  result reports (``partial``). The coverage is in every result.

Association (how pairs are formed)
----------------------------------
* ``Association.TUM`` (evaluate_rpe.py, ``--fixed_delta``, offset 0, scale 1):
  stamps strictly increasing (or repaired as the script, above). ``index_est`` is the sorted estimated stamps (unit
  seconds) or ``0..M-1`` (unit frames). For each estimated index i,
  ``j = find_closest_index(index_est, index_est[i] + delta)`` and the pair (i, j) is kept unless
  ``j == M - 1`` (so the last estimated pose never ends a pair; with delta = 1 frame there are
  M - 2 pairs). Each estimated stamp is matched to the closest ground-truth stamp
  (``find_closest_index``, the script's binary search); a pair is dropped when either match is
  more than twice the median ground-truth stamp interval away. Fewer than 2 overlapping stamps,
  or fewer than 2 pairs, is an error (the script raises too). ``max_pairs``: 0 keeps all
  pairs (the script's default of 10000 only matters above 10001 poses; set it to 10000 to get
  the script's ``random.sample`` with ``random.seed(0)``).
* ``Association.EVO``: ``evo.core.sync.associate_trajectories`` (nearest stamp within
  ``max_diff``, default 0.01 s, as ``evo_rpe``) then ``evo.core.metrics.RPE`` with
  ``delta`` frames, consecutive (non-overlapping) pairs ``(0, d), (d, 2d), ...`` as evo's
  default ``all_pairs=False``. Seconds are not an evo delta unit: asking for them is an error.

Statistics (both modes): rmse = sqrt(mean(e^2)), mean, median, std (population, ddof = 0),
min, max over the pairs, translation in metres and rotation in degrees. (The script prints
``rotational_error.median`` in radians by mistake; we report degrees everywhere.)

Inverses and precision, per path (each reproduces its reference tool)
-------------------------------------------------------------------
Pose files hold rotations orthonormal only to their printed digits (the KITTI ground truth
is printed as ``%e``); for such a matrix the transpose is not the inverse, and the trace of
an error transform, hence a small rotation angle, moves with the choice. So each path makes
the choice of the tool it reproduces:

* ``kitti_odometry_errors`` (the KITTI devkit's evaluate_odometry.cpp): general inverse
  (``np.linalg.inv``; the devkit's Gauss-Jordan ``Matrix::inv``), matrices in float64, the
  distances, the trace term, the translation norm, the per-segment errors and their means in
  float32, as the devkit declares them (details in its docstring).
* ``Association.TUM`` / ``ErrorForm.TUM_SCRIPT`` (evaluate_rpe.py): general inverse, as the
  script's ``ominus(a, b) = dot(inv(a), b)``; float64 throughout, as the script (its angle
  ``arccos(min(1, max(-1, (trace(R) - 1) / 2)))``, its distance the translation norm). Its
  ``transform44`` builds rotations from normalised quaternions, orthonormal to float64
  rounding, where the two inverses agree; the general one is used so that any input gives
  the script's number.
* ``Association.EVO``: evo's own code, nothing of ours: ``lie_algebra.relative_se3`` with the
  rigid ``se3_inverse`` (``R^T``), the angle from ``so3_log`` (scipy's ``Rotation.from_matrix``,
  which projects onto a rotation; evo refuses a matrix with ``|R^T R - I| > 1e-6``), float64.
* ``ErrorForm.PAPER`` in ``pair_errors`` / ``relative_pose_error_indexed`` (the harness's
  frame-to-frame RPE, and TUM pairs with the paper's composition): the rigid inverse, as evo's
  ``relative_se3`` whose formula (Sturm et al., eq. 2) it is; float64. The harness scores
  predictions chained from ``cam1_from_cam0`` with ``se3_inverse``, rigid by construction,
  against loader ground truth, which from KITTI pose files is orthonormal only to the
  printed digits: there PAPER gives evo's number on the same poses, and a suite with
  ``Association.TUM`` gets ``ErrorForm.TUM_SCRIPT`` and the general inverse as above.
* Umeyama / Sim(3) (``umeyama``, ``apply_sim3``, ``ScaleProtocol.SIM3``, ATE): positions only,
  SVD in float64, no inverse of a pose; ``apply_sim3`` left-multiplies each pose, so the
  rotation blocks keep whatever orthonormality they had.

Scale protocols (monocular estimates have no metric scale), applied before scoring
-------------------------------------------------------------------------------
* ``ScaleProtocol.METRIC``: poses scored as given.
* ``ScaleProtocol.PER_PAIR_GT_NORM``: for each pair the estimated motion's translation is
  rescaled to the ground-truth motion's length, ``t_B <- t_B * |t_A| / |t_B|`` (left at zero
  when ``|t_B| < 1e-12``): only the direction of translation and the rotation are scored.
* ``ScaleProtocol.SIM3``: the estimated trajectory is first aligned to the ground truth by the
  Umeyama Sim(3) fit of the associated positions, ``P <- S P`` (with scale applied to
  translations); RPE is invariant to the rigid part, so this fixes the global scale only.
"""
from __future__ import annotations

import enum
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sfmbench.errors import InputError

# --- named constants -------------------------------------------------------------------------

#: evaluate_rpe.py drops a pair when a ground-truth match is further than this many median
#: ground-truth intervals from the estimated stamp.
TUM_MAX_GT_GAP_IN_MEDIAN_INTERVALS = 2.0
#: evo_rpe's default association tolerance (seconds).
EVO_DEFAULT_MAX_DIFF_S = 0.01
#: Below this translation length (metres) PER_PAIR_GT_NORM leaves the estimated motion at zero.
MIN_TRANSLATION_FOR_RESCALE_M = 1e-12
#: KITTI odometry devkit (evaluate_odometry.cpp): segment lengths (m) and first-frame step.
KITTI_SEGMENT_LENGTHS_M = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
KITTI_STEP_FRAMES = 10
#: The devkit's ``0.5`` in ``d = 0.5 * (a + b + c - 1.0)`` (cos of the angle from the trace).
KITTI_HALF = 0.5
#: Singular values of the cross-covariance below this fraction of the largest count as zero.
UMEYAMA_RANK_TOL = 1e-12
#: The script reads at least two overlapping stamps and two pairs before it gives a number.
MIN_MATCHES = 2
#: Least fraction of the ground truth's time span an estimate must overlap (:func:`time_coverage`)
#: to be scored without ``allow_partial``. TUM's motion capture starts before the camera (the
#: estimate of a tracker that followed every frame does not begin at the ground truth's first
#: stamp), so 1 would refuse complete estimates; a third or a half of the span is refused.
MIN_TIME_COVERAGE = 0.75


class Association(enum.Enum):
    TUM = "tum"
    EVO = "evo"


class DeltaUnit(enum.Enum):
    FRAMES = "f"
    SECONDS = "s"


class ScaleProtocol(enum.Enum):
    METRIC = "metric"
    PER_PAIR_GT_NORM = "per_pair_gt_norm"
    SIM3 = "sim3"


class StampPolicy(enum.Enum):
    """How a trajectory's timestamps must run (see the module docstring)."""

    STRICT = "strict"                    # strictly increasing, else an error
    AS_EVALUATE_RPE = "as_evaluate_rpe"  # sorted, a repeated stamp keeps its last pose (the script's dict)


class ErrorForm(enum.Enum):
    PAPER = "paper"  # E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)
    TUM_SCRIPT = "tum_script"  # E = (P_j^-1 P_i)^-1 (Q_j^-1 Q_i)


class Alignment(enum.Enum):
    NONE = "none"
    SE3 = "se3"
    SIM3 = "sim3"


# --- small numeric helpers -------------------------------------------------------------------


def _as_poses(name: str, poses: Any) -> np.ndarray:
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise InputError(f"{name}: expected Nx4x4 pose matrices, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: poses contain NaN or inf")
    return arr


def _as_stamps(name: str, stamps: Any, n: int) -> np.ndarray:
    arr = np.asarray(stamps, dtype=np.float64)
    if arr.shape != (n,):
        raise InputError(f"{name}: expected {n} timestamps, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: timestamps contain NaN or inf")
    return arr


def stamp_order_problem(stamps: Any) -> tuple[int, str] | None:
    """(index, what) of the first of N stamps (seconds, file order) that does not increase
    strictly over the one before it, or None when all do."""
    s = np.asarray(stamps, dtype=np.float64).reshape(-1)
    bad = np.nonzero(np.diff(s) <= 0)[0]
    if bad.size == 0:
        return None
    k = int(bad[0]) + 1
    earlier = np.nonzero(s[:k] == s[k])[0]
    if earlier.size:
        return k, f"timestamp {s[k]:.6f} repeats the one at index {int(earlier[0])}"
    return k, f"timestamp {s[k]:.6f} is earlier than the one before it ({s[k - 1]:.6f})"


def time_coverage(gt_stamps: Any, est_stamps: Any) -> float:
    """Fraction in [0, 1] of the ground truth's time span ``[min, max]`` that the estimate's span
    overlaps; stamps (N,), (M,) seconds, any order. A ground truth spanning no time is an error."""
    g = np.asarray(gt_stamps, dtype=np.float64).reshape(-1)
    e = np.asarray(est_stamps, dtype=np.float64).reshape(-1)
    if g.size == 0 or e.size == 0:
        raise InputError("time_coverage: empty trajectory")
    span = float(g.max() - g.min())
    if not span > 0:
        raise InputError(f"the ground truth spans no time (all {g.size} stamps at {g[0]:.6f})")
    overlap = min(float(e.max()), float(g.max())) - max(float(e.min()), float(g.min()))
    return float(np.clip(overlap / span, 0.0, 1.0))


def _inv(T: np.ndarray) -> np.ndarray:
    """Rigid inverse of ...x4x4 transforms, ``[R^T, -R^T t]`` (evo's ``se3_inverse``): exact only
    where R is orthonormal (a similarity with its scale in the translation only is fine)."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def _inv_general(T: np.ndarray) -> np.ndarray:
    """General inverse of ...x4x4 matrices (``np.linalg.inv``: LU with partial pivoting).

    What the KITTI devkit (``Matrix::inv``, Gauss-Jordan) and evaluate_rpe.py
    (``numpy.linalg.inv``) use: exact for a pose whose rotation block is orthonormal only to
    the digits printed in its file, where the transpose is not the inverse.
    """
    try:
        return np.linalg.inv(T)
    except np.linalg.LinAlgError as exc:
        raise InputError(f"a pose matrix is singular and has no inverse ({exc})") from exc


def rotation_angle_deg(R: np.ndarray) -> np.ndarray:
    """...x3x3 -> ... angles in degrees, arccos(clip((trace - 1) / 2, -1, 1))."""
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def translation_direction_error_deg(gt_motion: np.ndarray, est_motion: np.ndarray) -> np.ndarray:
    """Angle (degrees) between the translations of ground-truth and estimated relative motions.

    ``gt_motion``, ``est_motion``: ...x4x4 relative motions of the same pairs (e.g.
    ``cam1_from_cam0``), or ...x3 translations. Angle ``arccos(clip(t_gt . t_est / (|t_gt|
    |t_est|), -1, 1))``: independent of scale, so it scores the direction of an up-to-scale
    estimate. NaN where either translation is shorter than ``MIN_TRANSLATION_FOR_RESCALE_M``.
    """
    a, b = np.asarray(gt_motion, np.float64), np.asarray(est_motion, np.float64)
    if a.shape != b.shape or (a.shape[-2:] != (4, 4) and a.shape[-1:] != (3,)):
        raise ValueError(f"expected matching ...x4x4 motions or ...x3 translations, got {a.shape} and {b.shape}")
    if a.shape[-2:] == (4, 4):
        a, b = a[..., :3, 3], b[..., :3, 3]
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    ok = (na >= MIN_TRANSLATION_FOR_RESCALE_M) & (nb >= MIN_TRANSLATION_FOR_RESCALE_M)
    cos = np.sum(a * b, axis=-1) / np.where(ok, na * nb, 1.0)
    return np.where(ok, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), np.nan)


@dataclass(frozen=True)
class Stats:
    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float

    @staticmethod
    def of(values: np.ndarray) -> "Stats":
        v = np.asarray(values, dtype=np.float64)
        if v.size == 0:
            return Stats(*(math.nan,) * 6)
        return Stats(
            rmse=float(np.sqrt(np.dot(v, v) / v.size)),
            mean=float(np.mean(v)),
            median=float(np.median(v)),
            std=float(np.std(v)),
            min=float(np.min(v)),
            max=float(np.max(v)),
        )

    def to_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in ("rmse", "mean", "median", "std", "min", "max")}


# --- Umeyama ---------------------------------------------------------------------------------


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares (R, t, s) with ``dst ~ s R src + t`` (Umeyama, PAMI 1991).

    Args: src, dst (N, 3) corresponding points, N >= 3 and not collinear (for a unique R).
    Returns: R (3, 3) proper rotation, t (3,), s (float; 1.0 when ``with_scale`` is False).
    """
    x = np.asarray(src, dtype=np.float64)
    y = np.asarray(dst, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape != y.shape:
        raise InputError(f"umeyama: expected two Nx3 arrays of equal shape, got {x.shape} and {y.shape}")
    if x.shape[0] < 3:
        raise InputError(f"umeyama: need at least 3 corresponding positions, got {x.shape[0]}")
    mx, my = x.mean(0), y.mean(0)
    xc, yc = x - mx, y - my
    n = x.shape[0]
    cov = yc.T @ xc / n
    U, d, Vt = np.linalg.svd(cov)
    if np.count_nonzero(d > UMEYAMA_RANK_TOL * max(d[0], np.finfo(float).tiny)) < 2:
        raise InputError("umeyama: positions are collinear or identical; the alignment rotation is not unique")
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    var_x = np.mean(np.sum(xc**2, axis=1))
    if with_scale:
        if var_x <= 0:
            raise InputError("umeyama: source positions are all identical; scale is undefined")
        s = float(np.trace(np.diag(d) @ S) / var_x)
    else:
        s = 1.0
    t = my - s * R @ mx
    return R, t, s


def apply_sim3(poses: np.ndarray, R: np.ndarray, t: np.ndarray, s: float) -> np.ndarray:
    """Left-multiply Nx4x4 poses by the similarity (s, R, t): rotation R @ R_i, position s R p_i + t."""
    out = np.array(poses, dtype=np.float64, copy=True)
    out[:, :3, :3] = R @ out[:, :3, :3]
    out[:, :3, 3] = s * out[:, :3, 3] @ R.T + t
    return out


# --- RPE core --------------------------------------------------------------------------------


def pair_errors(
    gt_i: np.ndarray,
    gt_j: np.ndarray,
    est_i: np.ndarray,
    est_j: np.ndarray,
    *,
    error_form: ErrorForm = ErrorForm.PAPER,
    scale: ScaleProtocol = ScaleProtocol.METRIC,
) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and rotation (deg) errors of K pose pairs, each argument Kx4x4.

    ``scale`` may be METRIC or PER_PAIR_GT_NORM here (SIM3 is a trajectory-level alignment).
    The inverse follows the tool each form reproduces: ``TUM_SCRIPT`` the general inverse
    (evaluate_rpe.py's ``ominus`` calls ``numpy.linalg.inv``), ``PAPER`` the rigid ``R^T``
    (evo's ``lie_algebra.se3_inverse``). All in float64, as both tools.
    """
    shapes = {np.shape(a) for a in (gt_i, gt_j, est_i, est_j)}
    if len(shapes) != 1 or len(next(iter(shapes))) != 3 or next(iter(shapes))[1:] != (4, 4):
        raise InputError(f"pair_errors: expected four Kx4x4 arrays of one shape, got {sorted(shapes)}")
    inv = _inv_general if error_form is ErrorForm.TUM_SCRIPT else _inv
    A = inv(gt_i) @ gt_j
    B = inv(est_i) @ est_j
    if scale is ScaleProtocol.PER_PAIR_GT_NORM:
        nb = np.linalg.norm(B[:, :3, 3], axis=1)
        na = np.linalg.norm(A[:, :3, 3], axis=1)
        factor = np.where(nb >= MIN_TRANSLATION_FOR_RESCALE_M, na / np.maximum(nb, MIN_TRANSLATION_FOR_RESCALE_M), 0.0)
        B = B.copy()
        B[:, :3, 3] *= factor[:, None]
    elif scale is ScaleProtocol.SIM3:
        raise ValueError("SIM3 is applied to the whole trajectory before pairing; pass METRIC here")
    E = inv(A) @ B if error_form is ErrorForm.PAPER else B @ inv(A)
    return np.linalg.norm(E[:, :3, 3], axis=1), rotation_angle_deg(E[:, :3, :3])


@dataclass(frozen=True)
class RpeResult:
    """RPE over ``pairs`` pose pairs, with the protocol that produced it.

    ``stamps`` is (pairs, 4): est stamp i, est stamp j, gt stamp i, gt stamp j (TUM mode; in
    evo mode the associated stamps of i and j twice). ``translation_m`` / ``rotation_deg`` are
    the per-pair errors.
    """

    pairs: int
    translation: Stats
    rotation: Stats
    association: Association
    delta: float
    delta_unit: DeltaUnit
    scale_protocol: ScaleProtocol
    error_form: ErrorForm
    translation_m: np.ndarray = field(repr=False)
    rotation_deg: np.ndarray = field(repr=False)
    stamps: np.ndarray = field(repr=False)
    sim3_scale: float | None = None
    #: fraction of the ground truth's time span the estimate overlaps (:func:`time_coverage`)
    coverage: float | None = None
    #: True when the coverage is below MIN_TIME_COVERAGE and ``allow_partial`` let it be scored
    partial: bool = False
    stamp_policy: StampPolicy = StampPolicy.STRICT

    def to_dict(self) -> dict[str, Any]:
        """The JSON object ``sfmbench evaluate pose --json`` prints."""
        return {
            "pairs": self.pairs,
            "translation_m": self.translation.to_dict(),
            "rotation_deg": self.rotation.to_dict(),
            "association": self.association.value,
            "delta": self.delta,
            "delta_unit": self.delta_unit.value,
            "scale_protocol": self.scale_protocol.value,
            "error_form": self.error_form.value,
            "sim3_scale": self.sim3_scale,
            "coverage": self.coverage,
            "partial": self.partial,
            "stamps": self.stamp_policy.value,
        }


def find_closest_index(values: Sequence[float], t: float) -> int:
    """Index of the value closest to t in an ascending sequence: evaluate_rpe.py's binary search.

    Ported literally (ties resolved as the script does: the first visited of equally close
    values wins), because pair selection depends on it.
    """
    beginning, end = 0, len(values)
    best = 0
    difference = abs(values[0] - t)
    while beginning < end:
        middle = (end + beginning) // 2
        if abs(values[middle] - t) < difference:
            difference = abs(values[middle] - t)
            best = middle
        if t == values[middle]:
            return middle
        if values[middle] > t:
            end = middle
        else:
            beginning = middle + 1
    return best


def sort_unique_keep_last(stamps: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) stamps and (N, ...) poses sorted by stamp, a repeated stamp keeping its last pose in
    file order: evaluate_rpe.py's reading (a dict keyed by stamp)."""
    last: dict[float, int] = {}
    for k, s in enumerate(np.asarray(stamps).tolist()):
        last[s] = k
    idx = np.array([last[s] for s in sorted(last)], dtype=int)
    return stamps[idx], poses[idx]


def _sim3_align(gt_stamps, gt_poses, est_stamps, est_poses) -> tuple[np.ndarray, float]:
    """Umeyama Sim(3) of the estimated positions onto the closest-stamp ground-truth positions."""
    gt_list = gt_stamps.tolist()
    gap = _max_gt_gap(gt_stamps)
    src, dst = [], []
    for k, s in enumerate(est_stamps.tolist()):
        g = find_closest_index(gt_list, s)
        if abs(gt_list[g] - s) <= gap:
            src.append(est_poses[k, :3, 3])
            dst.append(gt_poses[g, :3, 3])
    R, t, s = umeyama(np.array(src).reshape(-1, 3), np.array(dst).reshape(-1, 3), with_scale=True)
    return apply_sim3(est_poses, R, t, s), s


def _max_gt_gap(gt_stamps: np.ndarray) -> float:
    return TUM_MAX_GT_GAP_IN_MEDIAN_INTERVALS * float(np.median(np.diff(gt_stamps)))


def _rpe_tum(gt_stamps, gt_poses, est_stamps, est_poses, delta, delta_unit, scale, max_pairs, error_form):
    gt_stamps, gt_poses = sort_unique_keep_last(gt_stamps, gt_poses)
    est_stamps, est_poses = sort_unique_keep_last(est_stamps, est_poses)
    if gt_stamps.size < 2:
        raise InputError(f"ground truth has {gt_stamps.size} distinct timestamps; need at least 2")
    gt_list, est_list = gt_stamps.tolist(), est_stamps.tolist()
    m = len(est_list)

    # Overlap check of the script: distinct estimated stamps reached by est -> gt -> est.
    returned = {est_list[find_closest_index(est_list, gt_list[find_closest_index(gt_list, s)])] for s in est_list}
    if len(returned) < MIN_MATCHES:
        raise InputError("too few overlapping timestamps between ground truth and estimate "
                         f"({len(returned)}); are these the right files?")

    sim3_scale = None
    if scale is ScaleProtocol.SIM3:
        est_poses, sim3_scale = _sim3_align(gt_stamps, gt_poses, est_stamps, est_poses)

    index_est = est_list if delta_unit is DeltaUnit.SECONDS else list(range(m))
    pairs = []
    for i in range(m):
        j = find_closest_index(index_est, index_est[i] + delta)
        if j != m - 1:
            pairs.append((i, j))
    if max_pairs and len(pairs) > max_pairs:
        pairs = random.Random(0).sample(pairs, max_pairs)

    gap = _max_gt_gap(gt_stamps)
    est_to_gt = [find_closest_index(gt_list, s) for s in est_list]
    kept = [(i, j) for i, j in pairs
            if abs(gt_list[est_to_gt[i]] - est_list[i]) <= gap and abs(gt_list[est_to_gt[j]] - est_list[j]) <= gap]
    if len(kept) < MIN_MATCHES:
        raise InputError(f"only {len(kept)} pose pairs have ground truth within {gap:.4f} s "
                         "(twice the median ground-truth interval); need at least 2")
    ii = np.array([p[0] for p in kept])
    jj = np.array([p[1] for p in kept])
    gi = np.array([est_to_gt[i] for i in ii])
    gj = np.array([est_to_gt[j] for j in jj])
    te, re = pair_errors(gt_poses[gi], gt_poses[gj], est_poses[ii], est_poses[jj], error_form=error_form,
                         scale=ScaleProtocol.PER_PAIR_GT_NORM if scale is ScaleProtocol.PER_PAIR_GT_NORM
                         else ScaleProtocol.METRIC)
    stamps = np.stack([est_stamps[ii], est_stamps[jj], gt_stamps[gi], gt_stamps[gj]], axis=1)
    return te, re, stamps, sim3_scale


def _rpe_evo(gt_stamps, gt_poses, est_stamps, est_poses, delta, delta_unit, scale, max_diff):
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    if delta_unit is not DeltaUnit.FRAMES:
        raise InputError("evo association supports a delta in frames only (evo's RPE has no seconds unit); "
                         "use --association tum for --delta-unit s")
    if scale is ScaleProtocol.PER_PAIR_GT_NORM:
        raise InputError("per-pair GT-norm scaling is not an evo option; use --association tum for it")
    if float(delta) != int(delta) or int(delta) < 1:
        raise InputError(f"delta in frames must be a positive integer, got {delta}")
    ref = PoseTrajectory3D(poses_se3=list(gt_poses), timestamps=gt_stamps)
    est = PoseTrajectory3D(poses_se3=list(est_poses), timestamps=est_stamps)
    try:
        ref, est = sync.associate_trajectories(ref, est, max_diff=max_diff)
    except Exception as exc:  # evo's SyncException
        raise InputError(f"evo association failed: {exc}") from exc
    if ref.num_poses < MIN_MATCHES:
        raise InputError(f"only {ref.num_poses} poses matched within {max_diff} s; need at least 2")
    sim3_scale = None
    if scale is ScaleProtocol.SIM3:
        try:
            _, _, sim3_scale = est.align(ref, correct_scale=True)
        except Exception as exc:  # evo's GeometryException on degenerate positions
            raise InputError(f"evo Sim(3) alignment failed: {exc}") from exc
        sim3_scale = float(sim3_scale)
    out = []
    for relation in (metrics.PoseRelation.translation_part, metrics.PoseRelation.rotation_angle_deg):
        rpe = metrics.RPE(relation, delta=int(delta), delta_unit=metrics.Unit.frames, all_pairs=False)
        try:
            rpe.process_data((ref, est))
        except Exception as exc:  # evo raises FilterException / MetricsException
            raise InputError(f"evo RPE failed: {exc}") from exc
        out.append(np.asarray(rpe.error, dtype=np.float64))
    ids = np.array(rpe.delta_ids, dtype=int)
    ts = ref.timestamps
    stamps = np.stack([ts[ids - int(delta)], ts[ids], ts[ids - int(delta)], ts[ids]], axis=1)
    return out[0], out[1], stamps, sim3_scale


def relative_pose_error(
    gt_stamps: Any,
    gt_poses: Any,
    est_stamps: Any,
    est_poses: Any,
    *,
    delta: float = 1,
    delta_unit: DeltaUnit = DeltaUnit.FRAMES,
    association: Association = Association.TUM,
    scale: ScaleProtocol = ScaleProtocol.METRIC,
    max_pairs: int = 0,
    evo_max_diff: float = EVO_DEFAULT_MAX_DIFF_S,
    error_form: ErrorForm | None = None,
    stamps: StampPolicy = StampPolicy.STRICT,
    allow_partial: bool = False,
) -> RpeResult:
    """RPE of an estimated trajectory against ground truth (see the module docstring).

    Args:
        gt_stamps: (N,) seconds; gt_poses: (N, 4, 4) world_from_cam.
        est_stamps: (M,) seconds; est_poses: (M, 4, 4) world_from_cam.
        delta, delta_unit: pair distance in frames (of the estimate) or seconds.
        association: TUM (evaluate_rpe.py fixed delta) or EVO (evo's code).
        scale: METRIC, PER_PAIR_GT_NORM or SIM3.
        max_pairs: TUM mode only; 0 keeps all pairs.
        evo_max_diff: EVO mode association tolerance in seconds.
        error_form: TUM mode only: None = TUM_SCRIPT (reproduces the script); PAPER gives
            the paper's/evo's composition with the script's pairs. EVO mode is always PAPER.
        stamps: STRICT (strictly increasing stamps, else InputError) or AS_EVALUATE_RPE (TUM
            mode: sorted, a repeated stamp keeps its last pose, as the script).
        allow_partial: score an estimate overlapping less than MIN_TIME_COVERAGE of the
            ground truth's time span (the result says ``partial``) instead of refusing it.
    """
    gt_poses = _as_poses("ground truth", gt_poses)
    est_poses = _as_poses("estimate", est_poses)
    gt_stamps = _as_stamps("ground truth", gt_stamps, gt_poses.shape[0])
    est_stamps = _as_stamps("estimate", est_stamps, est_poses.shape[0])
    if not isinstance(association, Association) or not isinstance(delta_unit, DeltaUnit) \
            or not isinstance(scale, ScaleProtocol):
        raise TypeError("association, delta_unit and scale must be the Enums of sfmbench.metrics.pose")
    if not (delta > 0):
        raise InputError(f"delta must be positive, got {delta}")
    if est_poses.shape[0] < MIN_MATCHES or gt_poses.shape[0] < MIN_MATCHES:
        raise InputError(f"need at least 2 poses in each trajectory, got {gt_poses.shape[0]} (ground truth) "
                         f"and {est_poses.shape[0]} (estimate)")
    if not isinstance(stamps, StampPolicy):
        raise TypeError("stamps must be a StampPolicy of sfmbench.metrics.pose")
    if stamps is StampPolicy.STRICT:
        for name, values in (("ground truth", gt_stamps), ("estimate", est_stamps)):
            problem = stamp_order_problem(values)
            if problem:
                raise InputError(f"{name}: {problem[1]} (index {problem[0]}); expected strictly increasing "
                                 "stamps (StampPolicy.AS_EVALUATE_RPE sorts them and keeps the last pose of a "
                                 "repeated stamp, as evaluate_rpe.py)")
    elif association is not Association.TUM:
        raise InputError("StampPolicy.AS_EVALUATE_RPE reproduces evaluate_rpe.py: it needs association TUM")
    coverage = time_coverage(gt_stamps, est_stamps)
    if coverage == 0.0:
        raise InputError(f"too few overlapping timestamps between ground truth ({gt_stamps.min():.6f}.."
                         f"{gt_stamps.max():.6f} s) and estimate ({est_stamps.min():.6f}..{est_stamps.max():.6f} s): "
                         "their time spans do not overlap; are these the right files?")
    partial = coverage < MIN_TIME_COVERAGE
    if partial and not allow_partial:
        overlap = coverage * float(gt_stamps.max() - gt_stamps.min())
        raise InputError(f"the estimate covers {100 * coverage:.1f} % of the ground truth's time span (overlapping "
                         f"{overlap:.3f} s of {gt_stamps.min():.6f}..{gt_stamps.max():.6f} s; estimate "
                         f"{est_stamps.min():.6f}..{est_stamps.max():.6f} s); at least {100 * MIN_TIME_COVERAGE:g} % "
                         "is needed to score it (allow_partial / --allow-partial scores the overlap and says so)")
    if association is Association.TUM:
        form = ErrorForm.TUM_SCRIPT if error_form is None else error_form
        te, re, pair_stamps, s3 = _rpe_tum(gt_stamps, gt_poses, est_stamps, est_poses, delta, delta_unit, scale,
                                           max_pairs, form)
    else:
        if error_form not in (None, ErrorForm.PAPER):
            raise InputError("evo association computes evo's own error (PAPER form); TUM_SCRIPT needs association TUM")
        form = ErrorForm.PAPER
        te, re, pair_stamps, s3 = _rpe_evo(gt_stamps, gt_poses, est_stamps, est_poses, delta, delta_unit, scale,
                                           evo_max_diff)
    return RpeResult(
        pairs=int(te.size), translation=Stats.of(te), rotation=Stats.of(re), association=association,
        delta=float(delta), delta_unit=delta_unit, scale_protocol=scale, error_form=form,
        translation_m=te, rotation_deg=re, stamps=pair_stamps, sim3_scale=s3,
        coverage=coverage, partial=partial, stamp_policy=stamps,
    )


def relative_pose_error_indexed(
    gt_poses: Any,
    est_poses: Any,
    *,
    delta: int = 1,
    scale: ScaleProtocol = ScaleProtocol.METRIC,
    error_form: ErrorForm = ErrorForm.PAPER,
) -> RpeResult:
    """RPE of two already associated trajectories (pose k of each at the same time), every
    pair (i, i + delta) for i = 0 .. N-1-delta (the harness's frame-to-frame RPE: all N - delta
    pairs, no association and no last-index rule)."""
    gt = _as_poses("ground truth", gt_poses)
    est = _as_poses("estimate", est_poses)
    if gt.shape != est.shape:
        raise InputError(f"ground truth has {gt.shape[0]} poses, estimate {est.shape[0]}; they must match")
    delta = int(delta)
    if delta < 1 or gt.shape[0] <= delta:
        raise InputError(f"need more than delta={delta} poses, got {gt.shape[0]}")
    s3 = None
    if scale is ScaleProtocol.SIM3:
        R, t, s3 = umeyama(est[:, :3, 3], gt[:, :3, 3], with_scale=True)
        est = apply_sim3(est, R, t, s3)
        scale_pairs = ScaleProtocol.METRIC
    else:
        scale_pairs = scale
    i = np.arange(gt.shape[0] - delta)
    te, re = pair_errors(gt[i], gt[i + delta], est[i], est[i + delta], error_form=error_form, scale=scale_pairs)
    return RpeResult(
        pairs=int(te.size), translation=Stats.of(te), rotation=Stats.of(re), association=Association.TUM,
        delta=float(delta), delta_unit=DeltaUnit.FRAMES, scale_protocol=scale, error_form=error_form,
        translation_m=te, rotation_deg=re, stamps=np.stack([i, i + delta, i, i + delta], 1).astype(float),
        sim3_scale=s3,
    )


# --- ATE -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AteResult:
    """Absolute trajectory error of positions after alignment (``dst ~ s R src + t``)."""

    n: int
    translation: Stats
    alignment: Alignment
    rotation: np.ndarray
    translation_offset: np.ndarray
    scale: float
    errors_m: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"n": self.n, "translation_m": self.translation.to_dict(), "alignment": self.alignment.value,
                "scale": self.scale}


def absolute_trajectory_error(gt_positions: Any, est_positions: Any, alignment: Alignment = Alignment.SE3) -> AteResult:
    """ATE of associated positions: gt_positions, est_positions (N, 3) metres, same order.

    The estimate is aligned to the ground truth by Umeyama (SE3: rotation + translation;
    SIM3: also scale; NONE: as given), then ``e_k = |gt_k - (s R est_k + t)|``.
    """
    gt = np.asarray(gt_positions, dtype=np.float64)
    est = np.asarray(est_positions, dtype=np.float64)
    if gt.ndim != 2 or gt.shape[1] != 3 or gt.shape != est.shape:
        raise InputError(f"ATE: expected two Nx3 position arrays of equal shape, got {gt.shape} and {est.shape}")
    if alignment is Alignment.NONE:
        R, t, s = np.eye(3), np.zeros(3), 1.0
    else:
        R, t, s = umeyama(est, gt, with_scale=alignment is Alignment.SIM3)
    aligned = s * est @ R.T + t
    err = np.linalg.norm(gt - aligned, axis=1)
    return AteResult(int(err.size), Stats.of(err), alignment, R, t, float(s), err)


# --- KITTI odometry --------------------------------------------------------------------------


@dataclass(frozen=True)
class KittiOdometryResult:
    """KITTI devkit errors: mean over all segments of t_err/len and r_err/len.

    ``translation_pct`` = 100 * mean(t_err / len); ``rotation_deg_per_100m`` =
    100 * 180/pi * mean(r_err / len) (r_err in radians). ``segments`` rows:
    (first_frame, length_m, t_err/len, r_err/len [rad/m]).
    """

    n_segments: int
    translation_pct: float
    rotation_deg_per_100m: float
    per_length: dict[float, tuple[int, float, float]]
    segments: np.ndarray = field(repr=False)
    scale_protocol: ScaleProtocol = ScaleProtocol.METRIC

    def to_dict(self) -> dict[str, Any]:
        return {"segments": self.n_segments, "translation_pct": self.translation_pct,
                "rotation_deg_per_100m": self.rotation_deg_per_100m,
                "scale_protocol": self.scale_protocol.value,
                "per_length": {str(k): {"segments": v[0], "translation_pct": v[1], "rotation_deg_per_100m": v[2]}
                               for k, v in self.per_length.items()}}


def _kitti_trajectory_distances(gt: np.ndarray) -> np.ndarray:
    """Cumulative ground-truth path length (N,) float32 metres, as the devkit's ``trajectoryDistances``.

    Each coordinate difference of consecutive positions is taken in float64 and stored as
    float32; the step length ``sqrt(dx*dx + dy*dy + dz*dz)`` and the running sum are float32
    (sequential, in frame order), because the devkit declares ``float dx`` and ``vector<float>``.
    """
    d = (gt[:-1, :3, 3] - gt[1:, :3, 3]).astype(np.float32)
    steps = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    return np.concatenate([np.zeros(1, np.float32), np.add.accumulate(steps, dtype=np.float32)])


def _kitti_rotation_error(E: np.ndarray) -> np.ndarray:
    """Rotation error (K,) float32 radians of K 4x4 error transforms, as the devkit's ``rotationError``.

    The diagonal entries are rounded to float32 and summed in float32 (``float a, b, c``;
    ``a + b + c`` in that order); ``0.5 * (sum - 1.0)`` is evaluated in float64 (``1.0`` is a
    double literal) and stored as float32 (``float d``), clipped to [-1, 1] and passed to a
    float32 ``acos``. Near zero angle the float32 rounding of the trace dominates the result,
    so it is reproduced exactly rather than computed more accurately.
    """
    a, b, c = (E[:, k, k].astype(np.float32) for k in range(3))
    s = (a + b) + c
    d = (KITTI_HALF * (s.astype(np.float64) - 1.0)).astype(np.float32)
    return np.arccos(np.clip(d, np.float32(-1.0), np.float32(1.0)))


def _kitti_translation_error(E: np.ndarray) -> np.ndarray:
    """Translation error (K,) float32 metres: the devkit's ``translationError`` (float32 throughout)."""
    d = E[:, :3, 3].astype(np.float32)
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


def _float32_mean(values: np.ndarray) -> np.float32:
    """Mean of float32 values summed sequentially in float32 and divided by the float32 count,
    as the devkit's ``getStats`` / ``saveErrorPlots`` (``float t_err = 0; t_err += ...``)."""
    return np.add.accumulate(values, dtype=np.float32)[-1] / np.float32(values.size)


def kitti_odometry_errors(
    gt_poses: Any,
    est_poses: Any,
    *,
    lengths: Sequence[float] = KITTI_SEGMENT_LENGTHS_M,
    step: int = KITTI_STEP_FRAMES,
    scale: ScaleProtocol = ScaleProtocol.METRIC,
) -> KittiOdometryResult:
    """Segment errors as the KITTI odometry devkit's ``calcSequenceErrors`` and ``getStats``.

    Args:
        gt_poses, est_poses: (N, 4, 4) world_from_cam poses (metres), frame k of each at the
            same time (the devkit's file layout; N equal).
        lengths: segment lengths in metres (positive), default the devkit's 100..800.
        step: first-frame step in frames (positive), default the devkit's 10.
        scale: METRIC (as given) or SIM3 (Umeyama Sim(3) of all estimated positions onto the
            ground truth first, float64; not a devkit option).

    Returns: :class:`KittiOdometryResult`; ``segments`` (K, 4) rows in the devkit's order
    (first frame, then length).

    The devkit computes in two precisions, and both are reproduced, because on real files
    the difference is visible in the rotation error:

    * float64 (its ``Matrix`` is double): the poses as read, the relative motions
      ``Q_f^-1 Q_l`` and ``P_f^-1 P_l`` and the error ``E = (P_f^-1 P_l)^-1 (Q_f^-1 Q_l)``,
      with a *general* inverse (``np.linalg.inv``, as the devkit's Gauss-Jordan
      ``Matrix::inv``), not the rigid ``R^T``: pose files (the official ground truth is
      printed as ``%e``, 7 significant digits) hold rotations orthonormal only to their
      printed digits, the transpose of such a matrix is not its inverse, and the trace of
      ``E`` moves by that deviation, which is a sizeable part of ``1 - cos`` of the small
      rotation errors of a good estimate.
    * float32 (its ``trajectoryDistances``, ``rotationError``, ``translationError`` and
      ``errors`` struct use ``float``): the path lengths ``dist`` and the segment search
      (``dist[i] > dist[first] + len``, the first such i; segment skipped if none), the
      rotation error (see :func:`_kitti_rotation_error`: a trace summed in float32 near 3
      has a spacing of 2**-22, so the smallest angle above zero is ``acos(1 - 2**-23)``,
      about 4.9e-4 rad, and reproducing it is what makes a pure scale error score exactly 0
      as in the devkit), the translation error, ``t_err / len`` and ``r_err / len``, and the
      means, which the devkit accumulates sequentially in float32.

    The reported numbers are then converted in float64: ``translation_pct = 100 * mean(t_err /
    len)``, ``rotation_deg_per_100m = 100 * degrees(mean(r_err / len))`` (the devkit prints
    the fraction and rad/m). ``per_length`` holds every length with at least one segment
    (the devkit's plot files list only lengths with at least 3), each a float32 mean as its
    ``saveErrorPlots``. The devkit's segment speed is not computed.
    """
    gt = _as_poses("ground truth", gt_poses)
    est = _as_poses("estimate", est_poses)
    if gt.shape != est.shape:
        raise InputError(f"ground truth has {gt.shape[0]} poses, estimate {est.shape[0]}; KITTI needs one per frame")
    lengths_arr = np.asarray(lengths, dtype=np.float64)
    if lengths_arr.ndim != 1 or lengths_arr.size == 0 or not np.all(np.isfinite(lengths_arr)) \
            or not np.all(lengths_arr > 0):
        raise InputError(f"segment lengths must be a non-empty list of positive metres, got {lengths!r}")
    if int(step) != step or int(step) < 1:
        raise InputError(f"step must be a positive number of frames, got {step!r}")
    if scale is ScaleProtocol.SIM3:
        R, t, s = umeyama(est[:, :3, 3], gt[:, :3, 3], with_scale=True)
        est = apply_sim3(est, R, t, s)
    elif scale is not ScaleProtocol.METRIC:
        raise InputError("KITTI odometry errors take METRIC or SIM3 scaling")
    n = gt.shape[0]
    dist = _kitti_trajectory_distances(gt)
    rows = []
    for first in range(0, n, int(step)):
        for L in lengths_arr.tolist():
            target = dist[first] + np.float32(L)  # float32 + float32, as the devkit
            after = np.nonzero(dist[first:] > target)[0]
            if after.size == 0:
                continue
            rows.append((first, L, first + int(after[0])))
    if not rows:
        return KittiOdometryResult(0, math.nan, math.nan, {}, np.zeros((0, 4)), scale)
    f = np.array([r[0] for r in rows])
    l_idx = np.array([r[2] for r in rows])
    lens = np.array([r[1] for r in rows])
    dgt = _inv_general(gt[f]) @ gt[l_idx]
    dest = _inv_general(est[f]) @ est[l_idx]
    E = _inv_general(dest) @ dgt
    lens32 = lens.astype(np.float32)
    t_err = _kitti_translation_error(E) / lens32
    r_err = _kitti_rotation_error(E) / lens32
    per_length = {}
    for L in lengths_arr.tolist():
        sel = lens == L
        if sel.any():
            per_length[float(L)] = (int(sel.sum()), float(100 * np.float64(_float32_mean(t_err[sel]))),
                                    float(100 * np.degrees(np.float64(_float32_mean(r_err[sel])))))
    return KittiOdometryResult(
        n_segments=len(rows),
        translation_pct=float(100 * np.float64(_float32_mean(t_err))),
        rotation_deg_per_100m=float(100 * np.degrees(np.float64(_float32_mean(r_err)))),
        per_length=per_length,
        segments=np.stack([f, lens, t_err.astype(np.float64), r_err.astype(np.float64)], axis=1),
        scale_protocol=scale,
    )
