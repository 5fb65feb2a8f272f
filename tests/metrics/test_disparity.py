"""D1 (KITTI 2015 disparity outliers) and the devkit's background fill, on hand-built maps.

The fill is also checked against a literal transcription of the devkit's C++ loops
(``io_disp.h``, ``DisparityImage::interpolateBackground``), written here pixel by pixel.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sfmbench.data.kitti_flow import disparity_to_depth
from sfmbench.errors import InputError
from sfmbench.metrics import disparity as D

NAN = np.nan


def devkit_interpolate_background(disp: np.ndarray) -> np.ndarray:
    """The devkit's loops, one pixel at a time (invalid = -1 in, NaN out for comparison)."""
    d = np.where(np.isnan(disp) | (disp < 0), -1.0, disp).astype(np.float32)
    h, w = d.shape
    for v in range(h):
        count = 0
        for u in range(w):
            if d[v, u] >= 0:
                if count >= 1:
                    u1, u2 = u - count, u - 1
                    if u1 > 0 and u2 < w - 1:
                        d[v, u1:u2 + 1] = min(d[v, u1 - 1], d[v, u2 + 1])
                count = 0
            else:
                count += 1
        for u in range(w):
            if d[v, u] >= 0:
                d[v, :u] = d[v, u]
                break
        for u in range(w - 1, -1, -1):
            if d[v, u] >= 0:
                d[v, u + 1:] = d[v, u]
                break
    for u in range(w):
        for v in range(h):
            if d[v, u] >= 0:
                d[:v, u] = d[v, u]
                break
        for v in range(h - 1, -1, -1):
            if d[v, u] >= 0:
                d[v + 1:, u] = d[v, u]
                break
    return np.where(d >= 0, d, np.float32(NAN))


def test_fill_interior_holes_take_the_farther_neighbour_and_ends_the_nearest():
    row = np.array([[NAN, NAN, 4.0, NAN, NAN, 9.0, NAN, 2.0, -1.0, NAN]])
    np.testing.assert_array_equal(D.interpolate_background(row),
                                  [[4.0, 4.0, 4.0, 4.0, 4.0, 9.0, 2.0, 2.0, 2.0, 2.0]])


def test_fill_columns_extrapolate_up_and_down_but_not_between_rows():
    disp = np.array([[NAN, NAN, NAN],
                     [1.0, NAN, 2.0],
                     [NAN, NAN, NAN],     # between two complete rows: the devkit leaves it empty
                     [NAN, 3.0, NAN],
                     [NAN, NAN, NAN]])
    out = D.interpolate_background(disp)
    np.testing.assert_array_equal(out[0], [1.0, 1.0, 2.0])
    np.testing.assert_array_equal(out[1], [1.0, 1.0, 2.0])
    assert np.isnan(out[2]).all()
    np.testing.assert_array_equal(out[3], [3.0, 3.0, 3.0])
    np.testing.assert_array_equal(out[4], [3.0, 3.0, 3.0])


def test_fill_of_empty_and_complete_maps():
    assert np.isnan(D.interpolate_background(np.full((2, 3), NAN))).all()
    full = np.arange(6, dtype=np.float32).reshape(2, 3)   # 0 px is an estimate (devkit: d >= 0)
    np.testing.assert_array_equal(D.interpolate_background(full), full)


@pytest.mark.parametrize("seed", range(6))
def test_fill_matches_the_devkit_loops(seed):
    rng = np.random.default_rng(seed)
    disp = rng.uniform(0, 50, (9, 23)).astype(np.float32)
    disp[rng.random(disp.shape) < [0.3, 0.6, 0.95][seed % 3]] = NAN
    disp[rng.integers(0, 9)] = NAN          # an empty row
    np.testing.assert_array_equal(D.interpolate_background(disp), devkit_interpolate_background(disp))


def test_outlier_boundaries_3px_and_5_percent():
    # (gt, pred, bad)
    cases = [
        (40.0, 43.0, False),    # error exactly 3 px: not > 3
        (40.0, 37.0, False),
        (40.0, 43.5, True),     # 3.5 px and 8.75 %
        (40.0, 36.5, True),
        (10.0, 12.9, False),    # 29 % but under 3 px
        (100.0, 104.5, False),  # 4.5 px but 4.5 %
        (80.0, 83.99, False),   # 3.99 px, 4.99 %
        (80.0, 84.0, True),     # 4 / 80 = 0.05f in float32, which is > 0.05 (the devkit's arithmetic)
        (100.0, 105.0, True),   # likewise 5 / 100
    ]
    gt = np.array([[c[0] for c in cases]])
    pred = np.array([[c[1] for c in cases]])
    np.testing.assert_array_equal(D.d1_outliers(pred, gt), [[c[2] for c in cases]])


def test_d1_image_known_answer_with_fill_and_invalid_ground_truth():
    gt = np.array([[10.0, 10.0, 10.0, 0.0],
                   [50.0, 50.0, 0.0, 50.0]])
    pred = np.array([[10.0, NAN, 20.0, 10.0],    # hole filled with min(10, 20) = 10: good
                     [NAN, 50.0, 50.0, 60.0]])   # hole filled with 50 (left extrapolation): good; 60: bad
    r = D.d1_image(pred, gt)
    assert (r.n_gt, r.n_bad, r.n_estimated) == (6, 2, 4)   # bad: (0, 2) 10 px off, (1, 3) 10 px off
    assert r.d1 == pytest.approx(100 * 2 / 6)
    assert r.density == pytest.approx(4 / 6)
    masked = D.d1_image(pred, gt, mask=np.array([[True, True, False, False], [True, True, True, True]]))
    assert (masked.n_gt, masked.n_bad) == (5, 1)


def test_no_ground_truth_gives_nan_and_empty_prediction_is_compared_as_minus_one():
    r = D.d1_image(np.ones((2, 2)), np.zeros((2, 2)))
    assert r.n_gt == 0 and math.isnan(r.d1) and math.isnan(r.density)
    # no estimate anywhere: the devkit compares with its invalid marker -1
    gt = np.array([[1.5, 10.0]])      # |1.5 + 1| = 2.5 <= 3 px: not bad; |10 + 1| = 11: bad
    r = D.d1_image(np.full((1, 2), NAN), gt)
    assert (r.n_gt, r.n_bad, r.n_estimated) == (2, 1, 0)


def test_pooling_sums_counts_not_percentages():
    total = D.D1Result(10, 1, 10) + D.D1Result(30, 9, 15)
    assert total == D.D1Result(40, 10, 25)
    assert total.d1 == pytest.approx(25.0)          # the mean of 10 % and 30 % would be 20 %


def test_depth_to_disparity_and_a_perfect_depth_prediction():
    fb = 721.5377 * 0.5327
    depth = np.array([[fb / 10.0, 0.0, NAN, -3.0, np.inf]])
    np.testing.assert_allclose(D.depth_to_disparity(depth, fb)[0, :1], [10.0])
    assert np.isnan(D.depth_to_disparity(depth, fb)[0, 1:]).all()
    gt_disp = np.array([[12.25, 0.0, 64.5], [5.0, 230.0, 0.0]], np.float32)
    r = D.d1_image_from_depth(disparity_to_depth(gt_disp, 721.5377, 0.5327), gt_disp, fb)
    assert (r.n_gt, r.n_bad, r.n_estimated) == (4, 0, 4)
    # the same depth read with the wrong fx * B is wrong by 10 %: every pixel over 3 px is bad
    r = D.d1_image_from_depth(disparity_to_depth(gt_disp, 721.5377, 0.5327), gt_disp, 1.1 * fb)
    assert r.n_bad == 2                                    # 64.5 and 230 px (5 px: 0.5 px off; 12.25: 1.2 px)


def test_bad_inputs_raise():
    with pytest.raises(InputError):
        D.d1_image(np.ones((2, 2)), np.ones((2, 3)))
    with pytest.raises(InputError):
        D.d1_image(np.ones((2, 2)), -np.ones((2, 2)))
    with pytest.raises(InputError):
        D.d1_image(np.ones((2, 2, 1)), np.ones((2, 2)))
    with pytest.raises(InputError):
        D.d1_image(np.ones((2, 2)), np.ones((2, 2)), mask=np.ones((3, 2), bool))
    with pytest.raises(InputError):
        D.depth_to_disparity(np.ones((2, 2)), 0.0)
