"""Known answers of the learning benchmark's depth scoring (benchmarks/sfmnet_learning.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest


@pytest.fixture(scope="module")
def bench():
    import sfmbench_bench_sfmnet_learning

    return sfmbench_bench_sfmnet_learning


def test_score_splits_static_and_moving_pixels(bench):
    # four pixels at 10 m; the scene predicted twice too far, the moving object (pixel 0) 8 x:
    # log ratios (3, 1, 1, 1) log 2, image mean 1.5 log 2, moving residual +1.5 log 2
    gt = np.full((1, 4), 10.0)
    pred = np.array([[80.0, 20.0, 20.0, 20.0]])
    moving = np.array([[True, False, False, False]])
    out = bench.score([pred], [gt], [moving])
    assert out["si_log"] == pytest.approx(math.sqrt(0.75) * math.log(2))
    assert out["si_log_static"] == pytest.approx(0.0, abs=1e-12)
    assert out["si_log_moving"] == pytest.approx(1.5 * math.log(2))
    assert out["moving_log_bias"] == pytest.approx(1.5 * math.log(2))
    assert out["n_moving_pixels"] == 1 and out["n_images"] == 1
    # the object 2 x too near instead (log ratio -1 log 2, residual -1.5 log 2): the bias changes
    # sign, the RMS does not
    near = bench.score([np.array([[5.0, 20.0, 20.0, 20.0]])], [gt], [moving])
    assert near["moving_log_bias"] == pytest.approx(-1.5 * math.log(2)) and near["si_log_moving"] == pytest.approx(out["si_log_moving"])


def test_score_skips_invalid_depth_and_images_without_moving_pixels(bench):
    gt = np.array([[10.0, np.nan, 0.0, 90.0, 5.0]])  # NaN, 0 and beyond 80 m are not scored
    pred = np.array([[10.0, 1.0, 1.0, 1.0, 5.0]])
    out = bench.score([pred], [gt], [None])
    assert out["si_log"] == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(out["si_log_moving"]) and math.isnan(out["moving_log_bias"])
    with pytest.raises(ValueError, match="prediction"):
        bench.score([pred[:, :3]], [gt], [None])


def _motion(t):
    m = np.eye(4)
    m[:3, 3] = t
    return m


def test_motion_errors_score_the_vertical_heading_against_the_truth(bench):
    # truth: forward with a 0.6 and a 0.8 vertical component of the unit translation (3-4-5
    # triangles); estimate: straight ahead and exactly right. Vertical errors 0.6 and 0
    gt = np.stack([_motion([0.0, 0.6, -0.8]), _motion([0.0, -0.8, -0.6])])
    est = np.stack([_motion([0.0, 0.0, -2.0]), _motion([0.0, -1.6, -1.2])])
    out = bench.motion_errors(gt, est)
    assert out["rot_err_deg"] == pytest.approx(0.0, abs=1e-9)
    assert out["t_dir_y"] == pytest.approx((0.0 - 0.8) / 2)
    assert out["t_dir_y_rmse"] == pytest.approx(math.sqrt(0.6 ** 2 / 2))
    assert out["t_dir_err_deg"] == pytest.approx(math.degrees(math.acos(0.8)) / 2)


def test_static_depth_bins_place_the_error_by_true_depth(bench):
    # static pixels at 2, 4, 16 and 60 m; the 2 m one predicted twice too far, the 60 m one twice
    # too near: log residuals (+1, 0, 0, -1) log 2 with mean 0. The moving pixel (1000 m for 10 m)
    # is left out, and an image of only invalid depth adds nothing
    gt = np.array([[2.0, 4.0, 16.0, 60.0, 10.0]])
    pred = np.array([[4.0, 4.0, 16.0, 30.0, 1000.0]])
    moving = np.array([[False, False, False, False, True]])
    out = bench.static_depth_bins([pred, pred], [gt, np.full_like(gt, np.nan)], [moving, None])
    by_lo = {b["lo_m"]: b for b in out["bins"]}
    assert [b["lo_m"] for b in out["bins"]] == list(bench.DEPTH_BINS_M[:-1])
    ln2 = math.log(2)
    assert by_lo[0.0]["frac"] == pytest.approx(0.25) and by_lo[0.0]["bias"] == pytest.approx(ln2)
    assert by_lo[0.0]["rms"] == pytest.approx(ln2) and by_lo[0.0]["share"] == pytest.approx(0.5)
    assert by_lo[40.0]["bias"] == pytest.approx(-ln2) and by_lo[40.0]["share"] == pytest.approx(0.5)
    assert by_lo[3.0]["bias"] == pytest.approx(0.0, abs=1e-12) and by_lo[3.0]["share"] == pytest.approx(0.0, abs=1e-12)
    assert by_lo[5.0]["frac"] == 0 and math.isnan(by_lo[5.0]["bias"]) and math.isnan(by_lo[5.0]["share"])
    assert sum(b["frac"] for b in out["bins"]) == pytest.approx(1.0)


def test_static_log_slope_measures_a_compressed_depth_range(bench):
    # pred = c gt^0.5 with a different scale c per image: slope 0.5 exactly (scale removed per
    # image); pred = c gt: slope 1 and no residual in any bin
    gt = np.array([[2.0, 5.0, 12.0, 30.0, 70.0]])
    half = bench.static_depth_bins([3 * gt ** 0.5, 7 * gt ** 0.5], [gt, gt], [None, None])
    assert half["log_slope"] == pytest.approx(0.5)
    exact = bench.static_depth_bins([0.1 * gt], [gt], [None])
    assert exact["log_slope"] == pytest.approx(1.0)
    assert all(b["bias"] == pytest.approx(0.0, abs=1e-12) for b in exact["bins"] if b["frac"])
    empty = bench.static_depth_bins([gt], [np.zeros_like(gt)], [None])
    assert empty["bins"] == [] and math.isnan(empty["log_slope"])
    with pytest.raises(ValueError, match="increasing"):
        bench.static_depth_bins([gt], [gt], [None], edges=(0.0, 5.0, 5.0))
    with pytest.raises(ValueError, match="prediction"):
        bench.static_depth_bins([gt[:, :2]], [gt], [None])


def test_runs_that_say_they_use_nothing_carry_no_motion_prior(bench):
    """A row labelled "none" (fully self-supervised) must not train with the street motion prior,
    stereo pairs or a supervised mode."""
    from sfmbench.registry import create_model

    named = [name for name, (_, _, uses) in bench.RUNS.items() if uses.startswith("none")]
    assert {"seq_nomasks", "seq_masks", "seq_nomasks_no_automask", "seq_masks_no_ssim"} <= set(named)
    for name in named:
        model_name, config, _ = bench.RUNS[name]
        assert set(config) == {"overrides"}, name  # no mode
        model = create_model(model_name, **config)
        cfg = model.net_config
        assert tuple(cfg.translation_prior_m) == (0.0, 0.0, 0.0), name
        assert cfg.mode == "self" and cfg.weights.photometric_stereo == 0.0, name
    ablation = bench._ablation("seq_masks", "auto-masking off", auto_mask=False)
    assert ablation == ("sfmnet_seq_masks", {"overrides": {"translation_prior_m": [0.0, 0.0, 0.0], "auto_mask": False}},
                        "none; auto-masking off")


def test_every_run_builds_its_configuration_with_the_override_applied(bench):
    """Each run of RUNS names a registry model and fields the configuration has (a field removed
    from SfMNetConfig fails here, not after a training run), and each override takes effect."""
    from sfmbench.registry import create_model

    for name, (model_name, config, uses) in bench.RUNS.items():
        cfg = create_model(model_name, **config).net_config
        assert uses, name
        for key, value in config.get("overrides", {}).items():
            got = getattr(cfg, key)
            if key == "weights":
                assert all(getattr(got, term) == w for term, w in value.items()), name
            else:
                assert (list(got) if isinstance(got, tuple) else got) == value, (name, key)


def test_mask_stats_measure_coverage_spread_and_where_the_masks_sit(bench):
    # image 1: two masks over 4 pixels, mask 0 = (0.9, 0.9, 0.1, 0.1), mask 1 = 0.2 everywhere;
    # pixels 0 and 1 move. Above 0.5: pixels 0 and 1 (both moving), none of the rest.
    # image 2: masks 0.3 everywhere (on but spread evenly), no moving pixels marked
    m1 = np.array([[[0.9, 0.9, 0.1, 0.1]], [[0.2, 0.2, 0.2, 0.2]]])
    mv1 = np.array([[True, True, False, False]])
    m2 = np.full((2, 1, 4), 0.3)
    out = bench.mask_stats([m1, m2, None], [mv1, None, mv1])
    assert out["mask_any_frac"] == pytest.approx((0.5 + 0.0) / 2)
    assert out["mask_mean"] == pytest.approx(((0.5 + 0.2) / 2 + 0.3) / 2)
    # per-mask standard deviations 0.4 and 0 (image 1), 0 and 0 (image 2)
    assert out["mask_spatial_sd"] == pytest.approx((0.2 + 0.0) / 2)
    assert out["mask_on_moving"] == pytest.approx(1.0) and out["mask_on_static"] == pytest.approx(0.0)
    # without masks: nothing; without moving pixels marked: NaN where they would count
    assert bench.mask_stats([None, None], [mv1, None]) == {}
    alone = bench.mask_stats([m2], [None])
    assert math.isnan(alone["mask_on_moving"]) and alone["mask_spatial_sd"] == pytest.approx(0.0)


