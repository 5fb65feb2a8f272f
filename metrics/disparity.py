"""Disparity metrics: KITTI stereo 2015's D1 outlier rate, and depth <-> disparity.

Everything here is a pure numpy function; file reading lives in ``sfmbench.data`` and
``sfmbench.evaluate``.

Notation: disparity maps are HxW arrays in pixels of the rectified left image. A
*ground-truth* disparity is valid where it is finite and > 0 (the KITTI PNG stores 0 for
"no ground truth"; ``sfmbench.data.kitti_flow.read_disparity_png`` decodes it as 0). A
*predicted* disparity is an estimate where it is >= 0 (the devkit's ``isValid``: ``d >= 0``);
NaN or a negative value means "no estimate".

D1 (KITTI stereo 2015 devkit, ``evaluate_scene_flow.cpp``: ``disparityErrorsOutlier``)
---------------------------------------------------------------------------------------
1. Missing predictions are filled by :func:`interpolate_background` (the devkit's
   ``DisparityImage::interpolateBackground``, transcribed below): the D1 of a sparse map is
   the D1 of its devkit fill, *not* a count of its holes as bad pixels. The fraction of
   ground-truth pixels with an estimate before the fill is reported beside it (``density``).
2. At every pixel with valid ground truth ``g`` and filled prediction ``p`` (both float32,
   as the devkit stores them)::

       err = |g - p|                      (float32)
       bad = err > 3 px  AND  err / |g| > 0.05

   with ``err`` and ``err / |g|`` computed in float32 and compared with the double constants
   3.0 and 0.05, exactly as the devkit's C++ does (``float`` promoted to ``double`` in the
   comparison). This matters on the boundary: ``g = 80, p = 84`` gives ``err / g = 0.05f``,
   which is 0.0500000007 > 0.05, so the pixel is bad in the devkit and here.
3. ``D1 = 100 * n_bad / n_gt`` (percent) over the ground-truth pixels of the region; over
   several images the devkit *pools* the counts (``sum n_bad / sum n_gt``), which
   :class:`D1Result` addition does. With ``disp_occ_0`` ground truth (all pixels with ground
   truth) this is KITTI's "D1-all" (the ``_noc`` folders give the non-occluded variant).
   No valid ground-truth pixel gives ``n_gt = 0`` and D1 NaN.

A pixel the fill leaves without a value (only when a whole row of the prediction is empty
and valid rows lie both above and below it, or when the prediction is empty altogether)
keeps the devkit's invalid marker, -1 px, in the comparison, as the devkit does: it is bad
unless ``g + 1 <= 3`` or ``(g + 1) / g <= 0.05``.

Not reproduced: the devkit reads a submitted 16-bit PNG, so its predictions are first
truncated to multiples of 1/256 px (``(uint16_t)max(d * 256, 1)``); here a prediction is used
as given, rounded to float32 only.

Depth and disparity
-------------------
For a rectified pair with focal length ``fx`` (pixels) and baseline ``B`` (metres):
``disparity = fx * B / depth`` (the inverse, ``depth = fx * B / disparity``, is
``sfmbench.data.kitti_flow.disparity_to_depth``, which the KITTI loaders use). A depth prediction is
compared with the ground-truth disparity through the *same* ``fx * B`` that made the ground
truth's depth (a KITTI loader's intrinsics and ``Sequence.baseline_m``). Depth that is NaN,
+-inf or <= 0 ("no estimate") becomes NaN disparity (no estimate).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sfmbench.errors import InputError

from . import devkit_fill

#: KITTI 2015 outlier thresholds (devkit ``ABS_THRESH`` pixels, ``REL_THRESH`` fraction).
D1_ABS_THRESHOLD_PX = 3.0
D1_REL_THRESHOLD = 0.05
#: The devkit's value of a disparity pixel without an estimate (``DisparityImage::setInvalid``).
DEVKIT_INVALID_DISPARITY = -1.0
PERCENT = 100.0


@dataclass(frozen=True)
class D1Result:
    """Counts of one image (or, summed with ``+``, of several, pooled as the devkit pools them).

    ``n_gt``: pixels with valid ground truth; ``n_bad``: those that are outliers after the
    devkit fill; ``n_estimated``: those where the prediction had an estimate before the fill.
    """

    n_gt: int
    n_bad: int
    n_estimated: int

    @property
    def d1(self) -> float:
        """Outlier percentage 100 * n_bad / n_gt (0..100); NaN when n_gt == 0."""
        return PERCENT * self.n_bad / self.n_gt if self.n_gt else math.nan

    @property
    def density(self) -> float:
        """Fraction (0..1) of the ground-truth pixels with an estimate before the fill; NaN when n_gt == 0."""
        return self.n_estimated / self.n_gt if self.n_gt else math.nan

    def __add__(self, other: "D1Result") -> "D1Result":
        return D1Result(self.n_gt + other.n_gt, self.n_bad + other.n_bad, self.n_estimated + other.n_estimated)


def _as_map(name: str, arr: Any) -> np.ndarray:
    a = np.asarray(arr)
    if a.ndim != 2:
        raise InputError(f"{name}: expected an HxW map, got shape {a.shape}")
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise InputError(f"{name}: expected a numeric map, got dtype {a.dtype}")
    return a


def _check_focal_baseline(focal_baseline: float) -> float:
    fb = float(focal_baseline)
    if not (math.isfinite(fb) and fb > 0):
        raise InputError(f"fx * baseline must be a positive number (pixels * metres), got {focal_baseline}")
    return fb


def depth_to_disparity(depth: Any, focal_baseline: float) -> np.ndarray:
    """HxW depth (metres; NaN, +-inf or <= 0 = no estimate) -> HxW float64 disparity
    ``focal_baseline / depth`` (pixels), NaN where there is no estimate.

    ``focal_baseline`` = fx (pixels) * B (metres) of the rectified pair.
    """
    d = _as_map("depth", depth).astype(np.float64)
    fb = _check_focal_baseline(focal_baseline)
    ok = np.isfinite(d) & (d > 0)
    out = np.full(d.shape, np.nan)
    out[ok] = fb / d[ok]
    return out


def interpolate_background(disparity: Any) -> np.ndarray:
    """The KITTI devkit's fill of missing disparities (``io_disp.h``, ``interpolateBackground``).

    ``disparity``: HxW, pixels; an estimate where >= 0, none where NaN or < 0.
    Returns HxW float32: the filled map, with NaN where the fill leaves no value.

    The passes are :mod:`sfmbench.metrics.devkit_fill`'s: a run of holes inside a row takes the
    smaller (farther) of its two neighbouring disparities, the row's ends are extrapolated,
    then the columns' ends; a row with no estimate between complete rows stays empty.
    """
    d = _as_map("disparity", disparity).astype(np.float32)
    return devkit_fill.interpolate_background(d, ~np.isnan(d) & (d >= 0))


def d1_outliers(pred_disparity: Any, gt_disparity: Any) -> np.ndarray:
    """HxW bool: the devkit's outliers ``|g - p| > 3 px and |g - p| / |g| > 0.05`` (float32
    arithmetic, see the module doc) of a *complete* prediction ``p`` (NaN is compared as the
    devkit's invalid marker -1) against ground truth ``g``; False where ``g`` is not valid."""
    p = _as_map("prediction disparity", pred_disparity).astype(np.float32)
    g = _as_map("ground-truth disparity", gt_disparity).astype(np.float32)
    if p.shape != g.shape:
        raise InputError(f"prediction disparity {p.shape} and ground truth {g.shape} differ in shape")
    gt_valid = np.isfinite(g) & (g > 0)
    p = np.where(np.isnan(p), np.float32(DEVKIT_INVALID_DISPARITY), p)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        err = np.abs(g - p)                                  # float32, as the devkit
        rel = err / np.abs(g)                                # float32 quotient, as the devkit
        # compare as doubles: the devkit's float-vs-double comparison (numpy would otherwise
        # round the Python constants to float32)
        bad = (err.astype(np.float64) > D1_ABS_THRESHOLD_PX) & (rel.astype(np.float64) > D1_REL_THRESHOLD)
    return bad & gt_valid


def d1_image(pred_disparity: Any, gt_disparity: Any, *, mask: Any | None = None, name: str = "image") -> D1Result:
    """D1 counts of one image (module doc): fill ``pred_disparity`` as the devkit does, then
    count the outliers over the valid ground-truth pixels (inside ``mask``, HxW bool, if given).

    ``pred_disparity``: HxW pixels (NaN or < 0 = no estimate); ``gt_disparity``: HxW pixels
    (0 or NaN = no ground truth; negative or +inf values are an error).
    """
    p = _as_map(f"{name}: prediction disparity", pred_disparity)
    g = _as_map(f"{name}: ground-truth disparity", gt_disparity).astype(np.float64)
    if p.shape != g.shape:
        raise InputError(f"{name}: prediction disparity {p.shape} and ground truth {g.shape} differ in shape")
    if np.any(g < 0) or np.any(np.isposinf(g)):
        raise InputError(f"{name}: ground-truth disparity must be >= 0 and finite (0 or NaN = no ground truth)")
    gt_valid = np.isfinite(g) & (g > 0)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != g.shape:
            raise InputError(f"{name}: mask shape {m.shape} differs from the ground truth's {g.shape}")
        gt_valid &= m.astype(bool)
    p32 = p.astype(np.float32)
    estimated = ~np.isnan(p32) & (p32 >= 0)
    bad = d1_outliers(interpolate_background(p32), np.where(gt_valid, g, 0.0))
    return D1Result(int(gt_valid.sum()), int(bad.sum()), int((estimated & gt_valid).sum()))


def d1_image_from_depth(pred_depth: Any, gt_disparity: Any, focal_baseline: float, *, mask: Any | None = None,
                        name: str = "image") -> D1Result:
    """:func:`d1_image` of a depth prediction (HxW metres; 0/NaN = no estimate) converted with
    ``focal_baseline`` = fx * B (:func:`depth_to_disparity`), the same that made the ground truth's depth."""
    return d1_image(depth_to_disparity(pred_depth, focal_baseline), gt_disparity, mask=mask, name=name)
