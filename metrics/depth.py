"""Depth metrics: the scale-invariant log RMSE and the Eigen set, under a named protocol.

Everything here is a pure numpy function; file reading lives in ``sfmbench.evaluate``.

Notation: ``gt`` and ``pred`` are depth maps in metres (camera z), shape HxW. A ground-truth
pixel is *valid* when it is finite and ``min_depth < gt < max_depth`` (strict, as monodepth2's
``np.logical_and(gt > MIN_DEPTH, gt < MAX_DEPTH)``), inside the protocol's crop and inside the
caller's ``mask`` (if any). With ``min_depth = 0`` this reduces to the usual "0 = no depth".

Scale-invariant log RMSE (Eigen, Puhrsch and Fergus, NIPS 2014, eq. 1 with lambda = 1)
---------------------------------------------------------------------------------------
Over the n valid pixels of one image, with ``d_i = log(pred_i) - log(gt_i)`` (natural log)::

    D(pred, gt) = 1/n sum_i d_i^2 - 1/n^2 (sum_i d_i)^2 = mean(d^2) - mean(d)^2 = var(d)
    si_log      = sqrt(D)

Eigen et al. print the *loss* ``D`` (a squared quantity; lambda = 0.5 for training, lambda = 1
for the scale-invariant error they report). The SfM-Net paper (Vijayanarasimhan et al. 2017)
reports its depth number as "log RMSE", the scale-invariant error of Eigen et al. We read it
as ``sqrt(D)`` with lambda = 1: an RMSE in log units (the name says root), which no global
scale of ``pred`` can change. Not ``D`` itself (a squared number) and not lambda = 0.5 (the
training loss, which depends on the scale). It is computed per image and averaged over
images (``Aggregation.PER_IMAGE``, the default); ``Aggregation.POOLED`` takes the mean and
variance of ``d`` over the valid pixels of all images together. We compute ``var(d)`` as
``mean((d - mean(d))^2)``, the same number without the cancellation of the printed form.
This is NOT the KITTI depth benchmark's "SILog" (100 * sqrt(D), lambda = 1 there too but
reported in percent); multiply by 100 to compare with it.

Eigen set (monodepth2 ``compute_errors``), over the valid pixels of one image
---------------------------------------------------------------------------
``abs_rel = mean(|gt - pred| / gt)``, ``sq_rel = mean((gt - pred)^2 / gt)``,
``rmse = sqrt(mean((gt - pred)^2))``, ``rmse_log = sqrt(mean((log gt - log pred)^2))``,
``a_k = mean(max(gt / pred, pred / gt) < 1.25^k)`` for k = 1, 2, 3.

Pipeline for one image (one implementation, used by every entry point)
---------------------------------------------------------------------
1. ``pred`` is resized to the ground truth's HxW (``Resize.BILINEAR``: OpenCV ``INTER_LINEAR``
   on *depth* values in float64, half-pixel-centre convention, as ``cv2.resize`` in monodepth2 though that
   code resizes disparity; ``Resize.NEAREST``: ``INTER_NEAREST``; ``Resize.NONE``: a size
   mismatch is an error). Before bilinear resizing, invalid predictions (below) become NaN, so
   that a pixel interpolated from one of them (a sparse map's 0 = no depth) is itself invalid
   instead of a blend of a depth with 0.
2. Valid set = valid ground truth (above) AND crop AND ``mask``.
3. Predictions inside the valid set that are NaN, +-inf or <= 0 are *invalid predictions*.
   They are always counted (``n_invalid_pred``); ``InvalidPrediction.RAISE`` raises
   :class:`~sfmbench.errors.InputError`, ``InvalidPrediction.EXCLUDE`` drops them from the
   valid set (the count is reported beside every result, never averaged in silently).
4. Scaling (``Scaling``): ``NONE`` (metric prediction), ``MEDIAN`` (per image
   ``s = median(gt) / median(pred)`` over the valid set), ``GLOBAL_MEDIAN`` (one ``s`` for the
   whole evaluation: the median over images of the per-image median ratios, as monodepth2-style
   ``compute_scale_factor``), ``LEAST_SQUARES`` (per image ``s = sum(gt*pred) / sum(pred^2)``,
   the scalar minimising ``sum((gt - s*pred)^2)``).
5. ``clamp_prediction``: after scaling, predictions are clipped to ``[min_depth, max_depth]``
   (monodepth2: ``pred[pred < MIN_DEPTH] = MIN_DEPTH; pred[pred > MAX_DEPTH] = MAX_DEPTH``).
   Clamping makes si_log only approximately scale invariant; it is off in ``NO_PROTOCOL``.
6. All metrics above on the valid set, in float64.

Cost: the valid set is found as flat pixel indices (:func:`valid_gt_indices`: one comparison
pass over the crop's rows, every other test on the selected pixels only), the medians partition
the selected values in the maps' own dtype (:func:`median_exact`: the same values), and the
means are sums over N; every number is the one the whole-image boolean-mask formulation gives,
to the last bit (tests check it against that formulation on float32 maps with every kind of
invalid value).

An image whose valid set is empty gets NaN for every metric and ``n_valid = 0``; it is
left out of the per-image average and counted in ``DepthEvaluation.n_images_empty``. If no
image has a valid pixel, every summary metric is NaN.
"""
from __future__ import annotations

import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sfmbench.errors import InputError

# --- named constants -------------------------------------------------------------------------

#: KITTI depth caps (metres), as in Eigen et al., Garg et al., monodepth2.
KITTI_MIN_DEPTH_M = 1e-3
KITTI_MAX_DEPTH_M = 80.0

#: Threshold base of the delta accuracies a1, a2, a3 (delta < 1.25^k).
DELTA_THRESHOLD_BASE = 1.25

METRIC_NAMES = ("si_log", "abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")


class Crop(enum.Enum):
    """Evaluation crops, as fractions of the ground truth's height and width."""

    NONE = "none"
    #: Garg et al. (ECCV 2016), used by monodepth/monodepth2/SfMLearner "to reproduce Eigen".
    GARG = "garg"
    #: The crop "found by trial and error to reproduce Eigen NIPS14 results" (monodepth, BTS).
    EIGEN = "eigen"


#: (top, bottom, left, right) fractions; rows [int(top*H), int(bottom*H)), columns
#: [int(left*W), int(right*W)), truncated towards zero as ``np.array(...).astype(np.int32)``.
CROP_FRACTIONS: dict[Crop, tuple[float, float, float, float]] = {
    Crop.GARG: (0.40810811, 0.99189189, 0.03594771, 0.96405229),
    Crop.EIGEN: (0.3324324, 0.91351351, 0.0359477, 0.96405229),
}


class Scaling(enum.Enum):
    NONE = "none"
    MEDIAN = "median"
    GLOBAL_MEDIAN = "global_median"
    LEAST_SQUARES = "least_squares"


class Resize(enum.Enum):
    NONE = "none"
    BILINEAR = "bilinear"
    NEAREST = "nearest"


class InvalidPrediction(enum.Enum):
    RAISE = "raise"
    EXCLUDE = "exclude"


class Aggregation(enum.Enum):
    PER_IMAGE = "per_image"
    POOLED = "pooled"


@dataclass(frozen=True)
class DepthProtocol:
    """Everything that decides a depth number besides the two depth maps.

    ``min_depth`` / ``max_depth`` (metres) bound the valid ground truth (strictly) and, with
    ``clamp_prediction``, the scaled prediction.
    """

    name: str = "none"
    min_depth: float = 0.0
    max_depth: float = math.inf
    crop: Crop = Crop.NONE
    scaling: Scaling = Scaling.NONE
    resize: Resize = Resize.BILINEAR
    clamp_prediction: bool = False
    invalid_prediction: InvalidPrediction = InvalidPrediction.EXCLUDE
    aggregation: Aggregation = Aggregation.PER_IMAGE

    def __post_init__(self) -> None:
        if not (self.min_depth >= 0 and self.max_depth > self.min_depth):
            raise ValueError(f"need 0 <= min_depth < max_depth, got {self.min_depth}, {self.max_depth}")
        for name, kind in (("crop", Crop), ("scaling", Scaling), ("resize", Resize),
                           ("invalid_prediction", InvalidPrediction), ("aggregation", Aggregation)):
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"DepthProtocol.{name} must be a {kind.__name__}, got {getattr(self, name)!r}")

    def describe(self) -> dict[str, Any]:
        """Plain-data description, for JSON output and manifests."""
        return {
            "name": self.name,
            "min_depth_m": self.min_depth,
            "max_depth_m": None if math.isinf(self.max_depth) else self.max_depth,
            "crop": self.crop.value,
            "scaling": self.scaling.value,
            "resize": self.resize.value,
            "clamp_prediction": self.clamp_prediction,
            "invalid_prediction": self.invalid_prediction.value,
            "aggregation": self.aggregation.value,
        }


#: KITTI Eigen-split protocol as monodepth2 evaluates monocular methods: caps 1e-3..80 m,
#: Garg crop, per-image median scaling, bilinear resize, prediction clamped to the caps.
KITTI_PROTOCOL = DepthProtocol(
    name="kitti",
    min_depth=KITTI_MIN_DEPTH_M,
    max_depth=KITTI_MAX_DEPTH_M,
    crop=Crop.GARG,
    scaling=Scaling.MEDIAN,
    resize=Resize.BILINEAR,
    clamp_prediction=True,
)
#: The same for methods with metric scale (stereo-trained, depth-supervised): no scaling.
KITTI_METRIC_PROTOCOL = DepthProtocol(
    name="kitti_metric",
    min_depth=KITTI_MIN_DEPTH_M,
    max_depth=KITTI_MAX_DEPTH_M,
    crop=Crop.GARG,
    scaling=Scaling.NONE,
    resize=Resize.BILINEAR,
    clamp_prediction=True,
)
#: Metric depth, no crop, no caps (gt > 0 and finite), no scaling, no clamping.
NO_PROTOCOL = DepthProtocol(name="none")

PROTOCOLS: dict[str, DepthProtocol] = {"kitti": KITTI_PROTOCOL, "kitti_metric": KITTI_METRIC_PROTOCOL,
                                       "none": NO_PROTOCOL}


# --- results ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class DepthImageResult:
    """Metrics of one image. ``metrics`` maps each of METRIC_NAMES to a float (NaN if n_valid == 0)."""

    name: str
    n_valid: int
    n_invalid_pred: int
    scale: float
    metrics: dict[str, float]


@dataclass(frozen=True)
class DepthEvaluation:
    """Per-image results, the summary under ``protocol.aggregation`` and the counts."""

    protocol: DepthProtocol
    per_image: tuple[DepthImageResult, ...]
    summary: dict[str, float]
    n_images: int
    n_images_empty: int
    n_valid_pixels: int
    n_invalid_pred: int
    global_scale: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "protocol": self.protocol.describe(),
            **{k: _json_float(v) for k, v in self.summary.items()},
            "n_images": self.n_images,
            "n_images_empty": self.n_images_empty,
            "n_valid_pixels": self.n_valid_pixels,
            "n_invalid_pred": self.n_invalid_pred,
            "global_scale": self.global_scale,
        }


def _json_float(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


# --- building blocks -------------------------------------------------------------------------


def _as_depth(name: str, arr: Any) -> np.ndarray:
    """HxW float array (float32 kept as float32: values are promoted to float64 once selected)."""
    a = np.asarray(arr)
    if a.ndim == 3 and a.shape[-1] == 1:
        a = a[..., 0]
    if a.ndim != 2:
        raise InputError(f"{name}: expected an HxW depth map, got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.number):
        raise InputError(f"{name}: expected a numeric depth map, got dtype {a.dtype}")
    if a.dtype not in (np.float32, np.float64):
        a = a.astype(np.float64)
    return a


@functools.lru_cache(maxsize=32)
def _crop_mask_cached(h: int, w: int, crop: Crop) -> np.ndarray:
    mask = crop_mask((h, w), crop)
    mask.setflags(write=False)
    return mask


def crop_mask(shape: tuple[int, int], crop: Crop) -> np.ndarray:
    """Boolean HxW mask of the named crop (all True for ``Crop.NONE``)."""
    h, w = int(shape[0]), int(shape[1])
    mask = np.zeros((h, w), dtype=bool)
    r0, r1, c0, c1 = crop_window((h, w), crop)
    mask[r0:r1, c0:c1] = True
    return mask


def crop_window(shape: tuple[int, int], crop: Crop) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1): the named crop is rows ``r0:r1`` and columns ``c0:c1`` (slice bounds,
    which numpy clips to the HxW ``shape``); the whole image for ``Crop.NONE``."""
    h, w = int(shape[0]), int(shape[1])
    if crop is Crop.NONE:
        return 0, h, 0, w
    top, bottom, left, right = CROP_FRACTIONS[crop]
    r0, r1, c0, c1 = (int(v) for v in np.array([top * h, bottom * h, left * w, right * w]).astype(np.int32))
    return r0, r1, c0, c1


def valid_gt_indices(gt: np.ndarray, protocol: DepthProtocol, mask: np.ndarray | None = None) -> np.ndarray:
    """Flat indices (row-major, ascending, int64) into ``gt.ravel()`` of the pixels
    ``valid_gt_mask(gt, protocol) & mask`` selects: ``gt[valid]`` is ``gt.ravel()[indices]``.

    One comparison pass over the crop's rows finds the pixels above ``min_depth`` (NaN and -inf
    fail it); the upper cap (which +inf fails) and ``mask`` (HxW, truthy = keep) are read at those
    pixels only, so sparse ground truth costs one pass over the image, not one per test.
    """
    gt = _as_depth("gt", gt)
    h, w = gt.shape
    r0, r1, c0, c1 = crop_window((h, w), protocol.crop)
    band = gt[r0:r1]   # whole rows: contiguous, so an index into the band is one into the image
    r0 = min(r0, h)    # as the slice clipped it
    with np.errstate(invalid="ignore"):
        above = band > protocol.min_depth
    above[:, :c0] = False
    above[:, c1:] = False
    flat = np.flatnonzero(above) + r0 * w
    with np.errstate(invalid="ignore"):
        keep = gt.ravel()[flat] < protocol.max_depth
    if mask is not None:
        keep &= np.asarray(mask).ravel()[flat].astype(bool)
    return flat[keep]


def valid_gt_mask(gt: np.ndarray, protocol: DepthProtocol) -> np.ndarray:
    """HxW bool: finite and min_depth < gt < max_depth (strict), inside the protocol's crop."""
    gt = _as_depth("gt", gt)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(gt) & (gt > protocol.min_depth) & (gt < protocol.max_depth)
    if protocol.crop is Crop.NONE:
        return valid
    return valid & _crop_mask_cached(gt.shape[0], gt.shape[1], protocol.crop)


def integer_scale(pred_shape: tuple[int, int], gt_shape: tuple[int, int]) -> int | None:
    """The integer factor relating a prediction's (h, w) to the ground truth's (H, W), or None.

    1 for the same shape; k >= 2 for a prediction k times smaller, ``h`` and ``w`` each
    ``floor`` or ``ceil`` of ``H / k`` and ``W / k`` (a half-size map of a 375-row image has 187
    or 188 rows); -k for one k times larger, ``(h, w) = (k H, k W)`` exactly. Any other shape,
    a transposed map included, has no integer factor: resizing it would score a picture of
    another image (``sfmbench evaluate depth`` refuses it unless asked to resize any shape).
    """
    h, w = (int(v) for v in pred_shape)
    H, W = (int(v) for v in gt_shape)
    if min(h, w, H, W) < 1:
        return None
    if (h, w) == (H, W):
        return 1
    if h > H:
        k = h // H
        return -k if k >= 2 and (h, w) == (k * H, k * W) else None
    for k in range(2, H // max(h, 1) + 2):
        if h in (H // k, -(-H // k)) and w in (W // k, -(-W // k)):
            return k
    return None


def resize_prediction(pred: np.ndarray, shape: tuple[int, int], method: Resize) -> np.ndarray:
    """Resize an hxw depth map to ``shape`` = (H, W) with the named interpolation (see module doc)."""
    pred = _as_depth("pred", pred)
    h, w = int(shape[0]), int(shape[1])
    if pred.shape == (h, w):
        return pred
    if method is Resize.NONE:
        raise InputError(f"prediction is {pred.shape[0]}x{pred.shape[1]} but ground truth is {h}x{w} "
                         "and the protocol does not resize")
    import cv2

    pred = pred.astype(np.float64, copy=False)
    if method is Resize.BILINEAR:
        # a pixel interpolated from an invalid one (a sparse map's 0 = no depth) is invalid, not
        # a blend of a depth with 0: NaN spreads through the interpolation
        bad = invalid_prediction_mask(pred)
        if bad.any():
            pred = np.where(bad, np.nan, pred)
        return cv2.resize(pred, (w, h), interpolation=cv2.INTER_LINEAR)
    return cv2.resize(pred, (w, h), interpolation=cv2.INTER_NEAREST)


def invalid_prediction_mask(pred: np.ndarray) -> np.ndarray:
    """HxW (or N) bool: prediction is NaN, +-inf or <= 0 (no log depth exists)."""
    pred = np.asarray(pred, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return ~(np.isfinite(pred) & (pred > 0))


def _metrics_of_valid(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """All of METRIC_NAMES for 1-D float64 arrays (N >= 1) already known finite and > 0.

    Each mean is ``sum / N`` (what ``np.mean`` computes, without its per-call overhead) and each
    delta accuracy a count of pixels over N, so the values are ``np.mean``'s to the last bit.
    """
    n = gt.size
    log_ratio = np.log(pred / gt)  # = log pred - log gt
    centred = log_ratio - log_ratio.sum() / n
    diff = gt - pred
    sq = diff * diff
    ratio = np.maximum(gt / pred, pred / gt)
    return {
        "si_log": float(np.sqrt((centred * centred).sum() / n)),
        "abs_rel": float((np.abs(diff) / gt).sum() / n),
        "sq_rel": float((sq / gt).sum() / n),
        "rmse": float(np.sqrt(sq.sum() / n)),
        "rmse_log": float(np.sqrt((log_ratio * log_ratio).sum() / n)),
        "a1": np.count_nonzero(ratio < DELTA_THRESHOLD_BASE) / n,
        "a2": np.count_nonzero(ratio < DELTA_THRESHOLD_BASE**2) / n,
        "a3": np.count_nonzero(ratio < DELTA_THRESHOLD_BASE**3) / n,
    }


def median_exact(values: np.ndarray) -> float:
    """``np.median`` of a 1-D array (N >= 1) of finite values, as a float, partitioning in the
    array's own dtype: the middle element(s) are the same values whatever float dtype holds them
    exactly, and two middle elements are averaged in float64 as ``np.median`` averages them. On
    float32 input (a float32 depth map's pixels) this halves the bytes the partition moves."""
    values = np.asarray(values).ravel()
    n = values.size
    if n == 0:
        raise ValueError("median of an empty array")
    half = n // 2
    if n % 2:
        return float(np.partition(values, half)[half])
    part = np.partition(values, (half - 1, half))
    return float((np.float64(part[half - 1]) + np.float64(part[half])) / 2.0)


def si_log_rmse(gt: np.ndarray, pred: np.ndarray) -> float:
    """Scale-invariant log RMSE of 1-D arrays of valid depths (N,): sqrt(var(log pred - log gt)).

    Returns NaN for N = 0. Inputs must be positive and finite (use the pipeline to select them).
    """
    gt, pred = _check_pair(gt, pred)
    if gt.size == 0:
        return math.nan
    return _metrics_of_valid(gt, pred)["si_log"]


def eigen_errors(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """Eigen set (abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3) of 1-D arrays (N,) of valid depths.

    All NaN for N = 0.
    """
    gt, pred = _check_pair(gt, pred)
    if gt.size == 0:
        return {k: math.nan for k in METRIC_NAMES if k != "si_log"}
    out = _metrics_of_valid(gt, pred)
    del out["si_log"]
    return out


def _check_pair(gt: Any, pred: Any) -> tuple[np.ndarray, np.ndarray]:
    gt = np.asarray(gt, dtype=np.float64).ravel()
    pred = np.asarray(pred, dtype=np.float64).ravel()
    if gt.shape != pred.shape:
        raise ValueError(f"gt and pred must have the same number of values, got {gt.size} and {pred.size}")
    if gt.size and (not np.all(np.isfinite(gt)) or np.any(gt <= 0)):
        raise ValueError("gt values must be finite and > 0 (select the valid pixels first)")
    if pred.size and (not np.all(np.isfinite(pred)) or np.any(pred <= 0)):
        raise ValueError("pred values must be finite and > 0 (select the valid pixels first)")
    return gt, pred


def scale_factor(gt: np.ndarray, pred: np.ndarray, scaling: Scaling) -> float:
    """Scale s applied as ``s * pred`` for 1-D arrays of valid depths; 1.0 for NONE/GLOBAL_MEDIAN; NaN if empty."""
    gt, pred = _check_pair(gt, pred)
    return _scale_of_valid(gt, pred, scaling)


def _scale_of_valid(gt: np.ndarray, pred: np.ndarray, scaling: Scaling) -> float:
    if scaling in (Scaling.NONE, Scaling.GLOBAL_MEDIAN):
        return 1.0
    if gt.size == 0:
        return math.nan
    if scaling is Scaling.MEDIAN:
        return median_exact(gt) / median_exact(pred)
    if scaling is Scaling.LEAST_SQUARES:
        return float(np.dot(gt, pred) / np.dot(pred, pred))
    raise ValueError(f"unknown scaling {scaling!r}")


# --- the pipeline ----------------------------------------------------------------------------


@dataclass(frozen=True)
class _Selected:
    gt: np.ndarray  # (N,) valid ground truth, float64
    pred: np.ndarray  # (N,) matching predictions, unscaled, float64
    n_invalid_pred: int
    gt_source: np.ndarray  # the same values in the maps' own dtype (for the medians)
    pred_source: np.ndarray


def _select(gt: Any, pred: Any, protocol: DepthProtocol, mask: Any | None, name: str) -> _Selected:
    gt = _as_depth(f"{name}: ground truth", gt)
    pred = resize_prediction(_as_depth(f"{name}: prediction", pred), gt.shape, protocol.resize)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != gt.shape:
            raise InputError(f"{name}: mask shape {mask.shape} differs from ground truth shape {gt.shape}")
    valid = valid_gt_indices(gt, protocol, mask)   # the pixels of valid_gt_mask & mask, in row-major order
    gt_s, pred_s = gt.ravel()[valid], pred.ravel()[valid]
    bad = invalid_prediction_mask(pred_s)
    n_bad = int(bad.sum())
    if n_bad and protocol.invalid_prediction is InvalidPrediction.RAISE:
        raise InputError(f"{name}: {n_bad} of {gt_s.size} scored pixels have a NaN, infinite or "
                         "non-positive predicted depth")
    if n_bad:
        gt_s, pred_s = gt_s[~bad], pred_s[~bad]
    return _Selected(gt_s.astype(np.float64), pred_s.astype(np.float64), n_bad, gt_s, pred_s)


def _finish(sel: _Selected, scale: float, protocol: DepthProtocol) -> np.ndarray:
    pred = sel.pred * scale if scale != 1.0 else sel.pred
    if protocol.clamp_prediction:
        pred = np.clip(pred, protocol.min_depth, protocol.max_depth)
    return pred


def _image_metrics(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    return _metrics_of_valid(gt, pred)


class _Pooled:
    """Running sums for the POOLED aggregation (pixel-weighted over all images)."""

    def __init__(self) -> None:
        self.n = 0
        self.sums = dict.fromkeys(("d", "abs_rel", "sq_rel", "sq", "sq_log", "a1", "a2", "a3"), 0.0)
        self.d_parts: list[tuple[int, float, float]] = []  # (n, mean d, M2) per image, for var(d)

    def add(self, gt: np.ndarray, pred: np.ndarray) -> None:
        if gt.size == 0:
            return
        d = np.log(pred) - np.log(gt)
        diff = gt - pred
        ratio = np.maximum(gt / pred, pred / gt)
        self.n += gt.size
        s = self.sums
        s["abs_rel"] += float(np.sum(np.abs(diff) / gt))
        s["sq_rel"] += float(np.sum(diff**2 / gt))
        s["sq"] += float(np.sum(diff**2))
        s["sq_log"] += float(np.sum(d**2))
        for k in (1, 2, 3):
            s[f"a{k}"] += float(np.sum(ratio < DELTA_THRESHOLD_BASE**k))
        mean = float(d.mean())
        self.d_parts.append((gt.size, mean, float(np.sum((d - mean) ** 2))))

    def result(self) -> dict[str, float]:
        if self.n == 0:
            return dict.fromkeys(METRIC_NAMES, math.nan)
        # Chan et al. parallel combination of per-image means and M2 (numerically stable var).
        n_tot, mean_tot, m2_tot = 0, 0.0, 0.0
        for n, mean, m2 in self.d_parts:
            delta = mean - mean_tot
            n_new = n_tot + n
            mean_tot += delta * n / n_new
            m2_tot += m2 + delta**2 * n_tot * n / n_new
            n_tot = n_new
        s, n = self.sums, self.n
        return {
            "si_log": math.sqrt(m2_tot / n_tot),
            "abs_rel": s["abs_rel"] / n,
            "sq_rel": s["sq_rel"] / n,
            "rmse": math.sqrt(s["sq"] / n),
            "rmse_log": math.sqrt(s["sq_log"] / n),
            "a1": s["a1"] / n,
            "a2": s["a2"] / n,
            "a3": s["a3"] / n,
        }


def evaluate_depth(
    preds: Sequence[Any],
    gts: Sequence[Any],
    protocol: DepthProtocol = NO_PROTOCOL,
    *,
    masks: Sequence[Any | None] | None = None,
    names: Sequence[str] | None = None,
    scales: Sequence[float] | None = None,
) -> DepthEvaluation:
    """Score predicted depth maps against ground truth under ``protocol``.

    Args:
        preds: sequence of N predicted depth maps (metres), each hxw (resized to its GT's HxW
            per ``protocol.resize``). Any indexable sequence; with ``Scaling.GLOBAL_MEDIAN`` it
            is read twice (a lazy sequence that loads on access is fine).
        gts: sequence of N ground-truth depth maps, each HxW metres, invalid = 0/NaN/outside caps.
        protocol: :class:`DepthProtocol` (``KITTI_PROTOCOL``, ``NO_PROTOCOL`` or your own).
        masks: optional N boolean HxW masks (or None entries) ANDed into the valid set, e.g.
            moving-object pixels, or their complement, to score them separately.
        names: optional N frame names for the per-image records and error messages.
        scales: optional N scale factors (ground truth / prediction) used as they are instead of
            fitting one per image under ``protocol.scaling`` (not with ``GLOBAL_MEDIAN``). To
            score a subset of an image (``masks``) at the scale fitted on the whole image, as a
            median-scaled method is scaled, pass that image's :attr:`DepthImageResult.scale`:
            a scale fitted on the subset alone would hide the subset's own scale error.

    Returns:
        :class:`DepthEvaluation` with per-image results, the summary under
        ``protocol.aggregation`` and pixel/image counts.
    """
    n = len(preds)
    if len(gts) != n:
        raise InputError(f"{n} predictions but {len(gts)} ground-truth maps")
    if masks is not None and len(masks) != n:
        raise InputError(f"{len(masks)} masks for {n} images")
    if names is not None and len(names) != n:
        raise InputError(f"{len(names)} names for {n} images")
    names = [str(x) for x in names] if names is not None else [f"{i:06d}" for i in range(n)]
    if scales is not None:
        if len(scales) != n:
            raise InputError(f"{len(scales)} scales for {n} images")
        if protocol.scaling is Scaling.GLOBAL_MEDIAN:
            raise ValueError("scales replace the per-image fit; GLOBAL_MEDIAN fits one scale for the whole set")
        bad = [names[i] for i, x in enumerate(scales) if not (math.isfinite(float(x)) and float(x) > 0)]
        if bad:
            raise InputError(f"scales must be finite and positive; not for {bad[:5]}")

    def select(i: int) -> _Selected:
        return _select(gts[i], preds[i], protocol, None if masks is None else masks[i], names[i])

    global_scale: float | None = None
    if protocol.scaling is Scaling.GLOBAL_MEDIAN:
        ratios = []
        for i in range(n):
            sel = select(i)
            if sel.gt.size:
                ratios.append(median_exact(sel.gt_source) / median_exact(sel.pred_source))
        global_scale = float(np.median(ratios)) if ratios else math.nan

    per_image: list[DepthImageResult] = []
    pooled = _Pooled()
    for i in range(n):
        sel = select(i)
        if scales is not None:
            scale = float(scales[i])
        elif global_scale is not None:
            scale = global_scale
        else:
            # the medians read the maps' own dtype (the same values, see median_exact)
            scale = (_scale_of_valid(sel.gt_source, sel.pred_source, protocol.scaling)
                     if protocol.scaling is Scaling.MEDIAN else _scale_of_valid(sel.gt, sel.pred, protocol.scaling))
        if sel.gt.size:
            pred = _finish(sel, scale, protocol)
            metrics = _image_metrics(sel.gt, pred)
            if protocol.aggregation is Aggregation.POOLED:
                pooled.add(sel.gt, pred)
        else:
            metrics = dict.fromkeys(METRIC_NAMES, math.nan)
        per_image.append(DepthImageResult(names[i], int(sel.gt.size), sel.n_invalid_pred, float(scale), metrics))

    scored = [r for r in per_image if r.n_valid > 0]
    if protocol.aggregation is Aggregation.POOLED:
        summary = pooled.result()
    elif scored:
        summary = {k: float(np.mean([r.metrics[k] for r in scored])) for k in METRIC_NAMES}
    else:
        summary = dict.fromkeys(METRIC_NAMES, math.nan)
    return DepthEvaluation(
        protocol=protocol,
        per_image=tuple(per_image),
        summary=summary,
        n_images=n,
        n_images_empty=n - len(scored),
        n_valid_pixels=int(sum(r.n_valid for r in per_image)),
        n_invalid_pred=int(sum(r.n_invalid_pred for r in per_image)),
        global_scale=global_scale,
    )


def evaluate_depth_image(
    pred: Any, gt: Any, protocol: DepthProtocol = NO_PROTOCOL, *, mask: Any | None = None, name: str = "image",
    scale: float | None = None,
) -> DepthImageResult:
    """One image through the same pipeline (GLOBAL_MEDIAN needs several images: use evaluate_depth);
    ``scale``: use this scale factor instead of fitting one (``evaluate_depth``'s ``scales``)."""
    if protocol.scaling is Scaling.GLOBAL_MEDIAN:
        raise ValueError("GLOBAL_MEDIAN scaling needs the whole set of images: use evaluate_depth")
    return evaluate_depth([pred], [gt], protocol, masks=[mask], names=[name],
                          scales=None if scale is None else [scale]).per_image[0]
