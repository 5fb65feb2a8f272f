"""Optical flow: end-point error (EPE) and KITTI 2015's Fl outlier rate, as the KITTI devkits compute them.

Flow fields are HxWx2 (u, v) in pixels, from frame t to t+1. For a pixel with ground-truth
flow g and prediction p, ``epe = |p - g|`` (Euclidean, float64) and the pixel is an *outlier*
when ``|g - p| > 3 px AND |g - p| / |g| > 0.05``, in the 2015 devkit's float32 arithmetic
(``f_dist > ABS_THRESH && f_dist / f_mag > REL_THRESH``, see :func:`outliers`): |g| = 0 gives
inf, so any error above 3 px is then an outlier.

Regions of an image, from the ground truth's two validity masks (``flow_occ`` valid = every
pixel with ground truth, ``flow_noc`` valid = its non-occluded subset) and the object map
(``obj_map``: 0 = background, k > 0 = object k; the 2015 devkit's ``O_map``):

* ``all``, ``bg``, ``fg``: the ``flow_occ`` pixels; all of them, those with obj_map 0, those
  with obj_map > 0 (KITTI's "Fl-all", "Fl-bg", "Fl-fg" over *all* pixels, its leaderboard's
  default);
* ``noc``, ``noc_bg``, ``noc_fg``: the same over the ``flow_noc`` pixels (the values are
  ``flow_occ``'s, which equal ``flow_noc``'s there);
* ``occ``: the occluded pixels only, ``flow_occ & ~flow_noc``.

Without ``valid_noc`` only ``all`` (and ``bg``/``fg``) are reported; without an object map,
no ``bg``/``fg`` regions.

Aggregation over images, each as its devkit does:

* **Fl** is *pooled*: ``100 * sum(outliers) / sum(valid)`` over every image (the 2015 devkit
  accumulates the counts of its 200 images before dividing);
* **EPE** is the *mean over images of the per-image mean* EPE (the 2012 devkit's
  ``flowErrorsAverage`` per image, then the mean over images of ``stats_*_avg.txt``; the 2015
  devkit reports no EPE). An image with no pixel in a region is left out of that region's mean.
  :meth:`FlowEvaluation.epe_pooled` gives ``sum(epe) / sum(valid)`` for comparison.

Missing predictions: a prediction must be finite at every pixel it is scored on (else
InputError: we never guess silently). A file format that marks pixels as missing (a KITTI flow
PNG's blue channel 0, Middlebury's unknown flag) is filled first with :func:`fill_missing`,
the devkit's ``FlowImage::interpolateBackground``, and its density reported.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sfmbench.errors import InputError

from . import devkit_fill

FL_ABS_THRESHOLD_PX = 3.0
FL_REL_THRESHOLD = 0.05
#: Every region name, in table order.
REGIONS = ("all", "bg", "fg", "noc", "noc_bg", "noc_fg", "occ")


@dataclass(frozen=True)
class FlowRegionResult:
    """Counts of one region: valid pixels, outliers, and the sum of their end-point errors (px)."""

    n_valid: int
    n_outliers: int
    epe_sum: float

    @property
    def epe(self) -> float:
        """Mean end-point error (px) over the region's pixels; NaN when it has none."""
        return self.epe_sum / self.n_valid if self.n_valid else math.nan

    @property
    def fl(self) -> float:
        """Outlier percentage (0..100); NaN when the region has no pixel."""
        return 100.0 * self.n_outliers / self.n_valid if self.n_valid else math.nan

    def __add__(self, other: "FlowRegionResult") -> "FlowRegionResult":
        return FlowRegionResult(self.n_valid + other.n_valid, self.n_outliers + other.n_outliers,
                                self.epe_sum + other.epe_sum)


EMPTY = FlowRegionResult(0, 0, 0.0)


def _none_if_nan(x: float) -> float | None:
    return None if math.isnan(x) else x


@dataclass(frozen=True)
class FlowEvaluation:
    """Per-image region counts (``per_image[i][region]``) and their aggregates over images."""

    per_image: tuple[dict[str, FlowRegionResult], ...] = field(repr=False)
    names: tuple[str, ...] = ()

    @property
    def regions(self) -> tuple[str, ...]:
        present = {k for r in self.per_image for k in r}
        return tuple(k for k in REGIONS if k in present)

    def pooled(self, region: str) -> FlowRegionResult:
        """The region's counts summed over every image."""
        return sum((r.get(region, EMPTY) for r in self.per_image), EMPTY)

    def fl(self, region: str) -> float:
        """Fl (%) of the region, pooled over images (the 2015 devkit's accumulation)."""
        return self.pooled(region).fl

    def images_with(self, region: str) -> list[dict[str, FlowRegionResult]]:
        """The per-image results that have a pixel in ``region``."""
        return [r for r in self.per_image if region in r and r[region].n_valid]

    def epe(self, region: str) -> float:
        """Mean over images (with a pixel in the region) of each image's mean EPE (px)."""
        values = [r[region].epe for r in self.images_with(region)]
        return float(np.mean(values)) if values else math.nan

    def epe_pooled(self, region: str) -> float:
        """``sum(epe) / sum(valid)`` over every image (px)."""
        return self.pooled(region).epe

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"n_images": len(self.per_image)}
        for k in self.regions:
            p = self.pooled(k)
            out[k] = {"epe": _none_if_nan(self.epe(k)), "epe_pooled": _none_if_nan(p.epe),
                      "fl": _none_if_nan(p.fl), "n_valid": p.n_valid, "n_outliers": p.n_outliers,
                      "n_images": len(self.images_with(k))}
        return out


def _as_flow(name: str, f: Any) -> np.ndarray:
    a = np.asarray(f)
    if a.ndim != 3 or a.shape[-1] != 2:
        raise InputError(f"{name}: expected an HxWx2 flow field, got shape {a.shape}")
    return a


def _shaped(name: str, m: Any, shape: tuple[int, int]) -> np.ndarray:
    a = np.asarray(m)
    if a.shape != shape:
        raise InputError(f"{name}: expected an HxW array of {shape}, got shape {a.shape}")
    return a


def _as_mask(name: str, m: Any, shape: tuple[int, int]) -> np.ndarray:
    return _shaped(name, m, shape).astype(bool, copy=False)


def end_point_error(pred: Any, gt: Any) -> np.ndarray:
    """HxW per-pixel |pred - gt| (px) of two HxWx2 flow fields (px)."""
    p, g = _as_flow("pred", pred), _as_flow("gt", gt)
    if p.shape != g.shape:
        raise InputError(f"prediction flow {p.shape} and ground truth {g.shape} differ in shape")
    d = p.astype(np.float64) - g
    return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)


def outliers(pred: Any, gt: Any) -> np.ndarray:
    """HxW bool KITTI 2015 outliers of HxWx2 ``pred`` against ``gt`` (px), as the devkit's C++
    computes them: ``f_dist = |g - p|`` and ``f_mag = |g|`` in float32, the quotient
    ``f_dist / f_mag`` in float32, each compared with the double constants 3.0 and 0.05 (a
    ``float`` promoted to ``double``). On the boundary this matters: g = (80, 0), p = (84, 0)
    gives the quotient 0.05f = 0.0500000007 > 0.05, an outlier in the devkit and here. |g| = 0
    gives inf (an outlier whenever the error exceeds 3 px). NaN anywhere is not an outlier."""
    p = _as_flow("pred", pred).astype(np.float32)
    g = _as_flow("gt", gt).astype(np.float32)
    d = g - p
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        f_dist = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])          # float32
        f_mag = np.sqrt(g[..., 0] * g[..., 0] + g[..., 1] * g[..., 1])           # float32
        rel = f_dist / f_mag                                                      # float32 quotient
    # compared in float64, as C++ promotes the float to the double constants (numpy would
    # otherwise round the Python constants to float32)
    return (f_dist.astype(np.float64) > FL_ABS_THRESHOLD_PX) & (rel.astype(np.float64) > FL_REL_THRESHOLD)


def flow_image_errors(pred: Any, gt: Any, valid_occ: Any | None = None, valid_noc: Any | None = None,
                      obj_map: Any | None = None, *, name: str = "image") -> dict[str, FlowRegionResult]:
    """Region counts of one image (see the module doc for the regions).

    pred, gt: HxWx2 px. valid_occ: HxW bool, the pixels with ground truth (default: gt finite in
    both channels). valid_noc: HxW bool or None (then no ``noc*``/``occ`` regions). obj_map:
    HxW int (0 background, > 0 objects) or None (then no ``bg``/``fg`` regions). The ground truth
    must be finite at its valid pixels and the prediction at every scored pixel (else InputError
    naming ``name``).
    """
    g = _as_flow(f"{name}: ground truth", gt)
    p = _as_flow(f"{name}: prediction", pred)
    hw = g.shape[:2]
    if p.shape != g.shape:
        raise InputError(f"{name}: prediction flow {p.shape[1]}x{p.shape[0]} differs from the ground truth's "
                         f"{g.shape[1]}x{g.shape[0]}")
    g_finite = np.isfinite(g).all(axis=-1)
    vo = g_finite if valid_occ is None else _as_mask(f"{name}: occ validity", valid_occ, hw)
    if not g_finite[vo].all():
        raise InputError(f"{name}: ground-truth flow is NaN/inf at pixels marked valid")
    bad = int(np.count_nonzero(vo & ~np.isfinite(p).all(axis=-1)))
    if bad:
        raise InputError(f"{name}: {bad} of {int(vo.sum())} pixels with ground truth have a NaN/inf predicted flow")
    g0 = np.where(vo[..., None], g, 0.0)
    p0 = np.where(vo[..., None], p, 0.0)
    epe = np.where(vo, end_point_error(p0, g0), 0.0)
    out = outliers(p0, g0) & vo

    def counts(mask: np.ndarray) -> FlowRegionResult:
        return FlowRegionResult(int(np.count_nonzero(mask)), int(np.count_nonzero(out & mask)), float(epe[mask].sum()))

    sets = {"all": vo}
    if valid_noc is not None:
        vn = _as_mask(f"{name}: noc validity", valid_noc, hw) & vo
        sets.update(noc=vn, occ=vo & ~vn)
    res = {k: counts(m) for k, m in sets.items()}
    if obj_map is not None:
        fg = _shaped(f"{name}: object map", obj_map, hw) > 0
        for prefix, base in (("", vo), ("noc_", sets.get("noc"))):
            if base is not None:
                res[prefix + "bg"] = counts(base & ~fg)
                res[prefix + "fg"] = counts(base & fg)
    return {k: res[k] for k in REGIONS if k in res}


def evaluate_flow(preds: Sequence[Any], gts: Sequence[Any], valid_occ: Sequence[Any] | None = None,
                  valid_noc: Sequence[Any] | None = None, obj_maps: Sequence[Any] | None = None, *,
                  names: Sequence[str] | None = None) -> FlowEvaluation:
    """:func:`flow_image_errors` of N images (lists of the same per-image arguments; None = not given)."""
    n = len(preds)
    for what, seq in (("ground-truth flows", gts), ("occ masks", valid_occ), ("noc masks", valid_noc),
                      ("object maps", obj_maps), ("names", names)):
        if seq is not None and len(seq) != n:
            raise InputError(f"{n} predicted flows but {len(seq)} {what}")
    labels = [str(x) for x in names] if names is not None else [f"{i:06d}" for i in range(n)]
    per_image = tuple(
        flow_image_errors(preds[i], gts[i], None if valid_occ is None else valid_occ[i],
                          None if valid_noc is None else valid_noc[i], None if obj_maps is None else obj_maps[i],
                          name=labels[i])
        for i in range(n))
    return FlowEvaluation(per_image, tuple(labels))


def fill_missing(flow: Any, valid: Any) -> np.ndarray:
    """The 2015 devkit's ``FlowImage::interpolateBackground``: HxWx2 flow (px) with HxW bool
    ``valid`` (the estimates; a non-finite value is missing too) -> HxWx2 float32 flow with a value at every pixel.

    Each component is filled alone by :func:`sfmbench.metrics.devkit_fill.interpolate_background`
    (a run of holes inside a row takes the smaller of its two neighbours' values, the row's
    ends are extrapolated, then the columns' ends); a fully missing row *between* filled rows,
    and an image with no estimate at all, keep the devkit's value of a missing pixel: zero flow.
    """
    f = _as_flow("flow", flow)
    v = _as_mask("flow validity", valid, f.shape[:2]) & np.isfinite(f).all(axis=-1)
    out = np.stack([devkit_fill.interpolate_background(f[..., c], v) for c in range(2)], axis=-1)
    return np.nan_to_num(out, nan=0.0).astype(np.float32, copy=False)
