"""``opencv_rgbd``: OpenCV's dense RGB-D odometry (Steinbruecker et al. photometric + ICP), frame to frame.

OpenCV 5 moved the contrib ``cv2.rgbd`` module into the main namespace: ``cv2.Odometry``
with ``cv2.OdometryFrame`` / ``cv2.OdometrySettings`` / ``cv2.OdometryType_*`` /
``cv2.OdometryAlgoType_*``. This wrapper needs those (OpenCV >= 5); on an OpenCV without them
constructing the method raises :class:`~sfmbench.errors.PluginError` saying so.

Facts measured with opencv-contrib-python-headless 5.1 (and read in its source):

* ``Odometry.compute(src, dst)`` returns ``Rt`` with ``Rt * src = dst``: with frame i as
  source that is ``cam1_from_cam0`` (metric).
* The depth is rescaled internally by 1/5000 (the TUM depth factor) whenever its maximum
  exceeds 10 ("prepareScaledDepth"), so metric depth of a scene deeper than 10 m silently
  shrinks 5000x and the translation comes out ~0. We therefore always pass
  ``depth_m * DEPTH_FACTOR`` so the internal scale is metres for any scene depth.
* The settings need a float32 camera matrix; the image must be 8-bit.

Lens distortion (``Intrinsics.distortion``, e.g. TUM freiburg1/2, stored distorted): the dense
odometry warps pixels with a pinhole K, so each frame is first undistorted to the pinhole camera
with the same K (maps from ``cv2.initUndistortRectifyMap``): the grey image bilinearly
(``cv2.remap``, edge pixels replicated outward so the pyramid does not smooth black into the
border), the motion mask by nearest neighbour, and the depth map by :func:`remap_depth`
(``depth_remap``): ``"surface_bilinear"`` (default) interpolates only where the four stored
neighbours are valid and on one surface (within :data:`SAME_SURFACE_REL_DEPTH` of each other)
and takes the nearest neighbour elsewhere, so a depth is never blended across an edge or a hole;
``"nearest"`` always takes the nearest neighbour, which puts each depth up to half a pixel from
where its point projects, a depth error on every slanted surface that the ICP term sees (see the
tests). Depth values are camera z, which the remap does not change. Pinhole pixels whose source
falls outside the stored image get no depth and are left out. Pairs carry
``info["undistorted"] = True``; without distortion nothing changes.

Frames without depth, or a failed solve, give the identity with ``info["degenerate"] = True``
and the reason (every pair prediction carries ``info["degenerate"]``). Motion masks of another
method can be passed as for ``opencv_vo`` (moving pixels are left out of the odometry mask).
"""
from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import PluginError
from ..geometry.distortion import has_distortion
from ..models.base import FitContext, Method
from ..scale import Scale
from ..types import Capability, Prediction, Sequence, Supervision
from .features import DEFAULT_MASK_THRESHOLD, per_frame_masks, static_pixels, to_gray_u8

#: OpenCV's internal depth factor (see the module docstring).
DEPTH_FACTOR = 5000.0
ODOMETRY_TYPES = ("rgbd", "depth", "rgb")
ALGO_TYPES = ("common", "fast")
#: OpenCV's defaults are tuned for a Kinect at 30 Hz (max depth 4 m, depth difference 0.07 m,
#: translation 0.15 m), too tight for the built-in rooms' steps (docs/baselines.md).
DEFAULT_MIN_DEPTH_M = 0.0
DEFAULT_MAX_DEPTH_M = 10.0
DEFAULT_MAX_DEPTH_DIFF_M = 0.3
DEFAULT_MAX_TRANSLATION_M = 0.5
DEFAULT_MAX_ROTATION_DEG = 15.0
#: OpenCV's pyramid iteration counts, fixed: in the 5.1 Python binding setIterCounts keeps only
#: the first entry of a column vector and segfaults on a row vector, so we never call it.
OPENCV_ITER_COUNTS = (7, 7, 7, 10)
DEPTH_REMAPS = ("surface_bilinear", "nearest")
#: Four neighbouring depths count as one surface when max <= min * (1 + this); a depth edge or a
#: hole among them falls back to the nearest neighbour.
SAME_SURFACE_REL_DEPTH = 0.05


def undistortion_maps(cv2, intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.initUndistortRectifyMap`` to the pinhole camera with the same K: two HxW float32 maps
    giving, for each pixel of the pinhole image, the (u, v) pixel of the stored image it samples."""
    K = intrinsics.matrix
    return cv2.initUndistortRectifyMap(K, np.asarray(intrinsics.distortion, np.float64), None, K,
                                       (int(intrinsics.width), int(intrinsics.height)), cv2.CV_32FC1)


def remap_depth(depth: np.ndarray, map_u: np.ndarray, map_v: np.ndarray, mode: str = "surface_bilinear",
                same_surface_rel: float = SAME_SURFACE_REL_DEPTH) -> np.ndarray:
    """Sample a depth map at (map_u, map_v) without blending across edges or holes (numpy).

    Shapes: ``depth`` HxW metres (or any unit; 0 / NaN / inf = invalid); ``map_u``, ``map_v``
    H'xW' pixel coordinates into it (integer pixel centres). Returns H'xW' float32: ``"nearest"``
    the nearest pixel's depth; ``"surface_bilinear"`` the bilinear blend of the four neighbours
    where all four are valid and ``max <= min * (1 + same_surface_rel)``, the nearest pixel's
    depth elsewhere. Outside the map, or at an invalid nearest pixel: 0.
    """
    d = np.asarray(depth, dtype=np.float64)
    mu, mv = np.asarray(map_u, dtype=np.float64), np.asarray(map_v, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"depth must be HxW, got {d.shape}")
    if mu.shape != mv.shape or mu.ndim != 2:
        raise ValueError(f"map_u and map_v must be equal H'xW' arrays, got {mu.shape} and {mv.shape}")
    if mode not in DEPTH_REMAPS:
        raise ValueError(f"mode must be one of {DEPTH_REMAPS}, got {mode!r}")
    if not same_surface_rel >= 0:
        raise ValueError(f"same_surface_rel must be >= 0, got {same_surface_rel}")
    h, w = d.shape
    d = np.where(np.isfinite(d) & (d > 0), d, 0.0)

    def gather(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        out = np.zeros(u.shape)
        out[inside] = d[v[inside], u[inside]]
        return out

    finite = np.isfinite(mu) & np.isfinite(mv)
    mu, mv = np.where(finite, mu, -1.0), np.where(finite, mv, -1.0)
    nearest = gather(np.rint(mu).astype(np.int64), np.rint(mv).astype(np.int64))
    if mode == "nearest":
        return nearest.astype(np.float32)
    u0, v0 = np.floor(mu).astype(np.int64), np.floor(mv).astype(np.int64)
    fu, fv = mu - u0, mv - v0
    c00, c10 = gather(u0, v0), gather(u0 + 1, v0)
    c01, c11 = gather(u0, v0 + 1), gather(u0 + 1, v0 + 1)
    corners = np.stack([c00, c10, c01, c11])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    one_surface = (lo > 0) & (hi <= lo * (1.0 + same_surface_rel))
    bilinear = (c00 * (1 - fu) + c10 * fu) * (1 - fv) + (c01 * (1 - fu) + c11 * fu) * fv
    return np.where(one_surface, bilinear, nearest).astype(np.float32)


def undistort_rgbd(cv2, maps, gray: np.ndarray, raw_depth: np.ndarray, use: np.ndarray,
                   depth_remap: str = "surface_bilinear"):
    """Remap a frame to the pinhole camera (see the module docstring): HxW uint8 grey, HxW float32
    depth, HxW uint8 mask; pinhole pixels sampling outside the stored image get depth 0 and mask 0."""
    map_u, map_v = maps
    border = {"borderMode": cv2.BORDER_CONSTANT, "borderValue": 0}
    return (cv2.remap(gray, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE),
            remap_depth(raw_depth, map_u, map_v, depth_remap),
            cv2.remap(use, map_u, map_v, cv2.INTER_NEAREST, **border))


def check_opencv_odometry():
    """Return cv2 if it has the OpenCV 5 odometry API, else raise PluginError."""
    import cv2

    missing = [n for n in ("Odometry", "OdometryFrame", "OdometrySettings", "OdometryType_RGB_DEPTH") if not hasattr(cv2, n)]
    if missing:
        raise PluginError(f"opencv_rgbd: OpenCV {cv2.__version__} lacks {', '.join(missing)}; this wrapper needs the "
                          "OpenCV 5 odometry API (cv2.Odometry, in opencv-contrib-python-headless >= 5)")
    return cv2


@dataclass(frozen=True)
class RGBDConfig:
    odometry: str = "rgbd"
    algorithm: str = "common"
    min_depth: float = DEFAULT_MIN_DEPTH_M
    max_depth: float = DEFAULT_MAX_DEPTH_M
    max_depth_diff: float = DEFAULT_MAX_DEPTH_DIFF_M
    max_translation: float = DEFAULT_MAX_TRANSLATION_M
    max_rotation_deg: float = DEFAULT_MAX_ROTATION_DEG
    mask_threshold: float = DEFAULT_MASK_THRESHOLD
    depth_remap: str = "surface_bilinear"

    def __post_init__(self) -> None:
        if self.depth_remap not in DEPTH_REMAPS:
            raise ValueError(f"opencv_rgbd: depth_remap must be one of {DEPTH_REMAPS}, got {self.depth_remap!r}")
        if self.odometry not in ODOMETRY_TYPES:
            raise ValueError(f"opencv_rgbd: odometry must be one of {ODOMETRY_TYPES}, got {self.odometry!r}")
        if self.algorithm not in ALGO_TYPES:
            raise ValueError(f"opencv_rgbd: algorithm must be one of {ALGO_TYPES}, got {self.algorithm!r}")
        if not (0 <= self.min_depth < self.max_depth):
            raise ValueError(f"opencv_rgbd: need 0 <= min_depth < max_depth, got {self.min_depth}, {self.max_depth}")


class OpenCVRGBD(Method):
    """OpenCV RGB-D odometry (needs Frame.depth at test time: TUM's Kinect); metric poses."""

    name = "opencv_rgbd"
    capabilities = frozenset({Capability.POSE})
    supervision = frozenset({Supervision.NONE})
    pose_scale = Scale.METRIC
    depth_scale = Scale.NONE

    def __init__(self, **config: Any):
        self.cfg = RGBDConfig(**config)
        check_opencv_odometry()

    def config(self) -> dict[str, Any]:
        return {"name": self.name, **asdict(self.cfg), "iter_counts": list(OPENCV_ITER_COUNTS)}

    def _odometry(self, cv2, K: np.ndarray):
        cfg = self.cfg
        s = cv2.OdometrySettings()
        s.setCameraMatrix(np.asarray(K, np.float32))
        s.setMinDepth(float(cfg.min_depth))
        s.setMaxDepth(float(cfg.max_depth))
        s.setMaxDepthDiff(float(cfg.max_depth_diff))
        s.setMaxTranslation(float(cfg.max_translation))
        s.setMaxRotation(float(cfg.max_rotation_deg))
        got = tuple(int(v) for v in np.asarray(s.getIterCounts()).ravel())
        if got != OPENCV_ITER_COUNTS:
            raise PluginError(f"opencv_rgbd: OpenCV's default iteration counts changed to {got}; update OPENCV_ITER_COUNTS")
        typ = {"rgbd": cv2.OdometryType_RGB_DEPTH, "depth": cv2.OdometryType_DEPTH, "rgb": cv2.OdometryType_RGB}[cfg.odometry]
        algo = {"common": cv2.OdometryAlgoType_COMMON, "fast": cv2.OdometryAlgoType_FAST}[cfg.algorithm]
        return cv2.Odometry(typ, s, algo)

    def _frame(self, cv2, frame, mask, maps=None) -> tuple[Any, str | None]:
        if frame.depth is None:
            return None, "no_depth"
        depth = np.asarray(frame.depth, np.float64)
        valid = np.isfinite(depth) & (depth > 0)
        if not valid.any():
            return None, "no_valid_depth"
        raw = np.where(valid, depth * DEPTH_FACTOR, 0.0).astype(np.float32)
        gray = to_gray_u8(frame.image)
        allowed = static_pixels(mask, gray.shape, self.cfg.mask_threshold)
        use = np.where(valid, 255, 0).astype(np.uint8)
        if allowed is not None:
            use = np.minimum(use, allowed)
        if maps is not None:
            gray, raw, use = undistort_rgbd(cv2, maps, gray, raw, use, self.cfg.depth_remap)
            use = np.where(raw > 0, use, 0).astype(np.uint8)
            if not use.any():
                return None, "no_valid_depth"
        return cv2.OdometryFrame(depth=raw, image=gray, mask=use), None

    def predict(self, sequence: Sequence, ctx: FitContext, motion_masks: SequenceABC | None = None) -> list[Prediction]:
        cv2 = check_opencv_odometry()
        cv2.setRNGSeed(int(ctx.seed))
        if motion_masks is None:
            motion_masks = ctx.options.get("motion_masks") if ctx.options else None
        n = len(sequence.frames)
        masks = per_frame_masks(motion_masks, n)
        odo = self._odometry(cv2, sequence.intrinsics.matrix)
        distorted = has_distortion(sequence.intrinsics.distortion)
        maps = undistortion_maps(cv2, sequence.intrinsics) if distorted else None
        infos: list[dict[str, Any]] = []
        poses: list[np.ndarray] = []
        prev = prev_reason = None
        for i, frame in enumerate(sequence.frames):
            cur, reason = self._frame(cv2, frame, masks[i], maps)
            if i > 0:
                why = prev_reason or reason
                pose, ok = np.eye(4), False
                if why is None:
                    odo.prepareFrames(prev, cur)
                    ok, Rt = odo.compute(prev, cur)
                    if ok and np.all(np.isfinite(Rt)):
                        pose = np.asarray(Rt, np.float64)
                    else:
                        ok, why = False, "odometry_failed"
                infos.append({"degenerate": not ok, **({"reason": why} if not ok else {}),
                              **({"undistorted": True} if distorted else {})})
                poses.append(pose)
                # OdometryFrame caches pyramids prepared as src or dst: rebuild the next source
                cur, reason = self._frame(cv2, frame, masks[i], maps)
            prev, prev_reason = cur, reason
        n_deg = sum(info["degenerate"] for info in infos)
        out = []
        for i in range(n):
            if i < n - 1:
                out.append(Prediction(cam1_from_cam0=poses[i], info={**infos[i], "n_degenerate_pairs": n_deg,
                                                                     "scale_protocol": "metric_depth_input"}))
            else:
                out.append(Prediction(info={"n_degenerate_pairs": n_deg}))
        return out
