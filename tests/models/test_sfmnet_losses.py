"""Known-answer tests of the SfM-Net loss terms and of the photometric floor with true geometry."""
from __future__ import annotations

import math

import numpy as np
import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.models.sfmnet import losses as L
from sfmbench.models.sfmnet.data import SequencePairs, StereoPairs
from sfmbench.models.sfmnet.toy_scene import toy_street

H, W = 32, 96


@pytest.fixture(scope="module")
def street():
    return toy_street(3, H, W, seed=3)


def _batch(ds, i=0):
    return {k: v.unsqueeze(0).double() for k, v in ds[i].items()}


def test_dssim_and_l1_known_values():
    x = torch.rand(2, 3, 8, 9, dtype=torch.float64)
    assert float(L.dssim(x, x).max()) < 1e-12
    err = L.photometric_error(x, x + 0.1, use_ssim=False)
    np.testing.assert_allclose(err.numpy(), 0.1, atol=1e-12)
    # a constant offset leaves structure intact: only the luminance term of SSIM reacts
    mixed = L.photometric_error(x, (x + 0.1), use_ssim=True)
    assert float(mixed.mean()) < 0.1 and float(mixed.mean()) > 0.015
    # the mix by hand: SSIM_ALPHA DSSIM + (1 - SSIM_ALPHA) L1
    by_hand = L.SSIM_ALPHA * L.dssim(x, x + 0.1).mean(1, keepdim=True) + (1 - L.SSIM_ALPHA) * 0.1
    torch.testing.assert_close(mixed, by_hand, rtol=0, atol=1e-12)


def test_smoothness_known_values():
    ramp = torch.arange(10, dtype=torch.float64).view(1, 1, 1, 10).expand(1, 1, 6, 10)
    assert float(L.smoothness_second_order(ramp)) == pytest.approx(0.0, abs=1e-12)
    assert float(L.smoothness_first_order(ramp)) == pytest.approx(1.0)
    const = torch.full((1, 1, 6, 10), 3.0, dtype=torch.float64)
    img = torch.rand(1, 3, 6, 10, dtype=torch.float64)
    assert float(L.smoothness_edge_aware(const, img)) == pytest.approx(0.0, abs=1e-12)
    # edge-aware weighting: the same disparity step costs less across a strong image edge
    disp = torch.ones(1, 1, 6, 10, dtype=torch.float64)
    disp[..., 5:] = 2.0
    flat = torch.zeros(1, 3, 6, 10, dtype=torch.float64)
    edge = flat.clone()
    edge[..., 5:] = 1.0
    assert float(L.smoothness_edge_aware(disp, edge)) < float(L.smoothness_edge_aware(disp, flat))
    # by hand: mean-normalised disparity 2/3 | 4/3 (mean 1.5), one step of 2/3 in each of the 6 rows
    # among the 6 x 9 differences along x, none along y; the image's step 1 across it weighs it by
    # exp(-1) (up to the EPS of the normalisation); without the edge, by 1
    expected = (2.0 / 3.0) * 6 / (6 * 9)
    assert float(L.smoothness_edge_aware(disp, edge)) == pytest.approx(expected * math.exp(-1.0), rel=1e-6)  # EPS
    assert float(L.smoothness_edge_aware(disp, flat)) == pytest.approx(expected, rel=1e-6)


def test_supervision_terms_known_values():
    gt = torch.full((1, 1, 4, 4), 2.0, dtype=torch.float64)
    gt[0, 0, 0, 0] = 0.0  # invalid
    gt[0, 0, 0, 1] = float("nan")  # invalid
    pred = torch.full_like(gt, 4.0)
    assert float(L.depth_supervision(pred, gt, log=True)) == pytest.approx(math.log(2.0))
    assert float(L.depth_supervision(pred, gt, log=False)) == pytest.approx(2.0)
    eye = torch.eye(4, dtype=torch.float64).unsqueeze(0)
    shifted = eye.clone()
    shifted[0, 0, 3] = 0.3
    assert float(L.egomotion_supervision(shifted, eye)) == pytest.approx(0.3, abs=1e-3)
    two = torch.cat([shifted, eye])
    assert float(L.egomotion_supervision(two, torch.cat([eye, eye]), torch.tensor([0.0, 1.0]))) < 1e-3


def _photometric(batch, depth, known=None, cam=None, cfg=None):
    from sfmbench.models.sfmnet.config import make_config

    cfg = cfg or make_config("cpu_small", "stereo", height=H, width=W)
    geo = L.pair_geometry(depth, batch["image_t1"], batch["intr_n"], cfg, cam, known)
    return float(L.masked_mean((batch["image_t"] - geo.warped).abs().mean(1, keepdim=True), geo.valid)), geo


def test_stereo_photometric_floor_with_true_depth(street):
    batch = _batch(StereoPairs([street], H, W))
    true, _ = _photometric(batch, batch["depth_t"], known=batch["cam1_from_cam0"])
    const, _ = _photometric(batch, torch.full_like(batch["depth_t"], 10.0), known=batch["cam1_from_cam0"])
    near, _ = _photometric(batch, batch["depth_t"] * 0.5, known=batch["cam1_from_cam0"])
    assert true < 0.02, true   # the floor: resampling noise of the anti-aliased renders
    assert true < 0.35 * const and true < 0.5 * near, (true, const, near)


def test_sequence_photometric_floor_with_true_motion_and_fb_consistency(street):
    from sfmbench.models.sfmnet.config import make_config

    ds = SequencePairs([street], H, W)
    batch = _batch(ds)
    cam = _camera_motion(batch["cam1_from_cam0"])
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W)
    true, geo = _photometric(batch, batch["depth_t"], cam=cam, cfg=cfg)
    # forward motion: a depth off by a factor of two in either direction doubles the error at least
    wrong = min(_photometric(batch, batch["depth_t"] * f, cam=cam, cfg=cfg)[0] for f in (0.5, 2.0))
    assert true < 0.02 and true < 0.5 * wrong, (true, wrong)
    depth_t1 = _batch(ds, 1)["depth_t"]
    fb = float(L.fb_depth_consistency(batch["depth_t"], geo.w_z, depth_t1, geo.coords, geo.valid))
    fb_wrong = float(L.fb_depth_consistency(batch["depth_t"], geo.w_z * 0, depth_t1, geo.coords, geo.valid))
    assert fb < 0.25 and fb < 0.5 * fb_wrong, (fb, fb_wrong)


def test_auto_mask_and_multiscale_total_is_finite(street):
    from sfmbench.models.sfmnet.config import make_config

    cfg = make_config("cpu_small", "stereo", height=H, width=W, auto_mask=True,
                      weights={"smooth_depth2": 0.1, "depth_sup": 1.0})
    batch = {k: v.unsqueeze(0) for k, v in StereoPairs([street], H, W)[0].items()}
    depths = [torch.full((1, 1, H // 2**s, W // 2**s), 8.0, requires_grad=True) for s in range(cfg.scales)]
    total, terms, _ = L.sfmnet_losses(cfg, batch, depths, None)
    assert set(terms) == {"photometric", "smooth_disp_edge", "smooth_depth2", "depth_sup"}
    total.backward()
    assert all(torch.isfinite(d.grad).all() for d in depths)


def test_flip_augmentation_keeps_geometry_consistent(street):
    """A mirrored pair with mirrored ground truth still warps to the photometric floor."""
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.data import augment_pair

    flipped = helpers.flipping_seed()
    seq_ds, st_ds = SequencePairs([street], H, W), StereoPairs([street], H, W)
    s = augment_pair(seq_ds[0], False, torch.Generator().manual_seed(flipped))
    batch = {k: v.unsqueeze(0).double() for k, v in s.items()}
    cam = _camera_motion(batch["cam1_from_cam0"])
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W)
    true, _ = _photometric(batch, batch["depth_t"], cam=cam, cfg=cfg)
    assert true < 0.03, true
    # stereo: the mirrored right image is the target; its depth is the right camera's (from the toy renderer)
    st = augment_pair(st_ds[0], True, torch.Generator().manual_seed(flipped))
    assert torch.equal(st["depth_t"], torch.zeros_like(st["depth_t"]))
    np.testing.assert_allclose(st["intr_n"][0].item(), (W - 1) / W - st_ds[0]["intr_n"][0].item(), atol=1e-7)


def test_stereo_term_of_sequence_pairs_reaches_the_floor_with_true_depth(street):
    """Sequence pairs built with_right carry the right frame and the rig; the photometric_stereo
    term is at the resampling floor for the true depth, well above it for a wrong one, and it
    stays consistent under the flip augmentation (the mirrored partner sits at -baseline)."""
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.data import augment_pair

    ds = SequencePairs([street], H, W, with_right=True)
    assert set(ds[0]) >= {"image_r", "right_from_left", "stereo_valid"} and float(ds[0]["stereo_valid"]) == 1.0
    np.testing.assert_allclose(ds[0]["right_from_left"].numpy(), street.right_from_left, atol=1e-7)
    assert "image_r" not in SequencePairs([street], H, W)[0]  # the plain dataset is unchanged
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W, multi_scale=False, ssim=False,
                      min_reprojection=False, weights={"photometric_stereo": 1.0, "smooth_disp_edge": 0.0})
    flipped = helpers.flipping_seed()
    for sample in (ds[0], augment_pair(ds[0], False, torch.Generator().manual_seed(flipped))):
        batch = {k: v.unsqueeze(0).double() for k, v in sample.items()}
        motion = _zero_motion(batch)
        terms = {f: L.sfmnet_losses(cfg, batch, [batch["depth_t"] * f], motion)[1]["photometric_stereo"]
                 for f in (1.0, 0.5, 2.0)}
        assert terms[1.0] < 0.02 and terms[1.0] < 0.5 * min(terms[0.5], terms[2.0]), terms
    # pairs without a right partner do not count (the mean over no pixel is 0)
    batch = {k: v.unsqueeze(0).double() for k, v in ds[0].items()} | {"stereo_valid": torch.zeros(1, dtype=torch.float64)}
    assert L.sfmnet_losses(cfg, batch, [batch["depth_t"] * 2.0], _zero_motion(batch))[1]["photometric_stereo"] == 0.0
    plain = {k: v.unsqueeze(0).double() for k, v in SequencePairs([street], H, W)[0].items()}
    with pytest.raises(ValueError, match="image_r"):
        L.sfmnet_losses(cfg, plain, [plain["depth_t"]], _zero_motion(plain))


def _zero_motion(batch):
    """A MotionOutput (no masks, float64, batch 1) that does not move the camera."""
    return _camera_motion(torch.eye(4, dtype=torch.float64)[None])


def test_stereo_term_needs_right_frames(street):
    import dataclasses

    from sfmbench.errors import DatasetError
    from sfmbench.models.sfmnet.data import make_dataset

    mono = dataclasses.replace(street, right_frames=None)
    ds = make_dataset("seq_nomasks", [street, mono], H, W, with_right=True)
    valid = [float(s["stereo_valid"]) for s in ds.samples]
    assert valid.count(1.0) == valid.count(0.0) == len(valid) // 2
    with pytest.raises(DatasetError, match="right_frames"):
        make_dataset("seq_nomasks", [mono], H, W, with_right=True)


def test_min_reprojection_error_known_values_and_gradient():
    a = torch.tensor([[[[0.1, 0.5, 0.3, 0.2]]]], dtype=torch.float64, requires_grad=True)
    b = torch.tensor([[[[0.4, 0.2, 0.1, 0.9]]]], dtype=torch.float64, requires_grad=True)
    va = torch.tensor([[[[1.0, 1.0, 0.0, 0.0]]]], dtype=torch.float64)
    vb = torch.tensor([[[[1.0, 1.0, 1.0, 0.0]]]], dtype=torch.float64)
    err, valid = L.min_reprojection_error([a, b], [va, vb])
    # pixel 0: min(0.1, 0.4); 1: min(0.5, 0.2); 2: only b valid; 3: neither (0, not counted)
    np.testing.assert_allclose(err.detach().numpy().ravel(), [0.1, 0.2, 0.1, 0.0])
    np.testing.assert_array_equal(valid.numpy().ravel(), [1.0, 1.0, 1.0, 0.0])
    err.sum().backward()
    np.testing.assert_array_equal(a.grad.numpy().ravel(), [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(b.grad.numpy().ravel(), [0.0, 1.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="validity"):
        L.min_reprojection_error([a, b], [va])


def _camera_motion(cam1_from_cam0):
    """A MotionOutput (no masks) carrying a given (B, 4, 4) camera motion."""
    return helpers.camera_motion(cam1_from_cam0, H, W)


def test_min_reprojection_with_true_geometry_reaches_the_floor_and_needs_the_previous_frame(street):
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.data import relative_pose

    ds = SequencePairs([street], H, W, with_prev=True)
    assert [float(s["prev_valid"]) for s in ds.samples] == [0.0, 1.0]   # pairs (0, 1) and (1, 2)
    batch = _batch(ds, 1)
    np.testing.assert_array_equal(ds.samples[1]["image_tm1"], ds.samples[0]["image_t"])
    prev_motion = torch.from_numpy(relative_pose(street.frames[0], street.frames[1]))[None]  # cam1_from_cam0 of (0, 1)
    plain = make_config("cpu_small", "seq_nomasks", height=H, width=W, multi_scale=False, augment=False, ssim=False,
                        min_reprojection=False, auto_mask=False,
                        weights={"smooth_disp_edge": 0.0})
    both = make_config("cpu_small", "seq_nomasks", height=H, width=W, multi_scale=False, augment=False, ssim=False,
                       weights={"smooth_disp_edge": 0.0}, min_reprojection=True, auto_mask=False)
    depth = [batch["depth_t"]]
    cam = _camera_motion(batch["cam1_from_cam0"])
    one = L.sfmnet_losses(plain, batch, depth, cam)[1]["photometric"]
    two = L.sfmnet_losses(both, batch, depth, cam, motion_prev=_camera_motion(prev_motion))[1]["photometric"]
    assert two <= one + 1e-12 and two < 0.02, (one, two)
    # the true previous motion beats a wrong one (standing still)
    still = L.sfmnet_losses(both, batch, depth, cam, motion_prev=_zero_motion(batch))[1]["photometric"]
    assert two < still, (two, still)
    # no predecessor: the t+1 source alone
    first = _batch(ds, 0)
    cam0 = _camera_motion(first["cam1_from_cam0"])
    assert L.sfmnet_losses(both, first, [first["depth_t"]], cam0, motion_prev=_zero_motion(first))[1]["photometric"] == \
        pytest.approx(L.sfmnet_losses(plain, first, [first["depth_t"]], cam0)[1]["photometric"], rel=1e-12)
    with pytest.raises(ValueError, match="image_tm1"):
        L.sfmnet_losses(both, _batch(SequencePairs([street], H, W), 1), depth, cam, motion_prev=None)


def test_auto_mask_drops_the_pixels_that_standing_still_explains_better(street):
    """A region pasted from frame t into the sources moves with the camera (the lead car of the
    street scenes): the true camera motion cannot explain it, the unwarped source explains it
    exactly, so auto-masking drops it and the term falls back to the floor of the rest."""
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.data import relative_pose

    ds = SequencePairs([street], H, W, with_prev=True)
    batch = _batch(ds, 1)
    cam = _camera_motion(batch["cam1_from_cam0"])
    prev = _camera_motion(torch.from_numpy(relative_pose(street.frames[0], street.frames[1]))[None])
    opts = dict(height=H, width=W, multi_scale=False, augment=False, ssim=False, weights={"smooth_disp_edge": 0.0})
    plain = make_config("cpu_small", "seq_nomasks", min_reprojection=False, auto_mask=False, **opts)
    masked = make_config("cpu_small", "seq_nomasks", min_reprojection=False, auto_mask=True, **opts)
    depth = [batch["depth_t"]]
    floor = L.sfmnet_losses(plain, batch, depth, cam)[1]["photometric"]
    assert L.sfmnet_losses(masked, batch, depth, cam)[1]["photometric"] <= floor + 1e-12
    co_moving = dict(batch)
    co_moving["image_t1"] = batch["image_t1"].clone()
    co_moving["image_t1"][..., : W // 3] = batch["image_t"][..., : W // 3]
    hurt = L.sfmnet_losses(plain, co_moving, depth, cam)[1]["photometric"]
    kept = L.sfmnet_losses(masked, co_moving, depth, cam)[1]["photometric"]
    assert hurt > 2 * floor and kept < 0.02 and kept < 0.5 * hurt, (floor, hurt, kept)
    # the call's switch (the training loop's schedule) overrides the configuration both ways
    assert L.sfmnet_losses(masked, co_moving, depth, cam, auto_mask=False)[1]["photometric"] == hurt
    assert L.sfmnet_losses(plain, co_moving, depth, cam, auto_mask=True)[1]["photometric"] == kept
    # both neighbours equal to frame t (a camera standing still): every pixel's identity error
    # is 0, none survives, and the term is 0 (the empty-mask mean), with min_reprojection too
    still = {**batch, "image_t1": batch["image_t"], "image_tm1": batch["image_t"]}
    for cfg, extra in ((masked, {}), (make_config("cpu_small", "seq_nomasks", auto_mask=True, **opts), {"motion_prev": prev})):
        assert L.sfmnet_losses(cfg, still, depth, cam, **extra)[1]["photometric"] == 0.0
        assert L.sfmnet_losses(plain, still, depth, cam)[1]["photometric"] > 0.02


def test_min_reprojection_needs_three_consecutive_frames_and_a_sequence_variant(street):
    import dataclasses

    from sfmbench.errors import DatasetError
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.data import make_dataset

    two = dataclasses.replace(street, frames=street.frames[:2], right_frames=street.right_frames[:2])
    with pytest.raises(DatasetError, match="predecessor"):
        make_dataset("seq_nomasks", [two], H, W, with_prev=True)
    with pytest.raises(ValueError, match="min_reprojection"):
        make_config("cpu_small", "stereo", min_reprojection=True)


def test_sfmnet_runs_the_previous_pair_in_time_order():
    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.networks import SfMNet

    torch.manual_seed(0)
    images = [torch.rand(2, 3, H, W) for _ in range(3)]  # t-1, t, t+1
    intr = G.normalized_intrinsics_tensor(None, 2)
    net = SfMNet(make_config("cpu_small", "seq_masks", height=H, width=W)).eval()
    with torch.no_grad():
        prev = net(images[1], images[2], intr, 0, False, images[0])[3]
        direct = net.motion(torch.cat([images[0], images[1]], dim=1), intr, 0)
    torch.testing.assert_close(prev.masks, direct.masks)
    torch.testing.assert_close(prev.cam_rot, direct.cam_rot)


def test_pixels_whose_warp_leaves_the_source_do_not_count(street):
    """A pixel is valid where its moved point projects inside the source (with the border
    tolerance) and lies in front of the camera; its warped value is the border-padded sample."""
    from sfmbench.models.sfmnet.config import make_config

    batch = _batch(StereoPairs([street], H, W))
    near = torch.full_like(batch["depth_t"], 1.0)   # 1 m: the disparity of many pixels leaves the image
    cfg = make_config("cpu_small", "stereo", height=H, width=W)
    geo = L.pair_geometry(near, batch["image_t1"], batch["intr_n"], cfg, None, batch["cam1_from_cam0"])
    x, y = geo.coords[:, 0], geo.coords[:, 1]
    tol = 1e-4   # geometry.VALID_BORDER_TOLERANCE_PX
    outside = ((x < -tol) | (x > W - 1 + tol) | (y < -tol) | (y > H - 1 + tol)).unsqueeze(1).to(geo.valid.dtype)
    assert 0.05 < float(outside.mean()) < 0.95
    np.testing.assert_array_equal(geo.valid.numpy(), 1.0 - outside.numpy())
    # a point behind the camera is invalid even where it would project inside
    behind = torch.eye(4, dtype=torch.float64)[None].clone()
    behind[0, 2, 3] = -5.0   # moves every point 5 m towards the camera: the 1 m plane ends up behind it
    geo_b = L.pair_geometry(near, batch["image_t1"], batch["intr_n"], cfg, None, behind)
    assert float(geo_b.valid.max()) == 0.0


def test_identity_error_is_the_unwarped_error_and_its_minimum_with_frame_tm1(street):
    from sfmbench.models.sfmnet.config import make_config

    batch = _batch(SequencePairs([street], H, W))
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W)
    img_t, img_t1 = batch["image_t"], batch["image_t1"]
    one = L.photometric_error(img_t, img_t1, cfg.ssim)
    prev = torch.flip(img_t1, dims=[-1])
    both = torch.minimum(one, L.photometric_error(img_t, prev, cfg.ssim))
    torch.testing.assert_close(L.identity_error(img_t, img_t1, cfg), one, rtol=0, atol=0)
    torch.testing.assert_close(L.identity_error(img_t, img_t1, cfg, prev, torch.ones(1, 1, 1, 1)), both, rtol=0, atol=0)
    torch.testing.assert_close(L.identity_error(img_t, img_t1, cfg, prev, torch.zeros(1, 1, 1, 1)), one, rtol=0, atol=0)
    assert bool((both < one).any())  # frame t-1 does change it somewhere


def test_true_depth_and_true_motion_minimise_the_loss_on_the_built_in_streets(tmp_path):
    """The built-in recordings' poses, depth and images agree: with the ground-truth camera motion
    as the motion, the true depth scores lower than the same depth scaled by 0.9 or 1.1."""
    synth = pytest.importorskip("sfmbench.data.synth")
    from sfmbench.data import load_dataset
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.data import make_dataset

    root = synth.write_all(tmp_path / "data", preset="tiny", seed=0, formats=["kitti_raw"])["kitti_raw"]
    seqs = load_dataset("kitti_raw", root, split="train", with_next=True)
    cfg = make_config("cpu_small", "seq_nomasks", multi_scale=False, auto_mask=False, min_reprojection=False,
                      normalize_disparity=False, weights={"smooth_disp_edge": 0.0})
    ds = make_dataset("seq_nomasks", seqs, cfg.height, cfg.width)
    batch = torch.utils.data.default_collate([ds[i] for i in range(len(ds))])
    assert bool((batch["cam_valid"] > 0).all())
    gt = batch["depth_t"]
    assert float((gt > 0).float().mean()) > 0.8
    depth = torch.where(gt > 0, gt, torch.full_like(gt, 80.0))  # holes (sky) far away
    true = helpers.camera_motion(batch["cam1_from_cam0"], cfg.height, cfg.width)
    photo = {s: L.sfmnet_losses(cfg, batch, [depth * s], true)[1]["photometric"] for s in (0.9, 1.0, 1.1)}
    assert photo[1.0] < 0.95 * min(photo[0.9], photo[1.1]), photo
