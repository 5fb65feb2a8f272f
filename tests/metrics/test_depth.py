"""Depth metrics: hand-computed answers, invariances, edge cases, and an independent
monodepth2-style evaluation loop written here (different code path) compared to ours."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sfmbench.errors import InputError
from sfmbench.metrics import depth as D

LOG2 = math.log(2.0)


# ---- hand-computed known answers ------------------------------------------------------------

def test_known_answer_three_pixels():
    gt = np.array([[1.0, 2.0, 4.0]])
    pred = np.array([[2.0, 2.0, 2.0]])
    r = D.evaluate_depth_image(pred, gt, D.NO_PROTOCOL)
    # d = (log 2, 0, -log 2): mean 0, mean d^2 = 2/3 log^2 2
    assert r.metrics["si_log"] == pytest.approx(LOG2 * math.sqrt(2 / 3), rel=1e-12)
    assert r.metrics["rmse_log"] == pytest.approx(LOG2 * math.sqrt(2 / 3), rel=1e-12)
    assert r.metrics["abs_rel"] == pytest.approx((1 / 1 + 0 + 2 / 4) / 3)
    assert r.metrics["sq_rel"] == pytest.approx((1 / 1 + 0 + 4 / 4) / 3)
    assert r.metrics["rmse"] == pytest.approx(math.sqrt(5 / 3))
    # ratios (2, 1, 2): only the middle pixel is under 1.25, 1.5625 and 1.953125
    assert (r.metrics["a1"], r.metrics["a2"], r.metrics["a3"]) == pytest.approx((1 / 3, 1 / 3, 1 / 3))
    assert r.n_valid == 3 and r.n_invalid_pred == 0 and r.scale == 1.0


def test_si_log_is_std_of_log_ratio_not_rmse():
    # constant log offset: si_log 0, rmse_log = |offset|
    gt = np.array([[1.0, 3.0, 7.0, 20.0]])
    r = D.evaluate_depth_image(gt * 1.5, gt)
    assert r.metrics["si_log"] == pytest.approx(0.0, abs=1e-12)
    assert r.metrics["rmse_log"] == pytest.approx(math.log(1.5))


def test_delta_thresholds_are_strict():
    gt = np.ones((1, 3))
    pred = np.array([[1.25, 1.25**2, 1.25**3]])
    r = D.evaluate_depth_image(pred, gt)
    # 1.25 < 1.25 is false; 1.25 < 1.5625 true ...
    assert (r.metrics["a1"], r.metrics["a2"], r.metrics["a3"]) == pytest.approx((0.0, 1 / 3, 2 / 3))


def test_crop_fractions_on_kitti_sizes():
    # 0.40810811*370 = 151.0000007, 0.99189189*370 = 366.9999993, 0.03594771*1224 = 43.99999704,
    # 0.96405229*1224 = 1180.000003: truncation gives rows [151, 366), cols [43, 1180)
    m = D.crop_mask((370, 1224), D.Crop.GARG)
    rows, cols = np.nonzero(m.any(1))[0], np.nonzero(m.any(0))[0]
    assert (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) == (151, 366, 43, 1180)
    m = D.crop_mask((375, 1242), D.Crop.GARG)
    assert m.sum() == (371 - 153) * (1197 - 44)
    m = D.crop_mask((375, 1242), D.Crop.EIGEN)
    # 0.3324324*375 = 124.66, 0.91351351*375 = 342.57, 0.0359477*1242 = 44.65, 0.96405229*1242 = 1197.35
    assert m.sum() == (342 - 124) * (1197 - 44)
    assert D.crop_mask((4, 5), D.Crop.NONE).all()


def test_caps_are_strict_and_crop_applies():
    gt = np.full((10, 10), 5.0)
    gt[0, 0] = D.KITTI_MAX_DEPTH_M  # == max: excluded
    gt[0, 1] = D.KITTI_MIN_DEPTH_M  # == min: excluded
    gt[0, 2] = np.nan
    proto = dataclasses.replace(D.KITTI_PROTOCOL, crop=D.Crop.NONE)
    assert D.valid_gt_mask(gt, proto).sum() == 97
    assert D.valid_gt_mask(gt, D.KITTI_PROTOCOL).sum() == D.crop_mask((10, 10), D.Crop.GARG).sum() - 0


# ---- scaling --------------------------------------------------------------------------------

def test_median_scaling_known_scale():
    gt = np.array([[1.0, 2.0, 3.0, 10.0]])
    proto = dataclasses.replace(D.NO_PROTOCOL, scaling=D.Scaling.MEDIAN)
    r = D.evaluate_depth_image(gt / 4.0, gt, proto)
    assert r.scale == pytest.approx(4.0)
    assert r.metrics["abs_rel"] == pytest.approx(0.0, abs=1e-12)


def test_least_squares_scale_is_the_minimiser():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 10, (1, 50))
    pred = gt * rng.uniform(0.5, 0.7, gt.shape)
    s = D.scale_factor(gt.ravel(), pred.ravel(), D.Scaling.LEAST_SQUARES)
    cost = lambda c: np.sum((gt - c * pred) ** 2)  # noqa: E731
    assert cost(s) < cost(s * 1.001) and cost(s) < cost(s * 0.999)


def test_global_median_is_median_of_per_image_ratios():
    gts = [np.full((2, 2), 2.0), np.full((2, 2), 3.0), np.full((2, 2), 4.0)]
    preds = [gts[0] / 2, gts[1] / 3, gts[2] / 10]  # ratios 2, 3, 10 -> median 3
    proto = dataclasses.replace(D.NO_PROTOCOL, scaling=D.Scaling.GLOBAL_MEDIAN)
    ev = D.evaluate_depth(preds, gts, proto)
    assert ev.global_scale == pytest.approx(3.0)
    assert [r.scale for r in ev.per_image] == pytest.approx([3.0, 3.0, 3.0])
    assert ev.per_image[1].metrics["abs_rel"] == pytest.approx(0.0, abs=1e-12)


# ---- invariances ----------------------------------------------------------------------------

@pytest.mark.parametrize("c", [0.01, 0.5, 3.0, 1000.0])
def test_si_log_invariant_to_prediction_scale(c):
    rng = np.random.default_rng(1)
    gt = rng.uniform(1, 80, (20, 30))
    pred = gt * np.exp(rng.normal(0, 0.3, gt.shape))
    a = D.evaluate_depth([pred], [gt]).summary["si_log"]
    b = D.evaluate_depth([pred * c], [gt]).summary["si_log"]
    assert b == pytest.approx(a, rel=1e-10)
    # with median scaling every metric is invariant
    proto = dataclasses.replace(D.NO_PROTOCOL, scaling=D.Scaling.MEDIAN)
    sa = D.evaluate_depth([pred], [gt], proto).summary
    sb = D.evaluate_depth([pred * c], [gt], proto).summary
    for k in D.METRIC_NAMES:
        assert sb[k] == pytest.approx(sa[k], rel=1e-9, abs=1e-12)


def test_perfect_prediction_scores_zero():
    gt = np.random.default_rng(2).uniform(1, 50, (8, 8))
    s = D.evaluate_depth([gt.copy()], [gt], D.KITTI_PROTOCOL).summary
    for k in ("si_log", "abs_rel", "sq_rel", "rmse", "rmse_log"):
        assert s[k] == pytest.approx(0.0, abs=1e-12)
    assert s["a1"] == 1.0


# ---- aggregation ----------------------------------------------------------------------------

def test_pooled_equals_concatenation_and_per_image_is_mean():
    rng = np.random.default_rng(3)
    gts = [rng.uniform(1, 20, (3, 4)), rng.uniform(1, 20, (5, 2))]
    preds = [g * np.exp(rng.normal(0.2 * i, 0.2, g.shape)) for i, g in enumerate(gts)]
    per = D.evaluate_depth(preds, gts)
    pooled = D.evaluate_depth(preds, gts, dataclasses.replace(D.NO_PROTOCOL, aggregation=D.Aggregation.POOLED))
    g = np.concatenate([x.ravel() for x in gts])
    p = np.concatenate([x.ravel() for x in preds])
    d = np.log(p) - np.log(g)
    assert pooled.summary["si_log"] == pytest.approx(math.sqrt(np.mean(d**2) - np.mean(d) ** 2), rel=1e-10)
    for k, v in D.eigen_errors(g, p).items():
        assert pooled.summary[k] == pytest.approx(v, rel=1e-12)
    for k in D.METRIC_NAMES:
        assert per.summary[k] == pytest.approx(np.mean([r.metrics[k] for r in per.per_image]))
    assert per.summary["si_log"] != pytest.approx(pooled.summary["si_log"])  # different offsets per image
    assert per.n_valid_pixels == pooled.n_valid_pixels == 22


# ---- invalid predictions, empty sets, masks -------------------------------------------------

def test_invalid_predictions_counted_and_excluded_or_raised():
    gt = np.full((2, 3), 4.0)
    pred = np.array([[4.0, np.nan, -1.0], [0.0, np.inf, 8.0]])
    r = D.evaluate_depth_image(pred, gt)
    assert r.n_invalid_pred == 4 and r.n_valid == 2
    assert r.metrics["abs_rel"] == pytest.approx(0.5)  # (0 + 1) / 2
    strict = dataclasses.replace(D.NO_PROTOCOL, invalid_prediction=D.InvalidPrediction.RAISE)
    with pytest.raises(InputError, match="4 of 6"):
        D.evaluate_depth([pred], [gt], strict, names=["f1"])
    # invalid predictions at pixels without ground truth do not count
    gt2 = gt.copy()
    gt2[0, 1] = 0.0
    assert D.evaluate_depth_image(pred, gt2).n_invalid_pred == 3


def test_empty_valid_set_is_nan_with_count_zero():
    gt = np.zeros((4, 4))
    r = D.evaluate_depth_image(np.ones((4, 4)), gt)
    assert r.n_valid == 0 and all(math.isnan(v) for v in r.metrics.values())
    ev = D.evaluate_depth([np.ones((4, 4)), np.full((4, 4), 2.0)], [gt, np.full((4, 4), 2.0)])
    assert ev.n_images == 2 and ev.n_images_empty == 1 and ev.n_valid_pixels == 16
    assert ev.summary["abs_rel"] == 0.0  # the empty image is left out, not averaged as NaN/0
    all_empty = D.evaluate_depth([np.ones((4, 4))], [gt])
    assert all(math.isnan(v) for v in all_empty.summary.values())
    assert all_empty.to_dict()["si_log"] is None


def test_mask_scores_subset_and_complement_partitions():
    rng = np.random.default_rng(4)
    gt = rng.uniform(1, 20, (6, 6))
    pred = gt * 1.1
    pred[:3] = gt[:3] * 2.0
    moving = np.zeros((6, 6), bool)
    moving[:3] = True
    a = D.evaluate_depth([pred], [gt], masks=[moving])
    b = D.evaluate_depth([pred], [gt], masks=[~moving])
    assert a.n_valid_pixels + b.n_valid_pixels == 36
    assert a.summary["abs_rel"] == pytest.approx(1.0)
    assert b.summary["abs_rel"] == pytest.approx(0.1)
    with pytest.raises(InputError, match="mask shape"):
        D.evaluate_depth([pred], [gt], masks=[np.ones((5, 6), bool)])


def test_fixed_scale_scores_a_subset_at_the_whole_image_scale():
    # truth 4 m everywhere; the static 2/3 of the pixels predicted at 2 m, a moving third at
    # 12 m: median scaling on the whole image gives 4 / 2 = 2, so the moving pixels come out at
    # 24 m (abs_rel 5) and the static ones exact; a median fitted on the moving pixels alone
    # (4 / 12) would make them exact too (abs_rel 0) and hide their error
    gt = np.full((3, 4), 4.0)
    moving = np.zeros((3, 4), bool)
    moving[0] = True
    pred = np.where(moving, 12.0, 2.0)
    prot = dataclasses.replace(D.NO_PROTOCOL, scaling=D.Scaling.MEDIAN)
    whole = D.evaluate_depth_image(pred, gt, prot)
    assert whole.scale == pytest.approx(2.0)
    sub = D.evaluate_depth_image(pred, gt, prot, mask=moving, scale=whole.scale)
    assert sub.scale == 2.0 and sub.metrics["abs_rel"] == pytest.approx(5.0)
    assert D.evaluate_depth_image(pred, gt, prot, mask=moving).metrics["abs_rel"] == pytest.approx(0.0, abs=1e-12)
    static = D.evaluate_depth_image(pred, gt, prot, mask=~moving, scale=whole.scale)
    assert static.metrics["abs_rel"] == pytest.approx(0.0, abs=1e-12)
    # the scale is used as given, whatever the protocol fits (12 m x 0.5 = 6 m against 4 m)
    fixed = D.evaluate_depth_image(pred, gt, D.NO_PROTOCOL, mask=moving, scale=0.5)
    assert fixed.metrics["abs_rel"] == pytest.approx(0.5)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InputError, match="finite and positive"):
            D.evaluate_depth_image(pred, gt, prot, scale=bad)
    with pytest.raises(InputError, match="1 scales for 2 images"):
        D.evaluate_depth([pred, pred], [gt, gt], prot, scales=[1.0])
    with pytest.raises(ValueError, match="GLOBAL_MEDIAN"):
        D.evaluate_depth([pred], [gt], dataclasses.replace(prot, scaling=D.Scaling.GLOBAL_MEDIAN), scales=[1.0])


def test_bilinear_resize_does_not_blend_a_sparse_maps_holes_into_depths():
    # a 2x4 sparse map with holes (0 and NaN) resized to 4x8: before the fix, pixels between
    # 10 m and a hole came out at 2.5-7.5 m and counted as valid estimates
    pred = np.array([[10.0, 0.0, 10.0, 10.0], [10.0, 10.0, np.nan, 10.0]])
    up = D.resize_prediction(pred, (4, 8), D.Resize.BILINEAR)
    ok = np.isfinite(up)
    assert ok.any() and (~ok).any()
    np.testing.assert_allclose(up[ok], 10.0)  # every valid pixel is a depth, none a blend with a hole
    # nearest-neighbour resizing copies the holes as they are; dense maps are unchanged
    near = D.resize_prediction(pred, (4, 8), D.Resize.NEAREST)
    assert np.count_nonzero(near == 0.0) == 4 and np.count_nonzero(np.isnan(near)) == 4
    dense = np.arange(1.0, 9.0).reshape(2, 4)
    import cv2
    np.testing.assert_allclose(D.resize_prediction(dense, (4, 8), D.Resize.BILINEAR),
                               cv2.resize(dense, (8, 4), interpolation=cv2.INTER_LINEAR))
    r = D.evaluate_depth_image(pred, np.full((4, 8), 10.0))
    assert r.n_invalid_pred == int((~ok).sum()) and r.metrics["abs_rel"] == pytest.approx(0.0, abs=1e-12)


def test_resize_and_shape_errors():
    gt = np.full((4, 6), 3.0)
    r = D.evaluate_depth_image(np.full((2, 3), 3.0), gt)
    assert r.n_valid == 24 and r.metrics["rmse"] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(InputError, match="does not resize"):
        D.evaluate_depth_image(np.full((2, 3), 3.0), gt, dataclasses.replace(D.NO_PROTOCOL, resize=D.Resize.NONE))
    with pytest.raises(InputError, match="HxW"):
        D.evaluate_depth_image(np.ones((2, 3, 2)), gt)
    with pytest.raises(InputError, match="2 predictions"):
        D.evaluate_depth([gt, gt], [gt])
    with pytest.raises(TypeError):
        D.DepthProtocol(crop="garg")


# ---- independent reference: a monodepth2-style evaluation loop ------------------------------

def _reference_compute_errors(gt, pred):
    """Transcribed from monodepth2 evaluate_depth.compute_errors (independent of our code)."""
    thresh = np.maximum((gt / pred), (pred / gt))
    a1 = (thresh < 1.25).mean()
    a2 = (thresh < 1.25**2).mean()
    a3 = (thresh < 1.25**3).mean()
    rmse = np.sqrt(((gt - pred) ** 2).mean())
    rmse_log = np.sqrt(((np.log(gt) - np.log(pred)) ** 2).mean())
    abs_rel = np.mean(np.abs(gt - pred) / gt)
    sq_rel = np.mean(((gt - pred) ** 2) / gt)
    return abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3


def _reference_eval(gt_depths, pred_depths):
    """monodepth2's Eigen-split loop: caps, Garg crop, median scaling, clamp, mean over images."""
    import cv2

    errors, silogs = [], []
    for gt_depth, pred_depth in zip(gt_depths, pred_depths):
        gt_height, gt_width = gt_depth.shape[:2]
        pred_depth = cv2.resize(pred_depth, (gt_width, gt_height))
        mask = np.logical_and(gt_depth > 1e-3, gt_depth < 80)
        crop = np.array([0.40810811 * gt_height, 0.99189189 * gt_height,
                         0.03594771 * gt_width, 0.96405229 * gt_width]).astype(np.int32)
        crop_mask = np.zeros(mask.shape)
        crop_mask[crop[0]:crop[1], crop[2]:crop[3]] = 1
        mask = np.logical_and(mask, crop_mask)
        pred_depth = pred_depth[mask]
        gt_depth = gt_depth[mask]
        pred_depth *= np.median(gt_depth) / np.median(pred_depth)
        pred_depth[pred_depth < 1e-3] = 1e-3
        pred_depth[pred_depth > 80] = 80
        errors.append(_reference_compute_errors(gt_depth, pred_depth))
        d = np.log(pred_depth) - np.log(gt_depth)
        silogs.append(np.sqrt(np.mean(d**2) - np.mean(d) ** 2))
    return np.array(errors).mean(0), float(np.mean(silogs))


def test_kitti_protocol_matches_monodepth2_style_loop():
    rng = np.random.default_rng(5)
    gts, preds = [], []
    for _ in range(3):
        gt = rng.uniform(0.5, 90, (75, 248))
        gt[rng.random(gt.shape) < 0.7] = 0.0  # sparse like projected LiDAR
        gts.append(gt)
        preds.append(rng.uniform(0.05, 3.0, (38, 124)))  # half resolution, wrong scale
    ref, ref_silog = _reference_eval(gts, preds)
    ours = D.evaluate_depth(preds, gts, D.KITTI_PROTOCOL).summary
    names = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
    for k, v in zip(names, ref):
        assert ours[k] == pytest.approx(v, rel=1e-9), k
    assert ours["si_log"] == pytest.approx(ref_silog, rel=1e-7)


def test_integer_scale_known_answers():
    kitti = (375, 1242)
    assert D.integer_scale(kitti, kitti) == 1
    assert D.integer_scale((188, 621), kitti) == 2 and D.integer_scale((187, 621), kitti) == 2   # 375 / 2 rounded
    assert D.integer_scale((94, 311), kitti) == 4
    assert D.integer_scale((750, 2484), kitti) == -2                                            # twice as large
    assert D.integer_scale((1242, 375), kitti) is None                                          # transposed
    assert D.integer_scale((192, 640), kitti) is None                                           # another aspect
    assert D.integer_scale((186, 621), kitti) is None and D.integer_scale((751, 2484), kitti) is None
    assert D.integer_scale((40, 30), (30, 40)) is None and D.integer_scale((15, 20), (30, 40)) == 2


# ---- the fast path against the plain float64 formulation (issue 37) --------------------------

def _plain_float64_image(gt, pred, protocol, mask=None):
    """The pipeline as written before the fast path: boolean masks over the whole image (the caps
    compared in the map's own dtype, as numpy compares a float32 array with a Python float: a
    float32 1e-3 is not above the 1e-3 m cap), then float64 values, np.median and np.mean
    (full-resolution predictions only)."""
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(gt) & (gt > protocol.min_depth) & (gt < protocol.max_depth)
    valid &= D.crop_mask(gt.shape, protocol.crop)
    if mask is not None:
        valid &= mask
    g, p = gt[valid].astype(np.float64), pred[valid].astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(p) & (p > 0)
    g, p = g[ok], p[ok]
    scale = float(np.median(g) / np.median(p)) if protocol.scaling is D.Scaling.MEDIAN else 1.0
    p = p * scale
    if protocol.clamp_prediction:
        p = np.clip(p, protocol.min_depth, protocol.max_depth)
    lr = np.log(p / g)
    ratio = np.maximum(g / p, p / g)
    return scale, int((~ok).sum()), {
        "si_log": np.sqrt(np.mean((lr - lr.mean()) ** 2)), "abs_rel": np.mean(np.abs(g - p) / g),
        "sq_rel": np.mean((g - p) ** 2 / g), "rmse": np.sqrt(np.mean((g - p) ** 2)), "rmse_log": np.sqrt(np.mean(lr**2)),
        "a1": np.mean(ratio < 1.25), "a2": np.mean(ratio < 1.25**2), "a3": np.mean(ratio < 1.25**3)}


def _lidar_like(rng, shape=(375, 1242), valid=0.04):
    """float32 sparse ground truth and a float32 prediction with every kind of bad value."""
    gt = rng.uniform(0.5, 95, shape).astype(np.float32)        # some beyond the 80 m cap
    gt[rng.random(shape) > valid] = 0.0
    gt.flat[rng.choice(gt.size, 50)] = np.nan
    gt.flat[rng.choice(gt.size, 20)] = np.inf
    gt.flat[rng.choice(gt.size, 20)] = -np.inf
    gt.flat[rng.choice(gt.size, 20)] = 1e-3                    # exactly the cap: invalid
    pred = (np.where(gt > 0, np.nan_to_num(gt, posinf=50), 20) * rng.uniform(0.7, 1.3, shape) * 0.3).astype(np.float32)
    pred.flat[rng.choice(pred.size, 2000)] = 0.0
    pred.flat[rng.choice(pred.size, 200)] = -1.0
    pred.flat[rng.choice(pred.size, 200)] = np.nan
    return gt, pred


@pytest.mark.parametrize("protocol", [D.KITTI_PROTOCOL, D.KITTI_METRIC_PROTOCOL, D.NO_PROTOCOL,
                                      dataclasses.replace(D.KITTI_PROTOCOL, crop=D.Crop.EIGEN)])
def test_fast_path_equals_plain_float64_on_sparse_float32_maps(protocol):
    rng = np.random.default_rng(37)
    for k in range(4):
        gt, pred = _lidar_like(rng, valid=(0.04, 0.3, 1.0, 0.001)[k])
        mask = rng.random(gt.shape) < 0.8 if k == 1 else None
        ours = D.evaluate_depth_image(pred, gt, protocol, mask=mask)
        scale, n_bad, ref = _plain_float64_image(gt, pred, protocol, mask)
        assert ours.n_invalid_pred == n_bad and ours.scale == scale
        for name, value in ref.items():   # the same arithmetic in the same order: equal to the last bit
            assert ours.metrics[name] == value, name


def test_fast_path_equals_plain_float64_for_a_whole_set():
    rng = np.random.default_rng(38)
    pairs = [_lidar_like(rng, shape=(120, 400)) for _ in range(5)]
    gts, preds = [g for g, _ in pairs], [p for _, p in pairs]
    refs = [_plain_float64_image(g, p, D.KITTI_PROTOCOL) for g, p in pairs]
    ours = D.evaluate_depth(preds, gts, D.KITTI_PROTOCOL).summary
    for name in D.METRIC_NAMES:
        assert ours[name] == pytest.approx(np.mean([r[2][name] for r in refs]), rel=1e-12, abs=1e-15), name
    glob = dataclasses.replace(D.KITTI_PROTOCOL, scaling=D.Scaling.GLOBAL_MEDIAN)
    assert D.evaluate_depth(preds, gts, glob).global_scale == float(np.median([r[0] for r in refs]))


@pytest.mark.parametrize("n", [1, 2, 7, 10, 1001])
def test_median_exact_is_np_median(n):
    values = np.random.default_rng(n).uniform(0.1, 80, n)
    for arr in (values, values.astype(np.float32)):
        assert D.median_exact(arr) == float(np.median(arr.astype(np.float64)))
    with pytest.raises(ValueError):
        D.median_exact(np.zeros(0))


def test_valid_gt_indices_select_what_the_mask_selects():
    rng = np.random.default_rng(1)
    gt, _ = _lidar_like(rng, shape=(50, 90), valid=0.5)
    for protocol in (D.KITTI_PROTOCOL, D.NO_PROTOCOL, dataclasses.replace(D.KITTI_PROTOCOL, crop=D.Crop.EIGEN)):
        np.testing.assert_array_equal(D.valid_gt_indices(gt, protocol), np.flatnonzero(D.valid_gt_mask(gt, protocol)))
    tiny = np.ones((2, 3))   # a crop that truncates to nothing
    assert D.valid_gt_indices(tiny, D.KITTI_PROTOCOL).size == D.valid_gt_mask(tiny, D.KITTI_PROTOCOL).sum()
