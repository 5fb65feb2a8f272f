"""OpenCV SGBM stereo: a pair shifted by a known disparity, the method's contract, and the real
KITTI 2015 frame 000046 (read straight from its files: the sample has no calibration)."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.baselines.opencv_sgbm import (OpenCVSGBM, SGBMConfig, num_disparities_for, sgbm_disparity)
from sfmbench.data.kitti_flow import disparity_to_depth, read_disparity_png
from sfmbench.errors import PluginError
from sfmbench.io.images import read_rgb
from sfmbench.metrics import depth as MD
from sfmbench.metrics import disparity as MDISP
from sfmbench.models.base import FitContext
from sfmbench.types import Frame, Intrinsics, Sequence

CTX = FitContext(seed=0)
SHIFT_PX = 7                     # true disparity of the shifted pair
SIZE = (64, 192)
FX, BASELINE_M = 100.0, 0.5      # fx * B = 50: depth 50 / 7 m
NUM_DISP = 32

# The real frame (KITTI 2015 training 000046); fx * B of the 2011_09_26 drives' P_rect_02 / P_rect_03.
KITTI_FX, KITTI_B = 721.5377, 0.5327
KITTI_NUM_DISP = 272             # num_disparities_for(fx * B, 1.5 m)
KITTI_PROTOCOL = MD.DepthProtocol(min_depth=MD.KITTI_MIN_DEPTH_M, max_depth=MD.KITTI_MAX_DEPTH_M,
                                  clamp_prediction=True)
# Windows around what the default configuration and wls=True measure on frame 000046 (the figures,
# and why the left padding stays, in docs/baselines.md); without the padding the default fails them.
D1_ALL_PCT = (2.7, 3.3)
DENSITY = (0.80, 0.85)
SI_LOG = (0.075, 0.10)
WLS_D1_ALL_PCT = (4.2, 5.0)
WLS_DENSITY = (0.99, 1.0)


def shifted_pair(shift: int = SHIFT_PX, seed: int = 0):
    """A random-texture left image and the right image it implies at a constant disparity."""
    rng = np.random.default_rng(seed)
    h, w = SIZE
    wide = rng.integers(0, 256, (h, w + shift, 3), dtype=np.uint8)
    # smooth a little so that blocks have structure at every scale
    wide = ((wide.astype(np.float32) + np.roll(wide, 1, axis=1) + np.roll(wide, 1, axis=0)) / 3).astype(np.uint8)
    left = wide[:, :w]
    right = wide[:, shift:]      # left(x) = right(x - shift): disparity +shift everywhere
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


def stereo_sequence(left, right, n=2) -> Sequence:
    h, w = left.shape[:2]
    frames = [Frame(image=left, name=f"{i:06d}") for i in range(n)]
    rights = [Frame(image=right, name=f"{i:06d}") for i in range(n)]
    return Sequence("pair", Intrinsics(FX, FX, w / 2, h / 2, w, h), frames, right_frames=rights, baseline_m=BASELINE_M)


def test_num_disparities_cover_the_nearest_depth():
    assert num_disparities_for(KITTI_FX * 0.54, 1.5) == 272       # 259.8 px -> next multiple of 16
    assert num_disparities_for(241.5 * 0.54, 1.5) == 96           # the built-in 416x128 scenes
    assert num_disparities_for(10.0, 100.0) == 16                 # at least one block of 16
    with pytest.raises(ValueError):
        num_disparities_for(0.0, 1.5)


def test_constant_shift_is_recovered_and_padding_reaches_the_left_edge():
    left, right = shifted_pair()
    disp = sgbm_disparity(left, right, NUM_DISP)
    assert disp.shape == SIZE and disp.dtype == np.float32
    inside = disp[:, SHIFT_PX + 8:-8]                     # every pixel whose match is in the right image
    assert np.nanmedian(inside) == SHIFT_PX
    assert np.mean(np.abs(inside - SHIFT_PX) <= 0.5) > 0.95
    # without padding OpenCV leaves the first num_disparities columns empty; with it they are matched
    unpadded = sgbm_disparity(left, right, NUM_DISP, SGBMConfig(pad_left=False))
    assert np.isnan(unpadded[:, :NUM_DISP - 1]).all()
    band = disp[:, SHIFT_PX + 8:NUM_DISP]
    assert np.mean(np.abs(band - SHIFT_PX) <= 0.5) > 0.9


def test_wls_filter_runs_with_the_right_matcher_and_keeps_the_shift():
    import cv2

    assert hasattr(cv2, "ximgproc") and hasattr(cv2.ximgproc, "createDisparityWLSFilter")
    left, right = shifted_pair()
    disp = sgbm_disparity(left, right, NUM_DISP, SGBMConfig(wls=True))
    assert np.nanmedian(disp[:, SHIFT_PX + 8:-8]) == pytest.approx(SHIFT_PX, abs=0.1)
    assert np.mean(~np.isnan(disp)) >= np.mean(~np.isnan(sgbm_disparity(left, right, NUM_DISP)))


def test_method_gives_metric_depth_and_no_negative_or_infinite_values():
    left, right = shifted_pair()
    preds = OpenCVSGBM().predict(stereo_sequence(left, right), CTX)
    assert len(preds) == 2
    for p in preds:
        d = p.depth
        assert d.shape == SIZE and np.isfinite(d).all() and (d >= 0).all()
        est = d[:, SHIFT_PX + 8:-8]
        assert np.median(est) == pytest.approx(FX * BASELINE_M / SHIFT_PX, rel=1e-6)
        assert p.info["density"] == pytest.approx(np.mean(d > 0))
        assert p.info["num_disparities"] == num_disparities_for(FX * BASELINE_M, SGBMConfig().min_depth_m)


def test_method_refuses_a_sequence_without_the_right_image():
    left, right = shifted_pair()
    seq = stereo_sequence(left, right)
    from dataclasses import replace

    with pytest.raises(PluginError, match="inputs=\\{'stereo'\\}"):
        OpenCVSGBM().predict(replace(seq, right_frames=None, baseline_m=None), CTX)


def test_config_checks_and_cache_identity():
    for bad in ({"block_size": 4}, {"num_disparities": 20}, {"mode": "fast"}, {"min_depth_m": 0.0},
                {"min_disparity": -1}, {"wls_lambda": 0.0}):
        with pytest.raises(ValueError):
            OpenCVSGBM(**bad)
    assert OpenCVSGBM().config() != OpenCVSGBM(wls=True).config()
    assert OpenCVSGBM().config()["name"] == "opencv_sgbm"


def _real_frame(sample):
    root = sample / "training"
    left = read_rgb(root / "image_2" / "000046_10.png")
    right = read_rgb(root / "image_3" / "000046_10.png")
    gt = read_disparity_png(root / "disp_occ_0" / "000046_10.png")
    return left, right, gt


def _scores(disp, gt):
    d1 = MDISP.d1_image(disp, gt)
    depth = disparity_to_depth(disp, KITTI_FX, KITTI_B)
    si = MD.evaluate_depth_image(depth, disparity_to_depth(gt, KITTI_FX, KITTI_B), KITTI_PROTOCOL)
    return d1.d1, float(np.mean(depth > 0)), si.metrics["si_log"]


def test_real_kitti_2015_frame(kitti_stereo_2015_sample):
    left, right, gt = _real_frame(kitti_stereo_2015_sample)
    assert left.shape == (375, 1242, 3)
    assert num_disparities_for(KITTI_FX * KITTI_B, SGBMConfig().min_depth_m) == KITTI_NUM_DISP
    d1, density, si = _scores(sgbm_disparity(left, right, KITTI_NUM_DISP), gt)
    assert D1_ALL_PCT[0] <= d1 <= D1_ALL_PCT[1]
    assert DENSITY[0] <= density <= DENSITY[1]
    assert SI_LOG[0] <= si <= SI_LOG[1]


def test_real_kitti_2015_frame_with_wls(kitti_stereo_2015_sample):
    """The WLS filter fills nearly every pixel but, on this frame, raises D1 and the SI log RMSE
    (why it is off by default)."""
    left, right, gt = _real_frame(kitti_stereo_2015_sample)
    d1, density, si = _scores(sgbm_disparity(left, right, KITTI_NUM_DISP, SGBMConfig(wls=True)), gt)
    assert WLS_D1_ALL_PCT[0] <= d1 <= WLS_D1_ALL_PCT[1]
    assert WLS_DENSITY[0] <= density <= WLS_DENSITY[1]
    plain_d1, _, plain_si = _scores(sgbm_disparity(left, right, KITTI_NUM_DISP), gt)
    assert d1 > plain_d1 and si > plain_si
