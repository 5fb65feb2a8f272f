"""``opencv_vo``: frame-to-frame essential-matrix visual odometry with OpenCV.

Per pair (i, i+1): SIFT (or ORB) keypoints, detected once per frame on the grey image at a
working width of at most ``max_image_width`` pixels (keypoints mapped back to full-resolution
pixels; narrower images at their own size) and shared by the frame's two pairs, mutual
ratio-test matches, ``findEssentialMat``
(RANSAC at ``ransac_threshold_px``) with the sequence's intrinsics, ``recoverPose`` (chirality
check) -> ``cam1_from_cam0`` with a unit-norm translation. The inliers are triangulated (kept
when in front of both cameras, reprojecting within ``max_reprojection_px`` and seen under at
least ``min_triangulation_angle_deg``) into a sparse depth map of frame i (frame n-1 uses the
last pair's points seen from its camera).

Scale sources (the ``scale`` option, a :class:`~sfmbench.scale.ScaleSource`), stated in every
prediction's ``info["scale_protocol"]``:

* ``none``: unit-norm translation, depth in units of the pair's baseline;
* ``gt_norm``: translation (and that pair's depth) rescaled to the ground-truth pair norm;
  pairs without ground-truth poses get ``cam1_from_cam0 = None`` (scored as missing);
* ``depth_pnp``: RGB-D VO: matched keypoints of frame i with valid depth are back-projected
  and ``solvePnPRansac`` against their frame-(i+1) pixels gives a metric pose.

Degenerate pairs (too few matches or inliers, no parallax after removing the rotation, i.e.
near-zero translation, a failed estimate) return the identity with ``info["degenerate"] =
True`` and ``info["reason"]``; every pair prediction carries ``info["degenerate"]`` so the
harness can count them. Motion masks of another method can be passed (``motion_masks=`` or
``ctx.options["motion_masks"]``: per frame KxHxW or HxW in [0, 1], None where absent) to
keep keypoints off moving pixels.

Lens distortion (``Intrinsics.distortion``, e.g. TUM freiburg1/2, whose images are stored
distorted): the matched keypoints are undistorted
(:func:`~sfmbench.geometry.distortion.undistort_points`, to the pinhole camera with the same K)
before they are passed to the solvers (essential matrix, recoverPose, PnP, triangulation);
matches whose undistortion fails (NaN) are dropped. ``depth_pnp`` samples the depth image at
the *stored, distorted* keypoint pixel (the depth map is registered to the stored RGB image)
and back-projects it along the *undistorted* ray. The sparse depth map puts each point at its
stored (distorted) pixel, where the ground-truth depth of the same image has it. Such pairs
carry ``info["keypoints_undistorted"] = True``; without distortion nothing changes.
"""
from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geometry.distortion import distort_points, has_distortion, undistort_points
from ..models.base import FitContext, Method
from ..scale import Scale, ScaleSource
from ..types import Capability, Intrinsics, Prediction, Sequence, Supervision
from .features import (DEFAULT_MASK_THRESHOLD, DEFAULT_MAX_FEATURES, DEFAULT_RATIO, FeatureType,
                       Features, detect, match_ratio, per_frame_masks, static_pixels, to_gray_u8)
from .scale import gt_cam1_from_cam0, with_translation_scale

#: RANSAC inlier threshold: distance to the epipolar line, pixels.
DEFAULT_RANSAC_THRESHOLD_PX = 1.0
#: Keypoints are detected on the grey image shrunk to at most this width (pixels): the speed
#: and accuracy of each width on the real KITTI frames are in docs/baselines.md. The built-in
#: scenes (416 and 320 pixels wide) are narrower, so they are detected at their own size.
DEFAULT_MAX_IMAGE_WIDTH = 720
#: ``max_image_width="auto"`` (the default) resolves to DEFAULT_MAX_IMAGE_WIDTH for SIFT with the
#: essential matrix, and to full resolution (None) for ORB and for ``depth_pnp``, whose accuracy
#: on the real KITTI frames the smaller working width costs (docs/baselines.md).
AUTO_WIDTH = "auto"
#: RANSAC confidence and iteration cap.
DEFAULT_RANSAC_CONFIDENCE = 0.999
DEFAULT_RANSAC_MAX_ITERS = 2000
#: Robust estimator for the essential matrix: MAGSAC++ (OpenCV's USAC framework, with local
#: optimisation and a final least-squares polish), against plain RANSAC in docs/baselines.md.
ESSENTIAL_METHODS = ("usac_magsac", "usac_accurate", "ransac", "lmeds")
DEFAULT_ESSENTIAL_METHOD = "usac_magsac"
#: A pair needs this many ratio-test matches, and this many essential-matrix inliers.
DEFAULT_MIN_MATCHES = 20
DEFAULT_MIN_INLIERS = 15
#: Median inlier parallax left after removing the estimated rotation (pixels); below it the
#: translation is unobservable ("near-zero translation").
DEFAULT_MIN_PARALLAX_PX = 0.5
#: Triangulated points must be seen under this angle (degrees) and reproject within this (pixels).
DEFAULT_MIN_TRIANGULATION_ANGLE_DEG = 0.5
DEFAULT_MAX_REPROJECTION_PX = 2.0
#: PnP (depth_pnp): reprojection threshold (pixels), minimum points and inliers.
DEFAULT_PNP_REPROJECTION_PX = 2.0
DEFAULT_MIN_PNP_POINTS = 12
DEFAULT_PNP_MAX_ITERS = 1000
#: What a near-zero-translation (or chirality-failed) pair returns: the identity, or the
#: rotation fitted to the matches (Kabsch on the bearing vectors of homography inliers) with
#: zero translation (``info["rotation_only"]``). Both are flagged degenerate; what each costs
#: on the built-in near-pure-rotation room is in docs/baselines.md.
DEGENERATE_POSES = ("identity", "rotation_only")


@dataclass(frozen=True)
class VOConfig:
    """Everything that determines the VO's outputs (see the module docstring)."""

    feature: str = FeatureType.SIFT.value
    max_features: int = DEFAULT_MAX_FEATURES
    #: working width for detection (pixels); None = full resolution (the behaviour before it
    #: existed); "auto" is resolved at construction (see AUTO_WIDTH), so config() holds the number
    max_image_width: int | str | None = AUTO_WIDTH
    ratio: float = DEFAULT_RATIO
    essential_method: str = DEFAULT_ESSENTIAL_METHOD
    ransac_threshold_px: float = DEFAULT_RANSAC_THRESHOLD_PX
    ransac_confidence: float = DEFAULT_RANSAC_CONFIDENCE
    ransac_max_iters: int = DEFAULT_RANSAC_MAX_ITERS
    min_matches: int = DEFAULT_MIN_MATCHES
    min_inliers: int = DEFAULT_MIN_INLIERS
    min_parallax_px: float = DEFAULT_MIN_PARALLAX_PX
    min_triangulation_angle_deg: float = DEFAULT_MIN_TRIANGULATION_ANGLE_DEG
    max_reprojection_px: float = DEFAULT_MAX_REPROJECTION_PX
    #: Where the metric scale comes from (a ScaleSource or its value; held as the member).
    scale: ScaleSource = ScaleSource.NONE
    pnp_reprojection_px: float = DEFAULT_PNP_REPROJECTION_PX
    min_pnp_points: int = DEFAULT_MIN_PNP_POINTS
    pnp_max_iters: int = DEFAULT_PNP_MAX_ITERS
    mask_threshold: float = DEFAULT_MASK_THRESHOLD
    degenerate_pose: str = "identity"

    def __post_init__(self) -> None:
        if self.degenerate_pose not in DEGENERATE_POSES:
            raise ValueError(f"opencv_vo: degenerate_pose must be one of {DEGENERATE_POSES}, got {self.degenerate_pose!r}")
        FeatureType(self.feature)  # raises ValueError naming the bad value
        if self.essential_method not in ESSENTIAL_METHODS:
            raise ValueError(f"opencv_vo: essential_method must be one of {ESSENTIAL_METHODS}, got {self.essential_method!r}")
        scale = ScaleSource.coerce(self.scale, "opencv_vo: scale")
        if scale is ScaleSource.GT_SEQUENCE:
            raise ValueError("opencv_vo: scale must be none, gt_norm or depth_pnp (gt_sequence is COLMAP's)")
        object.__setattr__(self, "scale", scale)
        for name in ("ransac_threshold_px", "max_reprojection_px", "pnp_reprojection_px"):
            if not getattr(self, name) > 0:
                raise ValueError(f"opencv_vo: {name} must be > 0, got {getattr(self, name)}")
        width = self.max_image_width
        if width == AUTO_WIDTH:
            sift_essential = FeatureType(self.feature) is FeatureType.SIFT and scale is not ScaleSource.DEPTH_PNP
            width = DEFAULT_MAX_IMAGE_WIDTH if sift_essential else None
            object.__setattr__(self, "max_image_width", width)
        if width is not None and (isinstance(width, bool) or not isinstance(width, int) or width < 1):
            raise ValueError(f"opencv_vo: max_image_width must be a positive integer or None, got {self.max_image_width!r}")
        if not 0 < self.ratio <= 1:
            raise ValueError(f"opencv_vo: ratio must be in (0, 1], got {self.ratio}")
        if self.min_matches < 5 or self.min_inliers < 5:
            raise ValueError("opencv_vo: the five-point solver needs min_matches and min_inliers >= 5")


@dataclass
class PairEstimate:
    """One pair's result: pose (4x4 cam1_from_cam0, or None), info, and triangulated points.

    ``xy0``/``xy1`` Nx2 pixels of the triangulated points, ``z0``/``z1`` their depths in camera
    0 / camera 1 (same units as the pose's translation).
    """

    cam1_from_cam0: np.ndarray | None
    info: dict[str, Any]
    xy0: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    xy1: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    z0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z1: np.ndarray = field(default_factory=lambda: np.zeros(0))


def degenerate(reason: str, **info: Any) -> PairEstimate:
    """Identity pose flagged as degenerate, with the reason."""
    return PairEstimate(np.eye(4), {"degenerate": True, "reason": reason, **info})


def rotation_compensated_parallax(xy0: np.ndarray, xy1: np.ndarray, K: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Per-match pixel distance between ``xy1`` and ``xy0`` rotated by R (infinite homography K R K^-1).

    Near zero for every match when the camera only rotated (translation unobservable).
    Shapes: xy0, xy1 Nx2 pixels; K, R 3x3. Returns N pixels.
    """
    H = K @ R @ np.linalg.inv(K)
    h = np.c_[xy0, np.ones(len(xy0))] @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        warped = h[:, :2] / h[:, 2:3]
    return np.linalg.norm(warped - xy1, axis=1)


def rotation_from_matches(xy0: np.ndarray, xy1: np.ndarray, K: np.ndarray, threshold_px: float) -> tuple[np.ndarray, int]:
    """Best rotation R (3x3) with ``bearing1 ~ R bearing0`` for a rotation-only pair, and its inlier count.

    Inliers of a MAGSAC++ homography (``threshold_px``), then Kabsch on unit bearing vectors
    ``K^-1 x``. Shapes: xy0, xy1 Nx2 pixels (N >= 4).
    """
    import cv2

    inl = np.ones(len(xy0), dtype=bool)
    if len(xy0) >= 4:
        H, mask = cv2.findHomography(xy0, xy1, cv2.USAC_MAGSAC, threshold_px)
        if H is not None and mask is not None and mask.sum() >= 3:
            inl = mask.ravel().astype(bool)
    Kinv = np.linalg.inv(K)
    b0 = np.c_[xy0[inl], np.ones(inl.sum())] @ Kinv.T
    b1 = np.c_[xy1[inl], np.ones(inl.sum())] @ Kinv.T
    b0 /= np.linalg.norm(b0, axis=1, keepdims=True)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    U, _, Vt = np.linalg.svd(b1.T @ b0)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt, int(inl.sum())


def triangulate(xy0: np.ndarray, xy1: np.ndarray, K: np.ndarray, cam1_from_cam0: np.ndarray,
                min_angle_deg: float, max_reprojection_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate matches into camera-0 points (Nx3) and a keep mask (N bool).

    Kept: finite, in front of both cameras, reprojection error <= ``max_reprojection_px`` in
    both images, triangulation angle >= ``min_angle_deg``.
    """
    import cv2

    n = len(xy0)
    if n == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    P0 = K @ np.c_[np.eye(3), np.zeros(3)]
    P1 = K @ cam1_from_cam0[:3]
    X = cv2.triangulatePoints(P0, P1, xy0.T.astype(np.float64), xy1.T.astype(np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        pts0 = (X[:3] / X[3]).T
    pts1 = pts0 @ cam1_from_cam0[:3, :3].T + cam1_from_cam0[:3, 3]
    keep = np.all(np.isfinite(pts0), axis=1) & (pts0[:, 2] > 0) & (pts1[:, 2] > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        for pts, xy in ((pts0, xy0), (pts1, xy1)):
            proj = pts @ K.T
            err = np.linalg.norm(proj[:, :2] / proj[:, 2:3] - xy, axis=1)
            keep &= err <= max_reprojection_px
        centre1 = -cam1_from_cam0[:3, :3].T @ cam1_from_cam0[:3, 3]   # camera 1 centre in camera 0
        ray0 = pts0 / np.linalg.norm(pts0, axis=1, keepdims=True)
        ray1 = pts0 - centre1
        ray1 /= np.linalg.norm(ray1, axis=1, keepdims=True)
        angle = np.degrees(np.arccos(np.clip(np.sum(ray0 * ray1, axis=1), -1.0, 1.0)))
    keep &= angle >= min_angle_deg
    return pts0, keep


def sparse_depth_map(xy: np.ndarray, z: np.ndarray, height: int, width: int) -> np.ndarray:
    """HxW float32 map with depth ``z`` (N) at the nearest pixel of ``xy`` (Nx2), 0 elsewhere.

    Where two points land on one pixel the nearer one wins.
    """
    out = np.zeros((height, width), dtype=np.float32)
    if len(xy) == 0:
        return out
    u = np.rint(xy[:, 0]).astype(np.int64)
    v = np.rint(xy[:, 1]).astype(np.int64)
    ok = (u >= 0) & (u < width) & (v >= 0) & (v < height) & np.isfinite(z) & (z > 0)
    u, v, zz = u[ok], v[ok], z[ok]
    order = np.argsort(-zz)   # far first, so nearer points overwrite
    out[v[order], u[order]] = zz[order]
    return out


def sample_depth(depth: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Depth (metres) at the nearest pixel of each of the Nx2 points; NaN outside or invalid."""
    d = np.asarray(depth, dtype=np.float64)
    h, w = d.shape
    u = np.rint(xy[:, 0]).astype(np.int64)
    v = np.rint(xy[:, 1]).astype(np.int64)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    out = np.full(len(xy), np.nan)
    vals = d[v[inside], u[inside]]
    out[inside] = np.where(np.isfinite(vals) & (vals > 0), vals, np.nan)
    return out


def _matched_points(f0: Features, f1: Features, cfg: VOConfig) -> tuple[np.ndarray, np.ndarray]:
    idx = match_ratio(f0, f1, cfg.ratio, cfg.feature)
    return f0.xy[idx[:, 0]], f1.xy[idx[:, 1]]


def estimate_essential(xy0: np.ndarray, xy1: np.ndarray, K: np.ndarray, cfg: VOConfig) -> PairEstimate:
    """Essential-matrix pose with unit-norm translation and triangulated inliers (see module doc)."""
    import cv2

    n = len(xy0)
    info: dict[str, Any] = {"n_matches": n}
    if n < cfg.min_matches:
        return degenerate("too_few_matches", **info)
    if np.median(np.linalg.norm(xy1 - xy0, axis=1)) < cfg.min_parallax_px:
        return _near_zero_translation(xy0, xy1, K, cfg, info)
    method = {"usac_magsac": cv2.USAC_MAGSAC, "usac_accurate": cv2.USAC_ACCURATE, "ransac": cv2.RANSAC,
              "lmeds": cv2.LMEDS}[cfg.essential_method]
    E, mask = cv2.findEssentialMat(xy0, xy1, K, method=method, prob=cfg.ransac_confidence,
                                   threshold=cfg.ransac_threshold_px, maxIters=cfg.ransac_max_iters)
    if E is None or mask is None or E.shape[0] < 3:
        return degenerate("essential_matrix_failed", **info)
    E = E[:3]   # several stacked solutions are possible; RANSAC ranks the best first
    inl = mask.ravel().astype(bool)
    info["n_inliers"] = int(inl.sum())
    if inl.sum() < cfg.min_inliers:
        return degenerate("too_few_inliers", **info)
    n_good, R, t, pose_mask = cv2.recoverPose(E, xy0[inl], xy1[inl], K)
    good = pose_mask.ravel() > 0
    info["n_pose_inliers"] = int(n_good)
    if n_good < cfg.min_inliers:
        # Few points in front of both cameras: typical of a (near) pure rotation, where E is
        # ill-posed. Decide with the parallax left after the best pure rotation.
        R_rot, _ = rotation_from_matches(xy0[inl], xy1[inl], K, cfg.ransac_threshold_px)
        parallax = float(np.median(rotation_compensated_parallax(xy0[inl], xy1[inl], K, R_rot)))
        info["median_parallax_px"] = parallax
        if parallax < cfg.min_parallax_px:
            return _near_zero_translation(xy0[inl], xy1[inl], K, cfg, info)
        return _near_zero_translation(xy0[inl], xy1[inl], K, cfg, info, reason="chirality_check_failed")
    t = t.ravel()
    if not np.all(np.isfinite(R)) or not np.isfinite(t).all() or np.linalg.norm(t) < 1e-9:
        return degenerate("essential_matrix_failed", **info)
    p0, p1 = xy0[inl][good], xy1[inl][good]
    parallax = float(np.median(rotation_compensated_parallax(p0, p1, K, R)))
    info["median_parallax_px"] = parallax
    if parallax < cfg.min_parallax_px:
        return _near_zero_translation(xy0, xy1, K, cfg, info)
    pose = np.eye(4)
    pose[:3, :3] = R
    pose[:3, 3] = t / np.linalg.norm(t)
    return _with_points(PairEstimate(pose, {"degenerate": False, **info}), p0, p1, K, cfg)


def _near_zero_translation(xy0, xy1, K, cfg: VOConfig, info: dict, reason: str = "near_zero_translation") -> PairEstimate:
    """A degenerate pair whose translation is unobservable or unreliable: identity, or R with t = 0."""
    est = degenerate(reason, **info)
    if cfg.degenerate_pose == "rotation_only":
        R, n_inl = rotation_from_matches(xy0, xy1, K, cfg.ransac_threshold_px)
        est.cam1_from_cam0 = np.eye(4)
        est.cam1_from_cam0[:3, :3] = R
        est.info.update(rotation_only=True, n_rotation_inliers=n_inl)
    return est


def estimate_pnp(xy0: np.ndarray, xy1: np.ndarray, depth0: np.ndarray | None, K: np.ndarray,
                 cfg: VOConfig, depth_xy0: np.ndarray | None = None) -> PairEstimate:
    """Metric pose from PnP-RANSAC on frame-0 keypoints back-projected with ``depth0`` (HxW metres).

    ``xy0``/``xy1`` Nx2 pinhole pixels of K; ``depth_xy0`` Nx2 pixels of ``depth0`` at which each
    keypoint's depth is read (default ``xy0``; the stored pixels when ``xy0`` were undistorted).
    """
    import cv2

    info: dict[str, Any] = {"n_matches": len(xy0)}
    if depth0 is None:
        return degenerate("no_depth", **info)
    if len(xy0) < cfg.min_matches:
        return degenerate("too_few_matches", **info)
    z = sample_depth(depth0, xy0 if depth_xy0 is None else depth_xy0)
    ok = np.isfinite(z)
    info["n_depth_points"] = int(ok.sum())
    if ok.sum() < cfg.min_pnp_points:
        return degenerate("too_few_depth_points", **info)
    Kinv = np.linalg.inv(K)
    obj = (np.c_[xy0[ok], np.ones(ok.sum())] @ Kinv.T) * z[ok, None]
    img = xy1[ok]
    success, rvec, tvec, inliers = cv2.solvePnPRansac(
        obj.astype(np.float64), img.astype(np.float64), K, None, iterationsCount=cfg.pnp_max_iters,
        reprojectionError=cfg.pnp_reprojection_px, confidence=cfg.ransac_confidence, flags=cv2.SOLVEPNP_ITERATIVE)
    if not success or inliers is None or len(inliers) < cfg.min_pnp_points:
        return degenerate("pnp_failed", n_pnp_inliers=0 if inliers is None else len(inliers), **info)
    info["n_pnp_inliers"] = int(len(inliers))
    R, _ = cv2.Rodrigues(rvec)
    pose = np.eye(4)
    pose[:3, :3] = R
    pose[:3, 3] = tvec.ravel()
    sel = np.flatnonzero(ok)[inliers.ravel()]
    return _with_points(PairEstimate(pose, {"degenerate": False, **info}), xy0[sel], xy1[sel], K, cfg)


def _with_points(est: PairEstimate, p0: np.ndarray, p1: np.ndarray, K: np.ndarray, cfg: VOConfig) -> PairEstimate:
    pts0, keep = triangulate(p0, p1, K, est.cam1_from_cam0, cfg.min_triangulation_angle_deg, cfg.max_reprojection_px)
    pts1 = pts0[keep] @ est.cam1_from_cam0[:3, :3].T + est.cam1_from_cam0[:3, 3]
    est.xy0, est.xy1, est.z0, est.z1 = p0[keep], p1[keep], pts0[keep, 2], pts1[:, 2]
    est.info["n_triangulated"] = int(keep.sum())
    return est


def _rescale(est: PairEstimate, scale: float) -> PairEstimate:
    est.cam1_from_cam0 = with_translation_scale(est.cam1_from_cam0, scale)
    est.z0, est.z1 = est.z0 * scale, est.z1 * scale
    return est


class OpenCVVO(Method):
    """Essential-matrix (or RGB-D PnP) frame-to-frame VO; see the module docstring."""

    name = "opencv_vo"
    capabilities = frozenset({Capability.POSE, Capability.DEPTH})
    supervision = frozenset({Supervision.NONE})

    def __init__(self, **config: Any):
        self.cfg = VOConfig(**config)
        scale = self.cfg.scale
        self.pose_scale = scale.pose_scale(as_estimated=Scale.UNIT_NORM)
        self.depth_scale = Scale.METRIC if scale is ScaleSource.DEPTH_PNP else Scale.UP_TO_SCALE

    def config(self) -> dict[str, Any]:
        from dataclasses import asdict

        return {"name": self.name, **asdict(self.cfg)}

    def estimate_pair(self, f0: Features, f1: Features, frame0, frame1, intrinsics: Intrinsics) -> PairEstimate:
        """Pose of one pair under the configured scale protocol (keypoints undistorted first when
        ``intrinsics`` has distortion, see the module docstring)."""
        xy0, xy1 = _matched_points(f0, f1, self.cfg)
        K = intrinsics.matrix
        distorted = has_distortion(intrinsics.distortion)
        stored_xy0 = xy0
        if distorted:
            ideal0, ideal1 = undistort_points(xy0, intrinsics), undistort_points(xy1, intrinsics)
            ok = np.all(np.isfinite(ideal0), axis=1) & np.all(np.isfinite(ideal1), axis=1)
            stored_xy0, xy0, xy1 = xy0[ok], ideal0[ok], ideal1[ok]
        scale = self.cfg.scale
        if scale is ScaleSource.DEPTH_PNP:
            est = estimate_pnp(xy0, xy1, frame0.depth, K, self.cfg, depth_xy0=stored_xy0)
        else:
            est = estimate_essential(xy0, xy1, K, self.cfg)
        if distorted:   # the sparse depth goes where the stored image (and its ground truth) has the point
            est.xy0, est.xy1 = distort_points(est.xy0, intrinsics), distort_points(est.xy1, intrinsics)
            est.info["keypoints_undistorted"] = True
        if scale is ScaleSource.GT_NORM and not est.info["degenerate"]:
            gt = gt_cam1_from_cam0(frame0.world_from_cam, frame1.world_from_cam)
            if gt is None:
                est.cam1_from_cam0 = None
                est.info.update(scale_failed=True, reason="no_ground_truth_pose")
            else:
                est = _rescale(est, float(np.linalg.norm(gt[:3, 3])))
        est.info["scale_protocol"] = scale.value
        return est

    def predict(self, sequence: Sequence, ctx: FitContext, motion_masks: SequenceABC | None = None) -> list[Prediction]:
        import cv2

        if motion_masks is None:
            motion_masks = ctx.options.get("motion_masks") if ctx.options else None
        cfg = self.cfg
        n = len(sequence.frames)
        masks = per_frame_masks(motion_masks, n)
        pairs: list[PairEstimate] = []
        prev_frame = prev_feat = None
        shape = None
        for i, frame in enumerate(sequence.frames):
            gray = to_gray_u8(frame.image)
            shape = gray.shape
            feat = detect(gray, cfg.feature, cfg.max_features, static_pixels(masks[i], gray.shape, cfg.mask_threshold),
                          max_width=cfg.max_image_width)
            if prev_frame is not None:
                cv2.setRNGSeed(int(ctx.seed) + i - 1)   # per pair, so a pair's result does not depend on the others
                pairs.append(self.estimate_pair(prev_feat, feat, prev_frame, frame, sequence.intrinsics))
            prev_frame, prev_feat = frame, feat
        h, w = shape if shape is not None else (sequence.intrinsics.height, sequence.intrinsics.width)
        n_degenerate = sum(bool(p.info.get("degenerate")) for p in pairs)
        out = []
        for i in range(n):
            fwd = pairs[i] if i < len(pairs) else None
            bwd = pairs[i - 1] if i >= 1 else None
            if fwd is not None and len(fwd.z0):
                depth, src = sparse_depth_map(fwd.xy0, fwd.z0, h, w), f"pair {i}->{i + 1}"
            elif bwd is not None and len(bwd.z1):
                depth, src = sparse_depth_map(bwd.xy1, bwd.z1, h, w), f"pair {i - 1}->{i}"
            else:
                depth, src = np.zeros((h, w), np.float32), "none"
            info = {"depth_source": src, "scale_protocol": cfg.scale.value, "n_degenerate_pairs": n_degenerate}
            if fwd is not None:
                info.update(fwd.info)
            out.append(Prediction(depth=depth, cam1_from_cam0=None if fwd is None else fwd.cam1_from_cam0, info=info))
        return out
