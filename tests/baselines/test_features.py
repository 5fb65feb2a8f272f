"""Shared feature helpers: grey conversion, motion-mask handling, ratio-test matching."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.baselines import features as F
from sfmbench.baselines.features import (Features, detect, match_ratio, mutual_ratio_matches_l2, per_frame_masks,
                                         static_pixels, to_gray_u8, working_size)


def test_to_gray_u8_accepts_uint8_and_float():
    img = np.zeros((2, 3, 3), np.uint8)
    img[..., 1] = 200
    g = to_gray_u8(img)
    assert g.dtype == np.uint8 and g.shape == (2, 3)
    np.testing.assert_array_equal(to_gray_u8(img.astype(np.float32) / 255.0), g)
    with pytest.raises(ValueError):
        to_gray_u8(np.zeros((2, 3, 4)))


def test_static_pixels_from_soft_masks():
    m = np.zeros((2, 2, 3), np.float32)
    m[0, 0, 0] = 0.9   # moving in mask 0
    m[1, 1, 2] = 0.4   # below threshold
    out = static_pixels(m, (2, 3))
    assert out.tolist() == [[0, 255, 255], [255, 255, 255]]
    assert static_pixels(None, (2, 3)) is None
    assert static_pixels(np.ones((2, 3)), (2, 3)).max() == 0
    with pytest.raises(ValueError, match="KxHxW"):
        static_pixels(np.zeros((1, 4, 4)), (2, 3))


def test_per_frame_masks_lengths():
    a, b = np.zeros((2, 2)), np.ones((2, 2))
    assert per_frame_masks(None, 3) == [None, None, None]
    got = per_frame_masks([a, b], 3)          # per pair: last frame reuses the last pair's
    assert got[2] is b and len(got) == 3
    assert len(per_frame_masks([a, b, None], 3)) == 3
    with pytest.raises(ValueError, match="per frame"):
        per_frame_masks([a], 4)


def test_ratio_matching_finds_a_shifted_texture():
    rng = np.random.default_rng(0)
    from scipy.ndimage import gaussian_filter

    g = gaussian_filter(rng.random((120, 160)), 2)
    img = ((g - g.mean()) / g.std() * 50 + 128).clip(0, 255).astype(np.uint8)
    shifted = np.roll(img, (3, 5), axis=(0, 1))
    f0, f1 = detect(img), detect(shifted)
    idx = match_ratio(f0, f1)
    assert len(idx) > 20
    d = f1.xy[idx[:, 1]] - f0.xy[idx[:, 0]]
    np.testing.assert_allclose(np.median(d, axis=0), [5.0, 3.0], atol=0.1)
    empty = Features(np.zeros((0, 2)), None)
    assert match_ratio(empty, f1).shape == (0, 2)


def _texture(shape, seed=0, sigma=2.0):
    from scipy.ndimage import gaussian_filter

    g = gaussian_filter(np.random.default_rng(seed).random(shape), sigma)
    return ((g - g.mean()) / g.std() * 50 + 128).clip(0, 255).astype(np.uint8)


def _brute_force_matches(f0, f1, ratio=F.DEFAULT_RATIO):
    """The matcher this module used before the matrix-product one: OpenCV brute force, both ways."""
    import cv2

    bf = cv2.BFMatcher(cv2.NORM_L2)
    fwd = bf.knnMatch(f0.descriptors, f1.descriptors, k=2)
    back = {m[0].queryIdx: m[0].trainIdx for m in bf.knnMatch(f1.descriptors, f0.descriptors, k=1) if m}
    return {(a.queryIdx, a.trainIdx) for a, b in fwd if a.distance < ratio * b.distance and back.get(a.trainIdx) == a.queryIdx}


def test_l2_matches_equal_brute_force_on_real_frames(kitti_sequence, monkeypatch):
    g0, g1 = (to_gray_u8(kitti_sequence.frames[i].image) for i in (0, 1))
    f0, f1 = detect(g0), detect(g1)
    assert len(f0) == F.DEFAULT_MAX_FEATURES
    reference = _brute_force_matches(f0, f1)
    got = match_ratio(f0, f1)
    assert set(map(tuple, got.tolist())) == reference and len(got) == len(reference)
    monkeypatch.setattr(F, "MATCH_BLOCK_ROWS", 333)   # several blocks: the same matches
    assert np.array_equal(mutual_ratio_matches_l2(f0.descriptors, f1.descriptors), got)


def test_l2_matches_known_answer_and_ties():
    d1 = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]], np.float32)
    d0 = np.array([[0.5, 0.0], [5.0, 0.0], [0.0, 9.0], [0.0, 9.5]], np.float32)
    # row 0 -> 0 (0.5 vs 9.5: passes); row 1 is halfway between 0 and 1 (ratio 1: fails);
    # rows 2 and 3 both pick column 2, which picks row 3 back: only (3, 2) is mutual
    assert mutual_ratio_matches_l2(d0, d1, 0.8).tolist() == [[0, 0], [3, 2]]
    assert mutual_ratio_matches_l2(d0, d1[:1]).shape == (0, 2)
    with pytest.raises(ValueError, match="descriptors"):
        mutual_ratio_matches_l2(d0, np.zeros((3, 3), np.float32))


def test_working_size():
    assert working_size((375, 1242), None) == (375, 1242)
    assert working_size((375, 1242), 1242) == (375, 1242)
    assert working_size((128, 416), 720) == (128, 416)
    assert working_size((375, 1242), 720) == (217, 720)
    with pytest.raises(ValueError):
        working_size((375, 1242), 0)


def test_detect_at_a_working_width_returns_full_resolution_pixels():
    # a blob at a known full-resolution pixel, found at half the width: its keypoint in full pixels
    # (OpenCV's SIFT puts a blob's keypoint about 0.24 of its own pixels right of and below the
    # centre, measured at full resolution; at half the width that is about 0.5 full pixels)
    h, w, x0, y0 = 200, 400, 250.0, 90.0
    v, u = np.mgrid[0:h, 0:w]
    img = (60 + 160 * np.exp(-((u - x0) ** 2 + (v - y0) ** 2) / (2 * 6.0**2))).astype(np.uint8)
    kp = detect(img, max_width=w // 2)
    assert len(kp) >= 1
    nearest = kp.xy[np.argmin(np.linalg.norm(kp.xy - [x0, y0], axis=1))]
    np.testing.assert_allclose(nearest, [x0, y0], atol=0.6)
    # a known shift in full-resolution pixels is measured in full-resolution pixels
    tex = _texture((240, 640), sigma=3.0)
    shifted = np.roll(tex, (6, 10), axis=(0, 1))
    f0, f1 = detect(tex, max_width=320), detect(shifted, max_width=320)
    idx = match_ratio(f0, f1)
    assert len(idx) > 20
    np.testing.assert_allclose(np.median(f1.xy[idx[:, 1]] - f0.xy[idx[:, 0]], axis=0), [10.0, 6.0], atol=0.25)
    # a narrower image than the working width is detected as it is
    small = tex[:, :300]
    assert np.array_equal(detect(small, max_width=320).xy, detect(small).xy)


def test_detect_mask_at_a_working_width():
    tex = _texture((240, 640), sigma=3.0)
    mask = np.full(tex.shape, 255, np.uint8)
    mask[:, 320:] = 0
    kp = detect(tex, mask=mask, max_width=320)
    assert len(kp) > 20 and kp.xy[:, 0].max() < 320
    with pytest.raises(ValueError, match="mask shape"):
        detect(tex, mask=mask[:, :100])
