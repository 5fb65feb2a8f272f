"""Shared sparse features for the classical baselines: SIFT / ORB detection and ratio-test matching.

Keypoints are returned as float64 Nx2 pixel coordinates (u = column, v = row) with integer
pixel centres (OpenCV's convention, the one sfmbench uses) of the image passed in. OpenCV is
imported lazily.

Working resolution: ``detect(..., max_width=W)`` detects on the grey image shrunk (area
averaging) to at most W pixels wide and maps the keypoints back to the full image's pixels
(``u_full = (u + 0.5) * width / W' - 0.5``, the same for v with the heights), so callers never
see the working size; images no wider than W are used as they are (bit-identical results).

SIFT matching computes all squared L2 distances with one float32 matrix product per block of
query rows (:func:`match_ratio`) instead of two brute-force k-NN searches; it gives the same
mutual ratio-test matches as OpenCV's brute-force matcher up to float32 rounding of exact ties
(a test checks it against ``cv2.BFMatcher`` on real frames).
"""
from __future__ import annotations

import enum
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass

import numpy as np

#: Lowe's ratio test threshold (nearest / second-nearest descriptor distance).
DEFAULT_RATIO = 0.8
#: Features kept per image (strongest first).
DEFAULT_MAX_FEATURES = 4000
#: A motion-mask value above this marks a pixel as moving (excluded from matching).
DEFAULT_MASK_THRESHOLD = 0.5
#: Query rows per distance block in SIFT matching (bounds the block to rows x N float32 values).
MATCH_BLOCK_ROWS = 2048


class FeatureType(str, enum.Enum):
    SIFT = "sift"
    ORB = "orb"


@dataclass(frozen=True)
class Features:
    """Keypoints ``xy`` (Nx2 float64 pixels) and descriptors (NxD: float32 SIFT, uint8 ORB)."""

    xy: np.ndarray
    descriptors: np.ndarray | None

    def __len__(self) -> int:
        return int(self.xy.shape[0])


def to_gray_u8(image: np.ndarray) -> np.ndarray:
    """HxWx3 RGB (uint8, or float in [0, 1]) or HxW image -> HxW uint8 grey."""
    img = np.asarray(image)
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise ValueError(f"expected an HxWx3 or HxW image, got shape {img.shape}")
    if img.dtype != np.uint8:
        img = np.clip(np.asarray(img, dtype=np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        return img
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)


def static_pixels(moving_masks: np.ndarray | None, shape: tuple[int, int],
                  threshold: float = DEFAULT_MASK_THRESHOLD) -> np.ndarray | None:
    """HxW uint8 detection mask (255 = usable) from motion masks KxHxW or HxW in [0, 1].

    A pixel is moving where any mask exceeds ``threshold``. None in, None out.
    """
    if moving_masks is None:
        return None
    m = np.asarray(moving_masks, dtype=np.float32)
    if m.ndim == 2:
        m = m[None]
    if m.ndim != 3 or m.shape[1:] != tuple(shape):
        raise ValueError(f"motion masks must be KxHxW or HxW with HxW = {tuple(shape)}, got {m.shape}")
    moving = (m > threshold).any(axis=0)
    return np.where(moving, 0, 255).astype(np.uint8)


def working_size(shape: tuple[int, int], max_width: int | None) -> tuple[int, int]:
    """(height, width) of the working image for an image of ``shape`` = (H, W) under ``max_width``.

    The image itself when ``max_width`` is None or W <= max_width; else width ``max_width`` and
    the height scaled by the same factor (rounded, at least 1).
    """
    h, w = int(shape[0]), int(shape[1])
    if max_width is None or w <= max_width:
        return h, w
    if max_width < 1:
        raise ValueError(f"max_width must be >= 1 or None, got {max_width}")
    return max(1, int(round(h * max_width / w))), int(max_width)


def detect(gray: np.ndarray, feature: FeatureType | str = FeatureType.SIFT,
           max_features: int = DEFAULT_MAX_FEATURES, mask: np.ndarray | None = None,
           max_width: int | None = None) -> Features:
    """Detect and describe keypoints in an HxW uint8 image; ``mask`` (HxW uint8, 0 = skip) limits them.

    ``max_width``: detect on the image shrunk to at most this width (see the module docstring);
    the keypoints are returned in the pixels of ``gray``. None = full resolution.
    """
    import cv2

    feature = FeatureType(feature)
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"detect expects an HxW uint8 image, got {gray.dtype} {gray.shape}")
    if mask is not None and np.shape(mask) != gray.shape:
        raise ValueError(f"detect: mask shape {np.shape(mask)} differs from the image's {gray.shape}")
    h, w = gray.shape
    wh, ww = working_size(gray.shape, max_width)
    if (wh, ww) != (h, w):
        gray = cv2.resize(gray, (ww, wh), interpolation=cv2.INTER_AREA)
        if mask is not None:   # a working pixel is usable where its whole footprint is (to uint8 rounding)
            mask = np.where(cv2.resize(mask, (ww, wh), interpolation=cv2.INTER_AREA) == 255, 255, 0).astype(np.uint8)
    if feature is FeatureType.SIFT:
        detector = cv2.SIFT_create(nfeatures=int(max_features))
    else:
        detector = cv2.ORB_create(nfeatures=int(max_features))
    kps, desc = detector.detectAndCompute(gray, mask)
    if not kps or desc is None:
        return Features(np.zeros((0, 2)), None)
    xy = np.array([kp.pt for kp in kps], dtype=np.float64)
    if (wh, ww) != (h, w):
        xy = (xy + 0.5) * np.array([w / ww, h / wh]) - 0.5
    return Features(xy, desc)


def match_ratio(f0: Features, f1: Features, ratio: float = DEFAULT_RATIO,
                feature: FeatureType | str = FeatureType.SIFT) -> np.ndarray:
    """Mx2 int indices (i0, i1) of mutual-nearest matches that pass Lowe's ratio test.

    Exhaustive (deterministic): L2 for SIFT (:func:`mutual_ratio_matches_l2`), Hamming for ORB
    (OpenCV's brute-force matcher). Rows sorted by i0.
    """
    if f0.descriptors is None or f1.descriptors is None or len(f0) < 2 or len(f1) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    if FeatureType(feature) is FeatureType.SIFT:
        return mutual_ratio_matches_l2(f0.descriptors, f1.descriptors, ratio)
    import cv2

    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    fwd = matcher.knnMatch(f0.descriptors, f1.descriptors, k=2)
    bwd = matcher.knnMatch(f1.descriptors, f0.descriptors, k=1)
    best_back = {m[0].queryIdx: m[0].trainIdx for m in bwd if m}
    out = []
    for pair in fwd:
        if len(pair) < 2:
            continue
        a, b = pair
        if a.distance < ratio * b.distance and best_back.get(a.trainIdx) == a.queryIdx:
            out.append((a.queryIdx, a.trainIdx))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def mutual_ratio_matches_l2(d0: np.ndarray, d1: np.ndarray, ratio: float = DEFAULT_RATIO) -> np.ndarray:
    """Mx2 indices (i0, i1): i1 is i0's nearest neighbour in L2, i0 is i1's, and the nearest
    distance is below ``ratio`` times the second nearest (Lowe's test).

    Shapes: d0 (N0, D), d1 (N1, D) float descriptors, N1 >= 2. Squared distances
    ``|a|^2 + |b|^2 - 2 a.b`` in float32, one block of :data:`MATCH_BLOCK_ROWS` query rows at a
    time; ties go to the lower index (as the brute-force matcher). Rows sorted by i0.
    """
    d0 = np.ascontiguousarray(d0, dtype=np.float32)
    d1 = np.ascontiguousarray(d1, dtype=np.float32)
    if d0.ndim != 2 or d1.ndim != 2 or d0.shape[1] != d1.shape[1]:
        raise ValueError(f"descriptors must be (N0, D) and (N1, D), got {d0.shape} and {d1.shape}")
    if len(d0) == 0 or len(d1) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    norm1 = np.einsum("ij,ij->i", d1, d1)
    nn = np.empty(len(d0), dtype=np.int64)
    best = np.empty(len(d0), dtype=np.float32)
    second = np.empty(len(d0), dtype=np.float32)
    col_best = np.full(len(d1), np.inf, dtype=np.float32)
    for start in range(0, len(d0), MATCH_BLOCK_ROWS):
        q = d0[start:start + MATCH_BLOCK_ROWS]
        dist = q @ d1.T
        dist *= -2.0
        dist += np.einsum("ij,ij->i", q, q)[:, None]
        dist += norm1[None, :]
        np.minimum(col_best, dist.min(axis=0), out=col_best)
        rows = np.arange(len(q))
        i = dist.argmin(axis=1)
        nn[start:start + len(q)] = i
        best[start:start + len(q)] = dist[rows, i]
        dist[rows, i] = np.inf
        second[start:start + len(q)] = dist.min(axis=1)
    dist_best = np.sqrt(np.maximum(best, 0.0))
    dist_second = np.sqrt(np.maximum(second, 0.0))
    # mutual: i0 is i1's nearest too, i.e. its distance is its column's minimum; of several rows
    # at one column's minimum (an exact tie) the first is i1's nearest, as argmin would pick
    mutual = best == col_best[nn]
    first = np.zeros(len(d0), dtype=bool)
    first[np.unique(np.where(mutual, nn, -1), return_index=True)[1]] = True
    keep = mutual & first & (dist_best < ratio * dist_second)
    idx0 = np.flatnonzero(keep)
    return np.c_[idx0, nn[idx0]].astype(np.int64)


def per_frame_masks(motion_masks: SequenceABC | None, n: int) -> list:
    """Motion masks of another method, one entry per frame (KxHxW / HxW in [0, 1] or None).

    Accepts one entry per frame (n) or per pair (n - 1, the harness's Prediction.masks: the
    last frame then reuses the last pair's mask); None gives n Nones.
    """
    if motion_masks is None:
        return [None] * n
    if len(motion_masks) not in (n, n - 1):
        raise ValueError(f"motion_masks: expected one entry per frame ({n}) or per pair ({n - 1}), "
                         f"got {len(motion_masks)}")
    masks = list(motion_masks)
    if len(masks) == n - 1:  # per pair: the last frame reuses the last pair's mask
        masks.append(masks[-1] if masks else None)
    return masks
