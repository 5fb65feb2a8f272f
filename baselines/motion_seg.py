"""``motion_seg_classical``: moving-object masks from dense flow that disagrees with the camera motion.

Per pair (i, i+1):

1. Dense flow from frame i to i+1 (OpenCV DIS, or Farneback).
2. The dominant (camera) motion, fitted with MAGSAC++ on flow correspondences sampled on a
   grid: a homography when it explains at least ``homography_inlier_ratio`` of them (static,
   rotating or far-away scenes, planar background), else a fundamental matrix (general
   motion; needs no intrinsics, so MoSeg's unknown cameras are fine).
3. Residual per pixel: ``|H x - (x + flow)|`` for a homography, the symmetric distance of
   ``x + flow`` to the epipolar line of x for a fundamental matrix (motion along the epipolar
   line is invisible to this model, a known limitation of two-view classical segmentation).
4. Moving probability ``sigmoid((residual - residual_threshold_px) / softness_px)``, after a
   median filter; the moving pixels are grouped into at most K masks, ordered by area:
   ``grouping="components"`` (default) takes the K largest connected components of the
   moving pixels (after a 3x3 opening; components under ``min_moving_fraction`` dropped);
   ``grouping="kmeans"`` clusters them by k-means (k-means++ init from ``ctx.seed``) on
   (residual flow, position). Mask k = probability x [pixel in group k]. With fewer than
   ``min_moving_fraction`` moving pixels the masks are all zero. Forcing one object into K
   k-means clusters can split it, hence the default (docs/baselines.md).

Output: ``Prediction.masks`` KxHxW float32 in [0, 1] and ``Prediction.flow`` HxWx2 for pairs;
None for the last frame. ``info`` names the model used and the moving fraction. Lens distortion
(``Intrinsics.distortion``) is not needed: the method uses no intrinsics (MoSeg has none) and
fits its motion models to the stored pixels.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..models.base import FitContext, Method
from ..scale import Scale
from ..types import Capability, Prediction, Sequence, Supervision
from .dense_flow import ALGORITHMS, dense_flow
from .features import to_gray_u8

DEFAULT_NUM_MASKS = 3                 # the paper's K
FLOW_METHODS = ALGORITHMS
MOTION_MODELS = ("auto", "homography", "fundamental")
GROUPINGS = ("components", "kmeans")
#: Grid spacing (pixels) of the correspondences the camera motion is fitted on.
DEFAULT_SAMPLE_STRIDE = 8
#: RANSAC threshold for the camera-motion fit (pixels).
DEFAULT_FIT_THRESHOLD_PX = 1.0
#: A homography is used when it explains this fraction of the sampled correspondences (a
#: static or rotating camera; a translating one gets the fundamental matrix: docs/baselines.md).
DEFAULT_HOMOGRAPHY_INLIER_RATIO = 0.7
#: Residual (pixels) above which a pixel is moving, and the width of the soft transition.
DEFAULT_RESIDUAL_THRESHOLD_PX = 1.5
DEFAULT_SOFTNESS_PX = 0.5
#: Median filter on the residual (pixels, odd).
DEFAULT_MEDIAN_KSIZE = 5
#: Below this fraction of moving pixels the pair has no moving object.
DEFAULT_MIN_MOVING_FRACTION = 0.002
#: Weight of position against flow residual in the clustering features.
DEFAULT_POSITION_WEIGHT = 0.5
KMEANS_ITERS = 30
KMEANS_MAX_POINTS = 20000


@dataclass(frozen=True)
class MotionSegConfig:
    num_masks: int = DEFAULT_NUM_MASKS
    flow: str = "dis"
    motion_model: str = "auto"
    sample_stride: int = DEFAULT_SAMPLE_STRIDE
    fit_threshold_px: float = DEFAULT_FIT_THRESHOLD_PX
    homography_inlier_ratio: float = DEFAULT_HOMOGRAPHY_INLIER_RATIO
    residual_threshold_px: float = DEFAULT_RESIDUAL_THRESHOLD_PX
    softness_px: float = DEFAULT_SOFTNESS_PX
    median_ksize: int = DEFAULT_MEDIAN_KSIZE
    min_moving_fraction: float = DEFAULT_MIN_MOVING_FRACTION
    position_weight: float = DEFAULT_POSITION_WEIGHT
    grouping: str = "components"

    def __post_init__(self) -> None:
        if self.grouping not in GROUPINGS:
            raise ValueError(f"motion_seg_classical: grouping must be one of {GROUPINGS}, got {self.grouping!r}")
        if self.num_masks < 1:
            raise ValueError(f"motion_seg_classical: num_masks must be >= 1, got {self.num_masks}")
        if self.flow not in FLOW_METHODS:
            raise ValueError(f"motion_seg_classical: flow must be one of {FLOW_METHODS}, got {self.flow!r}")
        if self.motion_model not in MOTION_MODELS:
            raise ValueError(f"motion_seg_classical: motion_model must be one of {MOTION_MODELS}, got {self.motion_model!r}")
        if self.median_ksize < 1 or self.median_ksize % 2 == 0:
            raise ValueError(f"motion_seg_classical: median_ksize must be odd and >= 1, got {self.median_ksize}")
        if not (self.softness_px > 0 and self.residual_threshold_px > 0 and self.fit_threshold_px > 0):
            raise ValueError("motion_seg_classical: thresholds and softness must be > 0")


def homography_residual(flow: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(HxW residual pixels, HxWx2 residual flow) of ``flow`` against homography H (3x3)."""
    h, w = flow.shape[:2]
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    p = np.stack([u, v, np.ones_like(u)], -1) @ np.asarray(H, np.float64).T
    with np.errstate(divide="ignore", invalid="ignore"):
        pred = p[..., :2] / p[..., 2:3] - np.stack([u, v], -1)
    res = flow.astype(np.float64) - pred
    return np.linalg.norm(res, axis=-1), res


def epipolar_residual(flow: np.ndarray, F: np.ndarray) -> np.ndarray:
    """HxW symmetric epipolar distance (pixels) of x + flow to the line F x, and of x to F^T (x + flow)."""
    h, w = flow.shape[:2]
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    x0 = np.stack([u, v, np.ones_like(u)], -1)
    x1 = np.stack([u + flow[..., 0], v + flow[..., 1], np.ones_like(u)], -1)
    F = np.asarray(F, np.float64)
    l1 = x0 @ F.T          # lines in image 1
    l0 = x1 @ F            # lines in image 0
    alg = np.sum(x1 * l1, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        d1 = np.abs(alg) / np.hypot(l1[..., 0], l1[..., 1])
        d0 = np.abs(alg) / np.hypot(l0[..., 0], l0[..., 1])
    return np.nan_to_num(0.5 * (d0 + d1), nan=0.0, posinf=0.0)


def kmeans(points: np.ndarray, k: int, seed: int, iters: int = KMEANS_ITERS) -> np.ndarray:
    """kxD centres of NxD ``points`` (k-means++ init from ``seed``, Lloyd iterations); k <= N."""
    rng = np.random.default_rng(seed)
    n = len(points)
    centres = [points[rng.integers(n)]]
    for _ in range(1, k):
        d2 = np.min([np.sum((points - c) ** 2, 1) for c in centres], axis=0)
        total = d2.sum()
        centres.append(points[rng.choice(n, p=d2 / total)] if total > 0 else points[rng.integers(n)])
    centres = np.array(centres)
    for _ in range(iters):
        labels = np.argmin(((points[:, None, :] - centres[None]) ** 2).sum(-1), 1)
        new = np.array([points[labels == j].mean(0) if np.any(labels == j) else centres[j] for j in range(k)])
        if np.allclose(new, centres):
            break
        centres = new
    return centres


class ClassicalMotionSeg(Method):
    """Flow-vs-camera-motion residual segmentation into K masks; see the module docstring."""

    name = "motion_seg_classical"
    capabilities = frozenset({Capability.MASKS, Capability.FLOW})
    supervision = frozenset({Supervision.NONE})
    pose_scale = Scale.NONE
    depth_scale = Scale.NONE

    def __init__(self, **config: Any):
        self.cfg = MotionSegConfig(**config)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, **asdict(self.cfg)}

    def fit_camera_motion(self, flow: np.ndarray) -> tuple[str, np.ndarray | None, float]:
        """(model name, 3x3 matrix or None, inlier ratio) of the dominant motion of ``flow``."""
        import cv2

        cfg = self.cfg
        h, w = flow.shape[:2]
        s = cfg.sample_stride
        v, u = np.mgrid[s // 2:h:s, s // 2:w:s].reshape(2, -1).astype(np.float64)
        f = flow[v.astype(int), u.astype(int)].astype(np.float64)
        x0 = np.stack([u, v], 1)
        x1 = x0 + f
        if len(x0) < 8:
            return "none", None, 0.0
        ratio_h, H = 0.0, None
        if cfg.motion_model in ("auto", "homography"):
            H, mask = cv2.findHomography(x0, x1, cv2.USAC_MAGSAC, cfg.fit_threshold_px)
            if H is not None:
                ratio_h = float(mask.mean())
                if cfg.motion_model == "homography" or ratio_h >= cfg.homography_inlier_ratio:
                    return "homography", H, ratio_h
        F, mask = cv2.findFundamentalMat(x0, x1, cv2.USAC_MAGSAC, cfg.fit_threshold_px, 0.999)
        if F is None or F.shape != (3, 3):
            return ("homography", H, ratio_h) if H is not None else ("none", None, 0.0)
        return "fundamental", F, float(mask.mean())

    def segment(self, flow: np.ndarray, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        """KxHxW masks of ``flow`` (HxWx2) and info."""
        import cv2

        cfg = self.cfg
        h, w = flow.shape[:2]
        model, M, inliers = self.fit_camera_motion(flow)
        info: dict[str, Any] = {"motion_model": model, "inlier_ratio": inliers}
        masks = np.zeros((cfg.num_masks, h, w), np.float32)
        if M is None:
            info["moving_fraction"] = 0.0
            info["reason"] = "camera motion fit failed"
            return masks, info
        if model == "homography":
            residual, res_flow = homography_residual(flow, M)
        else:
            residual, res_flow = epipolar_residual(flow, M), flow.astype(np.float64)
        residual = cv2.medianBlur(np.nan_to_num(residual, nan=0.0).astype(np.float32), cfg.median_ksize)
        prob = 1.0 / (1.0 + np.exp(-(residual - cfg.residual_threshold_px) / cfg.softness_px))
        moving = prob > 0.5
        info["moving_fraction"] = float(moving.mean())
        if moving.mean() < cfg.min_moving_fraction:
            return masks, info
        if cfg.grouping == "components":
            opened = cv2.morphologyEx(moving.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
            n_comp, comp, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
            areas = stats[1:, cv2.CC_STAT_AREA]
            order = [j + 1 for j in np.argsort(-areas, kind="stable") if areas[j] >= cfg.min_moving_fraction * h * w]
            for rank, j in enumerate(order[:cfg.num_masks]):
                masks[rank] = np.where(comp == j, prob, 0.0)
            info["n_groups"] = len(order)
            return masks, info
        v, u = np.mgrid[0:h, 0:w].astype(np.float64)
        feats = np.stack([res_flow[..., 0], res_flow[..., 1], u, v], -1).reshape(-1, 4)
        sel = moving.ravel()
        scale = feats[sel].std(0) + 1e-6
        scale[2:] /= cfg.position_weight
        feats = feats / scale
        pts = feats[sel]
        if len(pts) > KMEANS_MAX_POINTS:
            pts = pts[np.random.default_rng(seed).choice(len(pts), KMEANS_MAX_POINTS, replace=False)]
        k = min(cfg.num_masks, len(pts))
        centres = kmeans(pts, k, seed)
        labels = np.full(h * w, -1)
        labels[sel] = np.argmin(((feats[sel][:, None, :] - centres[None]) ** 2).sum(-1), 1)
        areas = np.bincount(labels[sel], minlength=k)
        for rank, j in enumerate(np.argsort(-areas, kind="stable")):
            masks[rank] = np.where(labels.reshape(h, w) == j, prob, 0.0)
        return masks, info

    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        n = len(sequence.frames)
        out: list[Prediction] = []
        prev = None
        for i, frame in enumerate(sequence.frames):
            gray = to_gray_u8(frame.image)
            if prev is not None:
                flow = dense_flow(prev, gray, self.cfg.flow)
                masks, info = self.segment(flow, int(ctx.seed) + i - 1)
                out.append(Prediction(masks=masks, flow=flow, info=info))
            prev = gray
        out.append(Prediction())
        return out[:n]
