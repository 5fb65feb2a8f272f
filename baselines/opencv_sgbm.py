"""``opencv_sgbm``: dense classical stereo, OpenCV's semi-global block matching (Hirschmueller 2008).

Per frame of a rectified pair (left = the sequence's frames, right = ``sequence.right_frames``,
which the row must be granted at test time: ``MethodSpec(inputs={"stereo"})``):

1. both colour images are padded on the left by ``numDisparities`` columns (border replicated),
   so that pixels near the left edge, whose match lies in the right image for the small
   disparities, are matched too (SGBM leaves the leftmost ``numDisparities`` columns of its
   input without an estimate); the padding is cropped off the result;
2. ``cv2.StereoSGBM`` (mode ``3way`` by default) with ``P1 = 8 * cn * blockSize^2`` and
   ``P2 = 32 * cn * blockSize^2`` (cn = 3 channels), a uniqueness ratio, and OpenCV's speckle
   filter; ``numDisparities`` covers the depths from ``min_depth_m`` on:
   ``ceil(fx * B / min_depth_m / 16) * 16`` (OpenCV wants a multiple of 16), unless given;
3. optionally (``wls=True``) the weighted-least-squares filter of ``cv2.ximgproc``
   (``createDisparityWLSFilter``) guided by the left image, with the right view's disparity
   from ``createRightMatcher`` for its left-right consistency confidence; off by default (on
   the real KITTI frame it raised D1 and the SI log RMSE; see the issue's closing note);
4. SGBM's fixed-point output is divided by 16 (``SGBM_DISPARITY_SCALE``); values below
   ``minDisparity`` mark "no estimate"; ``depth = fx * B / disparity``
   (:func:`sfmbench.data.kitti_flow.disparity_to_depth`), 0 where there is no estimate or the
   disparity is 0 (never a negative or infinite depth).

Metric depth (``depth_scale = Scale.METRIC``): the scale comes from the rig's known baseline. It
learns nothing (no ``fit``). ``cv2`` is imported lazily.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..data.kitti_flow import disparity_to_depth
from ..errors import PluginError
from ..models.base import FitContext, Method
from ..scale import Scale
from ..types import Capability, Prediction, Sequence, Supervision

#: OpenCV requires numDisparities to be a positive multiple of this.
DISPARITY_MULTIPLE = 16
#: StereoSGBM returns disparity as 16-bit fixed point: pixels * 16.
SGBM_DISPARITY_SCALE = 16.0
#: Nearest depth (metres) the default disparity range covers: KITTI's 1242-pixel images
#: (fx * B = 721.5 * 0.54 m) then search 272 disparities, beyond the ~230 px of its nearest
#: ground truth; the built-in 416-pixel scenes search 96.
DEFAULT_MIN_DEPTH_M = 1.5
DEFAULT_MIN_DISPARITY = 0
DEFAULT_BLOCK_SIZE = 5
#: OpenCV's suggested smoothness penalties: P = factor * channels * blockSize^2.
P1_FACTOR = 8
P2_FACTOR = 32
DEFAULT_UNIQUENESS_RATIO = 10       # percent
DEFAULT_SPECKLE_WINDOW = 200        # pixels of a connected region; 0 = no speckle filter
DEFAULT_SPECKLE_RANGE = 2           # disparity variation inside a region (OpenCV multiplies by 16)
DEFAULT_DISP12_MAX_DIFF = 1         # pixels; <= 0 switches OpenCV's internal left-right check off
DEFAULT_PREFILTER_CAP = 63
#: WLS filter (cv2.ximgproc) smoothness and edge sensitivity, the values of OpenCV's sample.
DEFAULT_WLS_LAMBDA = 8000.0
DEFAULT_WLS_SIGMA_COLOR = 1.5
MODES = ("sgbm", "3way", "hh", "hh4")
CHANNELS = 3


def _mode_flag(cv2, mode: str) -> int:
    return {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
            "hh": cv2.STEREO_SGBM_MODE_HH, "hh4": cv2.STEREO_SGBM_MODE_HH4}[mode]


@dataclass(frozen=True)
class SGBMConfig:
    """Matcher settings (see the module doc). ``num_disparities`` None = from ``min_depth_m``."""

    min_depth_m: float = DEFAULT_MIN_DEPTH_M
    num_disparities: int | None = None
    min_disparity: int = DEFAULT_MIN_DISPARITY
    block_size: int = DEFAULT_BLOCK_SIZE
    mode: str = "3way"
    uniqueness_ratio: int = DEFAULT_UNIQUENESS_RATIO
    speckle_window: int = DEFAULT_SPECKLE_WINDOW
    speckle_range: int = DEFAULT_SPECKLE_RANGE
    disp12_max_diff: int = DEFAULT_DISP12_MAX_DIFF
    prefilter_cap: int = DEFAULT_PREFILTER_CAP
    pad_left: bool = True
    wls: bool = False
    wls_lambda: float = DEFAULT_WLS_LAMBDA
    wls_sigma_color: float = DEFAULT_WLS_SIGMA_COLOR

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_depth_m) and self.min_depth_m > 0):
            raise ValueError(f"opencv_sgbm: min_depth_m must be positive, got {self.min_depth_m}")
        if self.num_disparities is not None and (self.num_disparities <= 0
                                                 or self.num_disparities % DISPARITY_MULTIPLE):
            raise ValueError(f"opencv_sgbm: num_disparities must be a positive multiple of {DISPARITY_MULTIPLE}, "
                             f"got {self.num_disparities}")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"opencv_sgbm: block_size must be odd and >= 1, got {self.block_size}")
        if self.mode not in MODES:
            raise ValueError(f"opencv_sgbm: mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.min_disparity < 0:
            raise ValueError(f"opencv_sgbm: min_disparity must be >= 0 (a negative disparity has no depth), "
                             f"got {self.min_disparity}")
        if not (self.wls_lambda > 0 and self.wls_sigma_color > 0):
            raise ValueError("opencv_sgbm: wls_lambda and wls_sigma_color must be positive")


def num_disparities_for(focal_baseline: float, min_depth_m: float) -> int:
    """Disparities (a multiple of 16) that cover depths from ``min_depth_m`` (metres) on, for
    ``focal_baseline`` = fx (pixels) * B (metres): ``ceil(fx * B / min_depth_m / 16) * 16``."""
    if not (math.isfinite(focal_baseline) and focal_baseline > 0 and min_depth_m > 0):
        raise ValueError(f"need positive fx * B and min depth, got {focal_baseline} and {min_depth_m}")
    return max(DISPARITY_MULTIPLE, int(math.ceil(focal_baseline / min_depth_m / DISPARITY_MULTIPLE)) * DISPARITY_MULTIPLE)


def _as_rgb_u8(name: str, image: Any) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != CHANNELS:
        raise ValueError(f"{name}: expected an HxWx3 image, got shape {img.shape}")
    if img.dtype != np.uint8:   # float in [0, 1], as Frame allows
        img = np.clip(np.asarray(img, dtype=np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def sgbm_disparity(left: Any, right: Any, num_disparities: int, cfg: SGBMConfig = SGBMConfig()) -> np.ndarray:
    """Disparity of the left image of a rectified pair.

    ``left``, ``right``: HxWx3 RGB (uint8, or float in [0, 1]), the same size.
    ``num_disparities``: a positive multiple of 16 (``cfg.num_disparities`` is not read here).
    Returns HxW float32 disparity in pixels (left x minus right x), NaN = no estimate.
    """
    import cv2

    L, R = _as_rgb_u8("left image", left), _as_rgb_u8("right image", right)
    if L.shape != R.shape:
        raise ValueError(f"left {L.shape} and right {R.shape} images differ in size")
    if num_disparities <= 0 or num_disparities % DISPARITY_MULTIPLE:
        raise ValueError(f"num_disparities must be a positive multiple of {DISPARITY_MULTIPLE}, got {num_disparities}")
    area = cfg.block_size * cfg.block_size
    matcher = cv2.StereoSGBM_create(
        minDisparity=cfg.min_disparity, numDisparities=int(num_disparities), blockSize=cfg.block_size,
        P1=P1_FACTOR * CHANNELS * area, P2=P2_FACTOR * CHANNELS * area, disp12MaxDiff=cfg.disp12_max_diff,
        preFilterCap=cfg.prefilter_cap, uniquenessRatio=cfg.uniqueness_ratio,
        speckleWindowSize=cfg.speckle_window, speckleRange=cfg.speckle_range, mode=_mode_flag(cv2, cfg.mode))
    pad = int(num_disparities) + cfg.min_disparity if cfg.pad_left else 0
    if pad:
        L = cv2.copyMakeBorder(L, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        R = cv2.copyMakeBorder(R, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = matcher.compute(L, R)
    if cfg.wls:
        right_matcher = cv2.ximgproc.createRightMatcher(matcher)
        raw_right = right_matcher.compute(R, L)
        wls = cv2.ximgproc.createDisparityWLSFilter(matcher)
        wls.setLambda(float(cfg.wls_lambda))
        wls.setSigmaColor(float(cfg.wls_sigma_color))
        raw = wls.filter(raw, L, disparity_map_right=raw_right)
    raw = np.asarray(raw)[:, pad:]
    disparity = raw.astype(np.float32) / np.float32(SGBM_DISPARITY_SCALE)
    disparity[raw < cfg.min_disparity * SGBM_DISPARITY_SCALE] = np.nan
    return disparity


class OpenCVSGBM(Method):
    """Dense stereo depth from the rectified pair (needs the right image at test time); metric."""

    name = "opencv_sgbm"
    capabilities = frozenset({Capability.DEPTH})
    supervision = frozenset({Supervision.NONE})
    pose_scale = Scale.NONE
    depth_scale = Scale.METRIC

    def __init__(self, **config: Any):
        self.cfg = SGBMConfig(**config)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, **asdict(self.cfg), "p1_factor": P1_FACTOR, "p2_factor": P2_FACTOR,
                "channels": CHANNELS}

    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        if sequence.right_frames is None or sequence.baseline_m is None:
            raise PluginError(f"opencv_sgbm needs the right image and the baseline of {sequence.name!r} at test "
                              "time: the row must be granted them (MethodSpec(inputs={'stereo'})) and the data "
                              "must be a rectified stereo pair")
        fx, baseline = sequence.intrinsics.fx, float(sequence.baseline_m)
        n_disp = self.cfg.num_disparities or num_disparities_for(fx * baseline, self.cfg.min_depth_m)
        out = []
        for frame, right in zip(sequence.frames, sequence.right_frames):
            disparity = sgbm_disparity(frame.image, right.image, n_disp, self.cfg)
            depth = disparity_to_depth(disparity, fx, baseline)   # NaN and 0 px -> 0 m (no estimate)
            out.append(Prediction(depth=depth, info={"num_disparities": n_disp,
                                                     "density": float(np.mean(depth > 0))}))
        return out
