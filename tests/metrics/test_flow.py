"""Flow: EPE and KITTI 2015 Fl on hand-built fields, the regions (occ/noc, bg/fg), the
devkit's aggregation over images, and the devkit's hole filling; cross-checked against a
pixel-loop transcription of the KITTI devkits' C++ (float32, as they compute)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sfmbench.errors import InputError
from sfmbench.metrics import flow as F


def test_epe_known_answer():
    gt = np.zeros((1, 2, 2))
    pred = np.array([[[3.0, 4.0], [0.0, 0.0]]])
    np.testing.assert_allclose(F.end_point_error(pred, gt), [[5.0, 0.0]])


def test_outlier_needs_both_thresholds():
    # gt magnitudes 100, 100, 10, 0; errors 4 (4 % of 100: inlier), 6 (6 %: outlier),
    # 2.9 (< 3 px: inlier), 3.5 with |gt| = 0 (outlier)
    gt = np.array([[[100.0, 0], [100.0, 0], [10.0, 0], [0.0, 0]]])
    pred = gt + np.array([[[4.0, 0], [6.0, 0], [2.9, 0], [0, 3.5]]])
    r = F.flow_image_errors(pred, gt)["all"]
    assert r.n_outliers == 2 and r.n_valid == 4
    assert r.fl == pytest.approx(50.0)
    assert r.epe == pytest.approx((4 + 6 + 2.9 + 3.5) / 4)
    # exactly 3 px is not > 3 px
    r3 = F.flow_image_errors(np.array([[[3.0, 0.0]]]), np.zeros((1, 1, 2)))["all"]
    assert r3.n_outliers == 0


def test_the_5_percent_boundary_in_the_devkits_float32():
    # |g - p| / |g| = 4 / 80 and 5 / 100 are 0.05f = 0.0500000007 in float32, above the double
    # 0.05: outliers in the devkit, so here; 3.9 / 80 is below
    gt = np.array([[[80.0, 0.0], [60.0, 80.0], [80.0, 0.0]]])
    pred = np.array([[[84.0, 0.0], [63.0, 84.0], [83.9, 0.0]]])
    np.testing.assert_array_equal(F.outliers(pred, gt), [[True, True, False]])


def test_regions_bg_fg_occ_noc_by_hand():
    gt = np.zeros((2, 3, 2))
    pred = np.zeros((2, 3, 2))
    pred[0, 0] = (10, 0)     # outlier, non-occluded, background
    pred[1, 1] = (0, 20)     # outlier, occluded, object 1
    pred[0, 2] = (1, 0)      # inlier, non-occluded, object 2
    occ = np.ones((2, 3), bool)
    occ[1, 0] = False        # no ground truth
    noc = np.array([[True, True, True], [False, False, False]])
    obj = np.array([[0, 0, 2], [0, 1, 1]])
    r = F.flow_image_errors(pred, gt, occ, noc, obj)
    assert list(r) == list(F.REGIONS)
    assert (r["all"].n_valid, r["all"].n_outliers, r["all"].epe_sum) == (5, 2, 31.0)
    assert (r["bg"].n_valid, r["bg"].n_outliers) == (2, 1)        # (0,0), (0,1)
    assert (r["fg"].n_valid, r["fg"].n_outliers) == (3, 1)        # (0,2), (1,1), (1,2)
    assert (r["noc"].n_valid, r["noc"].n_outliers) == (3, 1)
    assert (r["noc_bg"].n_valid, r["noc_fg"].n_valid) == (2, 1)
    assert (r["occ"].n_valid, r["occ"].n_outliers) == (2, 1)
    assert r["fg"].fl == pytest.approx(100 / 3)
    # without noc masks or an object map only the regions they define
    assert list(F.flow_image_errors(pred, gt, occ)) == ["all"]
    assert list(F.flow_image_errors(pred, gt, occ, obj_map=obj)) == ["all", "bg", "fg"]


def test_fl_is_pooled_and_epe_is_the_mean_of_per_image_means():
    gt = np.zeros((1, 4, 2))
    a = np.zeros((1, 4, 2))
    a[0, 0] = (8, 0)                       # image a: 1 outlier of 4, EPE 2
    b = np.zeros((1, 4, 2))
    valid_b = np.array([[True, False, False, False]])
    b[0, 0] = (4, 0)                       # image b: 1 outlier of 1, EPE 4
    ev = F.evaluate_flow([a, b], [gt, gt], [np.ones((1, 4), bool), valid_b], names=["a", "b"])
    assert ev.fl("all") == pytest.approx(100 * 2 / 5)          # pooled counts, not (25 + 100) / 2
    assert ev.epe("all") == pytest.approx((2 + 4) / 2)         # per-image means averaged
    assert ev.epe_pooled("all") == pytest.approx(12 / 5)
    d = ev.to_dict()
    assert d["n_images"] == 2 and d["all"]["n_outliers"] == 2 and d["all"]["epe"] == pytest.approx(3.0)
    assert ev.per_image[1]["all"].fl == pytest.approx(100.0)


def test_an_image_without_pixels_in_a_region_is_left_out_of_its_epe_mean():
    gt = np.zeros((1, 2, 2))
    pred = np.full((1, 2, 2), 1.0)
    no_objects, one_object = np.zeros((1, 2), int), np.array([[0, 3]])
    ev = F.evaluate_flow([pred, 2 * pred], [gt, gt], obj_maps=[no_objects, one_object])
    assert ev.epe("fg") == pytest.approx(2 * math.sqrt(2))     # the second image only
    assert ev.to_dict()["fg"]["n_images"] == 1
    assert math.isnan(F.evaluate_flow([], []).epe("all"))


def test_perfect_flow_and_default_validity_from_nan_gt():
    rng = np.random.default_rng(0)
    gt = rng.normal(0, 10, (5, 6, 2))
    gt[0, 0] = np.nan
    pred = np.nan_to_num(gt)
    ev = F.evaluate_flow([pred], [gt])
    assert ev.pooled("all").n_valid == 29 and ev.epe("all") == 0.0 and ev.fl("all") == 0.0
    assert ev.regions == ("all",)


def test_empty_region_and_bad_input():
    r = F.flow_image_errors(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)), np.zeros((2, 2), bool))["all"]
    assert r.n_valid == 0 and math.isnan(r.epe) and math.isnan(r.fl)
    with pytest.raises(InputError, match="NaN/inf predicted"):
        F.flow_image_errors(np.full((2, 2, 2), np.nan), np.zeros((2, 2, 2)), np.ones((2, 2), bool), name="000007")
    # a NaN prediction where there is no ground truth is not scored, so not an error
    pred = np.zeros((2, 2, 2))
    pred[0, 0] = np.nan
    assert F.flow_image_errors(pred, np.zeros((2, 2, 2)), np.array([[False, True], [True, True]]))["all"].n_valid == 3
    with pytest.raises(InputError, match="HxWx2"):
        F.flow_image_errors(np.zeros((2, 2)), np.zeros((2, 2, 2)))
    with pytest.raises(InputError, match="differs"):
        F.flow_image_errors(np.zeros((2, 3, 2)), np.zeros((2, 2, 2)))
    with pytest.raises(InputError, match="object map"):
        F.flow_image_errors(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)), obj_map=np.zeros((3, 2)))
    with pytest.raises(InputError, match="ground-truth flow is NaN"):
        F.flow_image_errors(np.zeros((1, 1, 2)), np.full((1, 1, 2), np.nan), np.ones((1, 1), bool))
    with pytest.raises(InputError, match="2 predicted flows but 1 ground-truth"):
        F.evaluate_flow([np.zeros((1, 1, 2))] * 2, [np.zeros((1, 1, 2))])


def test_fill_missing_known_answer():
    u = np.array([[np.nan, 5.0, np.nan, np.nan, 2.0, np.nan],
                  [np.nan] * 6,
                  [1.0, np.nan, 7.0, np.nan, np.nan, np.nan],
                  [np.nan] * 6])
    flow = np.stack([u, -u], axis=-1)
    filled = F.fill_missing(flow, np.isfinite(u))
    # row 0: a gap between 5 and 2 takes min per component (u: 2; v: min(-5, -2) = -5); ends extrapolated
    np.testing.assert_array_equal(filled[0, :, 0], [5, 5, 2, 2, 2, 2])
    np.testing.assert_array_equal(filled[0, :, 1], [-5, -5, -5, -5, -2, -2])
    np.testing.assert_array_equal(filled[2, :, 0], [1, 1, 7, 7, 7, 7])
    np.testing.assert_array_equal(filled[1], 0.0)           # an interior empty row: the devkit's (0, 0)
    np.testing.assert_array_equal(filled[3], filled[2])     # a bottom empty row: the last filled row
    assert filled.dtype == np.float32 and np.isfinite(filled).all()
    np.testing.assert_array_equal(F.fill_missing(flow, np.zeros((4, 6), bool)), 0.0)


# --- an independent transcription of the KITTI devkits (pixel loops, float32) ------------------------

def _devkit_interpolate_background(fu, fv, valid):
    """io_flow.h FlowImage::interpolateBackground, loop for loop (u = column, v = row)."""
    fu, fv, valid = fu.copy(), fv.copy(), valid.copy()
    fu[~valid] = 0
    fv[~valid] = 0
    height, width = valid.shape
    for v in range(height):
        count = 0
        for u in range(width):
            if valid[v, u]:
                if count >= 1:
                    u1, u2 = u - count, u - 1
                    if u1 > 0 and u2 < width - 1:
                        iu = min(fu[v, u1 - 1], fu[v, u2 + 1])
                        iv = min(fv[v, u1 - 1], fv[v, u2 + 1])
                        for uc in range(u1, u2 + 1):
                            fu[v, uc], fv[v, uc], valid[v, uc] = iu, iv, True
                count = 0
            else:
                count += 1
        for u in range(width):
            if valid[v, u]:
                for u2 in range(u):
                    fu[v, u2], fv[v, u2], valid[v, u2] = fu[v, u], fv[v, u], True
                break
        for u in range(width - 1, -1, -1):
            if valid[v, u]:
                for u2 in range(u + 1, width):
                    fu[v, u2], fv[v, u2], valid[v, u2] = fu[v, u], fv[v, u], True
                break
    for u in range(width):
        for v in range(height):
            if valid[v, u]:
                for v2 in range(v):
                    fu[v2, u], fv[v2, u], valid[v2, u] = fu[v, u], fv[v, u], True
                break
        for v in range(height - 1, -1, -1):
            if valid[v, u]:
                for v2 in range(v + 1, height):
                    fu[v2, u], fv[v2, u], valid[v2, u] = fu[v, u], fv[v, u], True
                break
    return fu, fv


def _devkit_outliers(gt_u, gt_v, gt_valid, ip_u, ip_v, obj):
    """evaluate_scene_flow.cpp (2015) flowErrorsOutlier with O_map: (errors, pixels) of bg, fg, all."""
    counts = np.zeros(6, np.int64)
    f32 = np.float32
    for v in range(gt_valid.shape[0]):
        for u in range(gt_valid.shape[1]):
            if not gt_valid[v, u]:
                continue
            fu, fv = f32(gt_u[v, u]) - f32(ip_u[v, u]), f32(gt_v[v, u]) - f32(ip_v[v, u])
            f_dist = np.sqrt(f32(fu * fu + fv * fv))
            f_mag = np.sqrt(f32(f32(gt_u[v, u]) ** 2 + f32(gt_v[v, u]) ** 2))
            with np.errstate(divide="ignore", invalid="ignore"):
                # C++ promotes the floats to the double constants: compare as Python floats
                f_err = float(f_dist) > 3.0 and float(f32(f_dist / f_mag)) > 0.05
            k = 0 if obj[v, u] == 0 else 2
            counts[k] += f_err
            counts[k + 1] += 1
            counts[4] += f_err
            counts[5] += 1
    return counts


def _devkit_average(gt_u, gt_v, gt_valid, ip_u, ip_v):
    """evaluate_flow.cpp (2012) flowErrorsAverage: the image's mean end-point error."""
    total, n = np.float32(0), 0
    for v in range(gt_valid.shape[0]):
        for u in range(gt_valid.shape[1]):
            if gt_valid[v, u]:
                fu, fv = np.float32(gt_u[v, u] - ip_u[v, u]), np.float32(gt_v[v, u] - ip_v[v, u])
                total += np.sqrt(fu * fu + fv * fv)
                n += 1
    return float(total / max(n, 1))


def _random_image(rng, h=9, w=13):
    gt = rng.normal(0, 15, (h, w, 2)).astype(np.float32)
    gt[rng.random((h, w)) < 0.1] = 0.0                        # some zero-motion pixels
    gt[rng.random((h, w)) < 0.3] *= 8                         # large motions, where the 5 % threshold binds
    occ = rng.random((h, w)) > 0.3
    noc = occ & (rng.random((h, w)) > 0.2)
    obj = np.where(rng.random((h, w)) > 0.6, rng.integers(1, 4, (h, w)), 0)
    pred = (gt + rng.normal(0, 4, gt.shape)).astype(np.float32)
    gt, pred = np.round(gt * 64) / 64, np.round(pred * 64) / 64     # KITTI PNG's 1/64 px grid
    gt[0, :2], pred[0, :2] = (80.0, 0.0), (84.0, 0.0)               # on the 5 % boundary (float32)
    occ[0, :2] = noc[0, :2] = True
    pred_valid = rng.random((h, w)) > 0.25
    pred_valid[0, :2] = True
    pred_valid[4] = False                                     # an empty row
    return gt, occ, noc, obj, pred, pred_valid


def test_fill_missing_equals_the_devkit_transcription():
    rng = np.random.default_rng(3)
    for _ in range(5):
        _, _, _, _, pred, pred_valid = _random_image(rng)
        pred[~pred_valid] = np.nan
        fu, fv = _devkit_interpolate_background(pred[..., 0], pred[..., 1], pred_valid)
        np.testing.assert_array_equal(F.fill_missing(pred, pred_valid), np.stack([fu, fv], axis=-1))


def test_fl_and_epe_equal_the_devkit_transcription_over_images():
    rng = np.random.default_rng(7)
    images = [_random_image(rng) for _ in range(4)]
    preds, devkit_occ, devkit_noc, epe_occ, epe_noc = [], np.zeros(6, np.int64), np.zeros(6, np.int64), [], []
    for gt, occ, noc, obj, pred, pred_valid in images:
        filled = F.fill_missing(pred, pred_valid)
        preds.append(filled)
        ip_u, ip_v = filled[..., 0], filled[..., 1]
        devkit_occ += _devkit_outliers(gt[..., 0], gt[..., 1], occ, ip_u, ip_v, obj)
        devkit_noc += _devkit_outliers(gt[..., 0], gt[..., 1], noc, ip_u, ip_v, obj)
        epe_occ.append(_devkit_average(gt[..., 0], gt[..., 1], occ, ip_u, ip_v))
        epe_noc.append(_devkit_average(gt[..., 0], gt[..., 1], noc, ip_u, ip_v))
    ev = F.evaluate_flow(preds, [im[0] for im in images], [im[1] for im in images], [im[2] for im in images],
                         [im[3] for im in images])
    for prefix, dk in (("", devkit_occ), ("noc_", devkit_noc)):
        for k, region in enumerate(("bg", "fg", "all" if not prefix else "noc")):
            name = region if region in ("all", "noc") else prefix + region
            p = ev.pooled(name)
            assert (p.n_outliers, p.n_valid) == (dk[2 * k], dk[2 * k + 1]), name
            assert ev.fl(name) == pytest.approx(100 * dk[2 * k] / dk[2 * k + 1])
    assert ev.epe("all") == pytest.approx(np.mean(epe_occ), rel=1e-5)
    assert ev.epe("noc") == pytest.approx(np.mean(epe_noc), rel=1e-5)
