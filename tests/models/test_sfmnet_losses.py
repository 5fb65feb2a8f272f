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
    err = L.photometric_error(x, x + 0.1, use_ssim=False, alpha=0.85)
    np.testing.assert_allclose(err.numpy(), 0.1, atol=1e-12)
    # a constant offset leaves structure intact: only the luminance term of SSIM reacts
    mixed = L.photometric_error(x, (x + 0.1), use_ssim=True, alpha=0.85)
    assert float(mixed.mean()) < 0.1 and float(mixed.mean()) > 0.015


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
    # exp(-gamma) (up to the EPS of the normalisation)
    for gamma in (0.0, 1.0, 10.0):
        expected = (2.0 / 3.0) * math.exp(-gamma) * 6 / (6 * 9)
        assert float(L.smoothness_edge_aware(disp, edge, gamma)) == pytest.approx(expected, rel=1e-6)  # EPS
    assert float(L.smoothness_edge_aware(disp, edge)) == float(L.smoothness_edge_aware(disp, edge, 1.0))
    with pytest.raises(ValueError, match="gamma"):
        L.smoothness_edge_aware(disp, edge, -1.0)


def test_second_order_edge_aware_smoothness_known_values():
    flat = torch.zeros(1, 3, 5, 8, dtype=torch.float64)
    # a disparity ramp (a plane seen at an angle) is free; first-order smoothness is not
    ramp = (1.0 + torch.arange(8, dtype=torch.float64)).view(1, 1, 1, 8).expand(1, 1, 5, 8).contiguous()
    assert float(L.smoothness_edge_aware_second_order(ramp, flat)) == pytest.approx(0.0, abs=1e-12)
    assert float(L.smoothness_edge_aware(ramp, flat)) > 0.0
    # a kink: mean-normalised d = (1,1,1,1,2,3,4,5) / 2.25 has one |d_xx| = 1 / 2.25 among the
    # 6 x 5 second differences along x, none along y
    kink = torch.tensor([1, 1, 1, 1, 2, 3, 4, 5], dtype=torch.float64).view(1, 1, 1, 8).expand(1, 1, 5, 8).contiguous()
    expected = (1.0 / 2.25) * 5 / (6 * 5)
    assert float(L.smoothness_edge_aware_second_order(kink, flat)) == pytest.approx(expected, rel=1e-6)  # EPS in the mean
    # an image edge at the kink lowers its cost by exp(-|central difference|)
    edge = flat.clone()
    edge[..., 4:] = 0.5
    assert float(L.smoothness_edge_aware_second_order(kink, edge)) == pytest.approx(expected * math.exp(-0.5), rel=1e-6)


def test_supervision_terms_known_values():
    gt = torch.full((1, 1, 4, 4), 2.0, dtype=torch.float64)
    gt[0, 0, 0, 0] = 0.0  # invalid
    gt[0, 0, 0, 1] = float("nan")  # invalid
    pred = torch.full_like(gt, 4.0)
    assert float(L.depth_supervision(pred, gt, log=True)) == pytest.approx(math.log(2.0))
    assert float(L.depth_supervision(pred, gt, log=False)) == pytest.approx(2.0)
    flow_gt = torch.zeros(1, 2, 3, 3, dtype=torch.float64)
    flow_gt[0, :, 0, 0] = float("nan")
    flow_pred = torch.ones_like(flow_gt)
    flow_pred[0, :, 0, 0] = 100.0
    assert float(L.flow_supervision(flow_pred, flow_gt)) == pytest.approx(2.0)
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


def test_mask_sparsity_is_the_mean_mask(street):
    from sfmbench.models.sfmnet.config import make_config

    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, multi_scale=False, min_reprojection=False,
                      weights={"mask_sparsity": 0.5, "smooth_mask": 0.0, "smooth_disp_edge": 0.0})
    batch = {k: v.unsqueeze(0).double() for k, v in SequencePairs([street], H, W)[0].items()}
    motion = _zero_motion(batch)
    masks = torch.zeros(1, 3, H, W, dtype=torch.float64)
    masks[:, 0, :, : W // 4] = 1.0          # a quarter of the image in mask 0
    masks[:, 2] = 0.5                        # mask 2 at one half everywhere
    z = torch.zeros(1, 3, 3, dtype=torch.float64)
    motion = type(motion)(**{**motion.__dict__, "masks": masks.requires_grad_(), "obj_rot": torch.eye(3, dtype=torch.float64).expand(1, 3, 3, 3),
                             "obj_trans": z, "obj_pivot": z, "obj_sines": z})
    total, terms, _ = L.sfmnet_losses(cfg, batch, [batch["depth_t"]], motion)
    assert terms["mask_sparsity"] == pytest.approx((0.25 + 0.0 + 0.5) / 3, abs=1e-12)
    total.backward()
    # zero object motions: masks change no pixel, so the gradient is the sparsity term's alone
    np.testing.assert_allclose(masks.grad.numpy(), 0.5 / masks.numel(), rtol=1e-9)
    nomasks = make_config("cpu_small", "seq_nomasks", height=H, width=W, multi_scale=False, min_reprojection=False,
                          weights={"mask_sparsity": 0.5})
    assert "mask_sparsity" not in L.sfmnet_losses(nomasks, batch, [batch["depth_t"]], _zero_motion(batch))[1]


def test_object_motion_regularisers_known_values():
    n = 20
    one = torch.zeros(1, 1, 4, 5, dtype=torch.float64)
    one[0, 0, 1, 2] = 3.0
    m = 3.0 / n  # the channel's mean magnitude
    assert float(L.sqrt_sparsity(one)) == pytest.approx(2 * m * ((n - 1) + math.sqrt(1 + n)) / n, rel=1e-6)
    assert float(L.sqrt_sparsity(torch.zeros(1, 2, 4, 5))) == 0.0
    uniform = torch.full((1, 1, 4, 5), m, dtype=torch.float64)
    assert float(L.sqrt_sparsity(uniform)) == pytest.approx(2 * m * math.sqrt(2), rel=1e-6)
    # the same mean on one pixel costs less than spread evenly
    assert float(L.sqrt_sparsity(one)) < float(L.sqrt_sparsity(uniform))
    # a step of height 1 between columns 1 and 2 of a 2 x 3 field: one of the 1 x 2 differences
    step = torch.tensor([[[[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]]], dtype=torch.float64)
    assert float(L.smoothness_l2_gradient(step)) == pytest.approx(0.5, abs=1e-6)  # EPS inside the root
    # the L2 norm over channels: differences 3 and 4 give 5
    two = torch.zeros(1, 2, 2, 2, dtype=torch.float64)
    two[0, 0, 0, 1], two[0, 1, 1, 0] = 3.0, 4.0
    assert float(L.smoothness_l2_gradient(two)) == pytest.approx(5.0, abs=1e-6)
    assert float(L.smoothness_l2_gradient(torch.ones(1, 3, 4, 4))) == pytest.approx(0.0, abs=1e-6)


def test_object_motion_regularisers_take_the_displacement_in_camera_translations(street):
    from sfmbench.models.sfmnet.config import make_config

    w = {"object_motion_sparsity": 0.3, "object_motion_smooth": 0.2, "smooth_mask": 0.0, "smooth_disp_edge": 0.0}
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, multi_scale=False, min_reprojection=False,
                      object_motion_head="dense_translation", weights=w)
    batch = _batch(SequencePairs([street], H, W))
    cam = torch.eye(4, dtype=torch.float64)[None].clone()
    cam[0, 2, 3] = -2.0  # the camera drives 2 m forward
    still = helpers.camera_motion(cam, H, W, k=3)
    total0, terms0, _ = L.sfmnet_losses(cfg, batch, [batch["depth_t"]], still)
    assert terms0["object_motion_sparsity"] == 0.0 and terms0["object_motion_smooth"] == pytest.approx(0.0, abs=1e-6)
    # object 0 (full mask) moves a block of pixels 1 m to the right: the field is 0.5 there
    field = torch.zeros(1, 3, 3, H, W, dtype=torch.float64)
    field[:, 0, 0, 4:12, 10:30] = 1.0
    masks = torch.zeros(1, 3, H, W, dtype=torch.float64)
    masks[:, 0] = 1.0
    moving = type(still)(**{**still.__dict__, "masks": masks, "obj_trans": field})
    _, terms, geo = L.sfmnet_losses(cfg, batch, [batch["depth_t"]], moving)
    expected = field[:, 0] / 2.0
    torch.testing.assert_close(geo.object_displacement, field[:, 0], rtol=0, atol=1e-12)
    assert terms["object_motion_sparsity"] == pytest.approx(float(L.sqrt_sparsity(expected)), rel=1e-9)
    assert terms["object_motion_smooth"] == pytest.approx(float(L.smoothness_l2_gradient(expected)), rel=1e-9)
    assert terms["object_motion_sparsity"] > 0 and terms["object_motion_smooth"] > 0
    # variants without object motions refuse the weights
    with pytest.raises(ValueError, match="seq_masks"):
        make_config("cpu_small", "seq_nomasks", weights={"object_motion_sparsity": 0.1})


def test_object_translation_l1_is_in_camera_translations(street):
    from sfmbench.models.sfmnet.config import make_config

    w = {"object_translation_l1": 0.4, "smooth_mask": 0.0, "smooth_disp_edge": 0.0}
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, multi_scale=False, min_reprojection=False, weights=w)
    batch = _batch(SequencePairs([street], H, W))
    cam = torch.eye(4, dtype=torch.float64)[None].clone()
    cam[0, 2, 3] = -2.0  # the camera drives 2 m forward
    still = helpers.camera_motion(cam, H, W, k=3)
    assert L.sfmnet_losses(cfg, batch, [batch["depth_t"]], still)[1]["object_translation_l1"] == 0.0
    # L1 norms 1, 3 and 0 m: mean 4/3 m, in units of the 2 m camera translation 2/3
    trans = torch.tensor([[[1.0, 0.0, 0.0], [0.0, -2.0, 1.0], [0.0, 0.0, 0.0]]], dtype=torch.float64, requires_grad=True)
    moving = type(still)(**{**still.__dict__, "obj_trans": trans})
    total, terms, _ = L.sfmnet_losses(cfg, batch, [batch["depth_t"]], moving)
    assert terms["object_translation_l1"] == pytest.approx(2.0 / 3.0, rel=1e-12)
    # masks of zeros: the photometric term does not see the object motions, so the gradient is
    # the term's own: weight x sign / (K x |t_cam|)
    (grad,) = torch.autograd.grad(total, trans)
    np.testing.assert_allclose(grad.numpy(), 0.4 * np.sign(trans.detach().numpy()) / (3 * 2.0), atol=1e-12)
    # a translation per pixel: the mean over the pixels too
    field = torch.zeros(1, 3, 3, H, W, dtype=torch.float64)
    field[:, 0, 0, :, : W // 4] = 4.0   # 4 m on a quarter of the pixels of object 0: 1 m on average
    dense = make_config("cpu_small", "seq_masks", height=H, width=W, multi_scale=False, min_reprojection=False,
                        object_motion_head="dense_translation", weights=w)
    terms = L.sfmnet_losses(dense, batch, [batch["depth_t"]], type(still)(**{**still.__dict__, "obj_trans": field}))[1]
    assert terms["object_translation_l1"] == pytest.approx(1.0 / 3.0 / 2.0, rel=1e-12)
    with pytest.raises(ValueError, match="seq_masks"):
        make_config("cpu_small", "seq_nomasks", weights={"object_translation_l1": 0.1})


def test_object_motions_relative_to_the_camera(street):
    """object_motion_frame="camera": a mask with the zero object motion holds its pixels still
    whatever the depth; in general the result equals the scene frame's with C^-1 M_k."""
    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet.config import make_config

    cam_cfg = make_config("cpu_small", "seq_masks", height=H, width=W, object_motion_frame="camera")
    scene_cfg = make_config("cpu_small", "seq_masks", height=H, width=W)
    batch = _batch(SequencePairs([street], H, W))
    depth, source, intr = batch["depth_t"].clone().requires_grad_(), batch["image_t1"], batch["intr_n"]
    cam = torch.eye(4, dtype=torch.float64)[None].clone()
    cam[0, :3, :3] = G.euler_sines_to_rotmat(torch.tensor([[0.02, -0.05, 0.01]], dtype=torch.float64))
    cam[0, :3, 3] = torch.tensor([0.1, -0.05, -0.8], dtype=torch.float64)
    still = helpers.camera_motion(cam, H, W, k=2)
    # no mask: the camera-only flow, as in the scene frame and in seq_nomasks
    nomasks = make_config("cpu_small", "seq_nomasks", height=H, width=W)
    camera_only = L.pair_geometry(depth, source, intr, nomasks, helpers.camera_motion(cam, H, W))
    geo = L.pair_geometry(depth, source, intr, cam_cfg, still)
    torch.testing.assert_close(geo.flow, camera_only.flow, rtol=0, atol=1e-12)
    assert float(geo.object_displacement.detach().abs().max()) < 1e-12
    # a full mask with the zero object motion: no flow, the identity warp, no depth gradient
    masks = torch.zeros(1, 2, H, W, dtype=torch.float64)
    masks[:, 0] = 1.0
    riding = type(still)(**{**still.__dict__, "masks": masks})
    geo = L.pair_geometry(depth, source, intr, cam_cfg, riding)
    assert float(geo.flow.detach().abs().max()) < 1e-9
    torch.testing.assert_close(geo.warped, source, rtol=0, atol=1e-9)
    (grad,) = torch.autograd.grad(geo.warped.sum() + geo.flow.sum(), depth)
    assert float(grad.abs().max()) < 1e-9
    # X' - X of that pixel: C^-1 (X) - X, the camera motion undone
    pts = G.backproject(depth.detach(), intr)
    undone = G.transform_points(G.invert_motion(cam), pts) - pts
    torch.testing.assert_close(geo.object_displacement.detach(), undone, rtol=0, atol=1e-9)
    # random masks and object motions: the scene frame with the object motions C^-1 M_k
    gen = torch.Generator().manual_seed(0)
    masks = torch.rand(1, 2, H, W, dtype=torch.float64, generator=gen)
    rot_k = G.euler_sines_to_rotmat(torch.rand(1, 2, 3, dtype=torch.float64, generator=gen) * 0.2)
    t_k = torch.randn(1, 2, 3, dtype=torch.float64, generator=gen)
    p_k = torch.randn(1, 2, 3, dtype=torch.float64, generator=gen) + torch.tensor([0.0, 0.0, 8.0], dtype=torch.float64)
    r_c, t_c = cam[:, None, :3, :3], cam[:, None, :3, 3]
    r_ct = r_c.transpose(-1, -2)
    scene_rot = r_ct @ rot_k
    scene_t = (r_ct @ (p_k + t_k - t_c).unsqueeze(-1)).squeeze(-1) - p_k
    moving = type(still)(**{**still.__dict__, "masks": masks, "obj_rot": rot_k, "obj_trans": t_k, "obj_pivot": p_k})
    as_scene = type(still)(**{**moving.__dict__, "obj_rot": scene_rot, "obj_trans": scene_t})
    geo_c = L.pair_geometry(depth.detach(), source, intr, cam_cfg, moving)
    geo_s = L.pair_geometry(depth.detach(), source, intr, scene_cfg, as_scene)
    torch.testing.assert_close(geo_c.flow, geo_s.flow, rtol=0, atol=1e-9)
    torch.testing.assert_close(geo_c.object_displacement, geo_s.object_displacement, rtol=0, atol=1e-9)
    # the true camera motion in the loss (camera_motion_gt) takes the same path
    no_camera = type(still)(**{**moving.__dict__, "cam_rot": torch.eye(3, dtype=torch.float64)[None],
                               "cam_trans": torch.zeros(1, 3, dtype=torch.float64)})
    geo_gt = L.pair_geometry(depth.detach(), source, intr, cam_cfg, no_camera, camera_cam1_from_cam0=cam)
    torch.testing.assert_close(geo_gt.flow, geo_c.flow, rtol=0, atol=1e-9)
    torch.testing.assert_close(geo_gt.object_displacement, geo_c.object_displacement, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="seq_masks"):
        make_config("cpu_small", "seq_nomasks", object_motion_frame="camera")
    with pytest.raises(ValueError, match="object_motion_frame"):
        make_config("cpu_small", "seq_masks", object_motion_frame="world")


def test_out_of_view_pixels_count_unless_masked(street):
    """mask_out_of_view=True drops the pixels whose warp leaves the source; False keeps every
    pixel in front of the camera with its border-padded sample (monodepth2)."""
    from sfmbench.models.sfmnet.config import make_config

    batch = _batch(StereoPairs([street], H, W))
    near = torch.full_like(batch["depth_t"], 1.0)   # 1 m: disparity of many pixels leaves the image
    masked = make_config("cpu_small", "stereo", height=H, width=W)
    kept = make_config("cpu_small", "stereo", height=H, width=W, mask_out_of_view=False)
    geo_m = L.pair_geometry(near, batch["image_t1"], batch["intr_n"], masked, None, batch["cam1_from_cam0"])
    geo_k = L.pair_geometry(near, batch["image_t1"], batch["intr_n"], kept, None, batch["cam1_from_cam0"])
    x, y = geo_m.coords[:, 0], geo_m.coords[:, 1]
    tol = 1e-4   # geometry.VALID_BORDER_TOLERANCE_PX
    outside = ((x < -tol) | (x > W - 1 + tol) | (y < -tol) | (y > H - 1 + tol)).unsqueeze(1).to(geo_m.valid.dtype)
    assert 0.05 < float(outside.mean()) < 0.95
    np.testing.assert_array_equal(geo_m.valid.numpy(), 1.0 - outside.numpy())
    np.testing.assert_array_equal(geo_k.valid.numpy(), 1.0)   # every point stays in front
    np.testing.assert_array_equal(geo_k.warped.numpy(), geo_m.warped.numpy())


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
    # a margin drops the pixels the warp explains only a little better than standing still:
    # 100 % keeps none, a margin below the pixels' least relative gain keeps all of them
    import dataclasses

    ident = L.photometric_error(batch["image_t"], batch["image_t1"], False, masked.ssim_alpha)
    warped = L.pair_geometry(batch["depth_t"], batch["image_t1"], batch["intr_n"], masked, cam)
    err = L.photometric_error(batch["image_t"], warped.warped, False, masked.ssim_alpha)
    gain = 1 - err / ident.clamp_min(1e-12)
    counted = (warped.valid > 0) & (err < ident + L.AUTO_MASK_TIE_BREAK)
    tight = dataclasses.replace(masked, auto_mask_margin=float(torch.quantile(gain[counted], 0.5)))
    assert L.sfmnet_losses(tight, batch, depth, cam)[1]["photometric"] < L.sfmnet_losses(masked, batch, depth, cam)[1]["photometric"]
    lenient = dataclasses.replace(masked, auto_mask_margin=max(float(gain[counted].min()) - 1e-6, 0.0))
    assert L.sfmnet_losses(lenient, batch, depth, cam)[1]["photometric"] == pytest.approx(
        L.sfmnet_losses(masked, batch, depth, cam)[1]["photometric"], rel=1e-9)
    with pytest.raises(ValueError, match="auto_mask_margin"):
        make_config("cpu_small", "seq_nomasks", auto_mask_margin=1.0)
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


def test_reversed_previous_pair_warps_frame_tm1_with_its_own_motion_and_masks(street):
    """prev_pair_reversed: the motion of (t, t-1) warps frame t-1 as it is, object motions
    included; with no masks it is the inverse of the time-order pair's camera motion, so both
    ways give the same loss."""
    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.data import relative_pose

    batch = _batch(SequencePairs([street], H, W, with_prev=True), 1)
    common = dict(height=H, width=W, multi_scale=False, augment=False, ssim=False, min_reprojection=True)
    time_order = make_config("cpu_small", "seq_nomasks", weights={"smooth_disp_edge": 0.0}, **common)
    reversed_ = make_config("cpu_small", "seq_nomasks", weights={"smooth_disp_edge": 0.0}, prev_pair_reversed=True, **common)
    depth = [batch["depth_t"]]
    cam = _camera_motion(batch["cam1_from_cam0"])
    prev = torch.from_numpy(relative_pose(street.frames[0], street.frames[1]))[None]  # cam1_from_cam0 of (0, 1)
    a = L.sfmnet_losses(time_order, batch, depth, cam, motion_prev=_camera_motion(prev))[1]["photometric"]
    b = L.sfmnet_losses(reversed_, batch, depth, cam, motion_prev=_camera_motion(G.invert_motion(prev)))[1]["photometric"]
    assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
    # seq_masks: an object motion under a full mask moves the t-1 warp only when the pair runs reversed
    masked = dict(common, weights={"smooth_disp_edge": 0.0, "smooth_mask": 1.0})
    cfg_t = make_config("cpu_small", "seq_masks", num_masks=1, **masked)
    cfg_r = make_config("cpu_small", "seq_masks", num_masks=1, prev_pair_reversed=True, **masked)

    def with_object(motion, shift_m, mask):
        """The motion plus one object under ``mask`` (1, 1, H, W), translated shift_m along x."""
        zeros = torch.zeros(1, 1, 3, dtype=torch.float64)
        return type(motion)(**{**motion.__dict__, "masks": mask, "obj_rot": torch.eye(3, dtype=torch.float64)[None, None],
                               "obj_pivot": zeros, "obj_sines": zeros,
                               "obj_trans": torch.tensor([[[shift_m, 0.0, 0.0]]], dtype=torch.float64)})
    none = torch.zeros(1, 1, H, W, dtype=torch.float64)
    left = none.clone()
    left[..., : W // 2] = 1.0  # the left half of frame t: one vertical edge
    cam_m = with_object(cam, 0.0, none)
    still_prev_t = with_object(_camera_motion(prev), 0.0, none)
    moved_prev_t = with_object(_camera_motion(prev), 0.5, left)
    still_prev_r = with_object(_camera_motion(G.invert_motion(prev)), 0.0, none)
    moved_prev_r = with_object(_camera_motion(G.invert_motion(prev)), 0.5, left)
    photo = lambda cfg, mp: L.sfmnet_losses(cfg, batch, depth, cam_m, motion_prev=mp)[1]  # noqa: E731
    assert photo(cfg_t, still_prev_t)["photometric"] == photo(cfg_t, moved_prev_t)["photometric"]
    assert photo(cfg_r, moved_prev_r)["photometric"] > photo(cfg_r, still_prev_r)["photometric"] + 1e-4
    # the mask terms: the forward pair's masks (zero here) alone in time order; with the reversed
    # pair the mean over both pairs' masks on frame t
    assert photo(cfg_t, moved_prev_t)["smooth_mask"] == 0.0
    assert photo(cfg_r, moved_prev_r)["smooth_mask"] == pytest.approx(float(L.smoothness_first_order(left)) / 2, rel=1e-12)
    assert float(L.smoothness_first_order(left)) > 0
    with pytest.raises(ValueError, match="prev_pair_reversed"):
        make_config("cpu_small", "seq_masks", min_reprojection=False, prev_pair_reversed=True)


def test_sfmnet_runs_the_previous_pair_in_the_order_asked():
    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.networks import SfMNet

    torch.manual_seed(0)
    images = [torch.rand(2, 3, H, W) for _ in range(3)]  # t-1, t, t+1
    intr = G.normalized_intrinsics_tensor(None, 2)
    for reversed_, pair in ((False, (0, 1)), (True, (1, 0))):
        net = SfMNet(make_config("cpu_small", "seq_masks", height=H, width=W, prev_pair_reversed=reversed_)).eval()
        with torch.no_grad():
            prev = net(images[1], images[2], intr, 0, False, images[0])[3]
            direct = net.motion(torch.cat([images[pair[0]], images[pair[1]]], dim=1), intr, 0)
        torch.testing.assert_close(prev.masks, direct.masks)
        torch.testing.assert_close(prev.cam_rot, direct.cam_rot)


def test_trimmed_mask_drops_each_images_highest_errors_by_hand():
    err = torch.arange(10, dtype=torch.float64).view(1, 1, 2, 5)
    err = torch.cat([err, err.flip(-1)])  # image 1: the same values, mirrored
    mask = torch.ones_like(err)
    mask[0, 0, 0, 0] = 0.0  # image 0 counts 1..9 only
    out = L.trimmed_mask(err, mask, 0.2)
    # image 0: n = 9, keep ceil(0.8 * 9) = 8 pixels, the errors 1..8; image 1: n = 10, keep 0..7
    np.testing.assert_array_equal(out[0, 0].numpy(), [[0, 1, 1, 1, 1], [1, 1, 1, 1, 0]])
    np.testing.assert_array_equal(out[1].flatten().numpy(), (err[1].flatten() <= 7).numpy())
    assert out.dtype == mask.dtype
    # weights other than 1 pass through; trim 0 is the identity; at least one pixel stays
    half = mask * 0.5
    assert torch.equal(L.trimmed_mask(err, half, 0.2), out * 0.5)
    assert L.trimmed_mask(err, mask, 0.0) is mask
    one = torch.zeros_like(mask)
    one[1, 0, 1, 3] = 1.0
    assert torch.equal(L.trimmed_mask(err, one, 0.9), one)
    # ties with the threshold stay; an image with nothing counted keeps its zero mask
    flat = torch.ones_like(err)
    assert torch.equal(L.trimmed_mask(flat, mask, 0.5), mask)
    empty = torch.zeros_like(mask)
    assert torch.equal(L.trimmed_mask(err, empty, 0.3), empty)
    with pytest.raises(ValueError, match="trim"):
        L.trimmed_mask(err, mask, 1.0)
    with pytest.raises(ValueError, match="same shape"):
        L.trimmed_mask(err, mask[:, :, :1], 0.1)


def test_photometric_trim_drops_a_region_the_warp_cannot_explain(street):
    """A region of frame t+1 replaced by noise (a moving object under camera-only motion): with the
    true depth and camera the rest of the image sits at the floor; trimming by more than the
    region's share (1/8) drops it and the term falls below the floor, trimming by less keeps part of it."""
    import dataclasses

    from sfmbench.models.sfmnet.config import make_config

    ds = SequencePairs([street], H, W)
    batch = _batch(ds, 1)
    cam = _camera_motion(batch["cam1_from_cam0"])
    opts = dict(height=H, width=W, multi_scale=False, augment=False, ssim=False, min_reprojection=False,
                auto_mask=False, weights={"smooth_disp_edge": 0.0})
    plain = make_config("cpu_small", "seq_nomasks", **opts)
    depth = [batch["depth_t"]]
    floor = L.sfmnet_losses(plain, batch, depth, cam)[1]["photometric"]
    hit = dict(batch)
    hit["image_t1"] = batch["image_t1"].clone()
    gen = torch.Generator().manual_seed(0)
    hit["image_t1"][..., H // 2:, : W // 4] = torch.rand(1, 3, H - H // 2, W // 4, generator=gen, dtype=torch.float64)
    hurt = L.sfmnet_losses(plain, hit, depth, cam)[1]["photometric"]
    trimmed = L.sfmnet_losses(dataclasses.replace(plain, photometric_trim=0.25), hit, depth, cam)[1]["photometric"]
    light = L.sfmnet_losses(dataclasses.replace(plain, photometric_trim=0.01), hit, depth, cam)[1]["photometric"]
    assert hurt > 2 * floor and trimmed < floor and trimmed < light < hurt, (floor, hurt, light, trimmed)
    with pytest.raises(ValueError, match="photometric_trim"):
        make_config("cpu_small", "seq_nomasks", photometric_trim=1.0)


def test_multi_scale_full_res_warps_the_input_images_with_each_scales_depth_upsampled(street):
    """With two scales the term is the mean of the finest scale's and of the coarse depth map,
    upsampled by 2 in disparity, warping the input images; the pooled rule differs."""
    import dataclasses

    from sfmbench.models.sfmnet.config import make_config

    batch = _batch(SequencePairs([street], H, W), 1)
    cam = _camera_motion(batch["cam1_from_cam0"])
    opts = dict(height=H, width=W, augment=False, min_reprojection=False, auto_mask=False,
                weights={"smooth_disp_edge": 0.0})
    one = make_config("cpu_small", "seq_nomasks", num_scales=1, **opts)
    two = make_config("cpu_small", "seq_nomasks", num_scales=2, **opts)
    full = dataclasses.replace(two, multi_scale_full_res=True)
    d0 = batch["depth_t"]
    d1 = 1.0 / torch.nn.functional.avg_pool2d(1.0 / d0, 2)
    p0 = L.sfmnet_losses(one, batch, [d0], cam)[1]["photometric"]
    p1 = L.sfmnet_losses(one, batch, [L.upsample_depth(d1, 2)], cam)[1]["photometric"]
    got = L.sfmnet_losses(full, batch, [d0, d1], cam)[1]["photometric"]
    assert got == pytest.approx((p0 + p1) / 2, rel=1e-12)
    pooled = L.sfmnet_losses(two, batch, [d0, d1], cam)[1]["photometric"]
    assert abs(pooled - got) > 1e-4
    # the smoothness terms stay on each scale's own map and image
    sm = {"smooth_disp_edge": 1e-3}
    assert L.sfmnet_losses(dataclasses.replace(full, weights=dataclasses.replace(full.weights, **sm)), batch, [d0, d1],
                           cam)[1]["smooth_disp_edge"] == pytest.approx(L.sfmnet_losses(dataclasses.replace(
                               two, weights=dataclasses.replace(two.weights, **sm)), batch, [d0, d1], cam)[1]
                               ["smooth_disp_edge"], rel=1e-12)


def test_warp_parallax_of_a_forward_translation_and_a_rotation_by_hand():
    """Camera moving forward by tz: a point (x_n Z, y_n Z, Z) lands at u = fx w x_n Z / (Z - tz) +
    cx w, so |du / dlog Z| = fx w |x_n| tz Z / (Z - tz)^2 (and v alike); a rotation's flow does
    not depend on depth (parallax 0)."""
    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet.config import make_config

    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W)
    depth = 5.0 + 20.0 * torch.rand(2, 1, H, W, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    intr = torch.tensor([[0.5, 0.5, 1.1, 3.4]] * 2, dtype=torch.float64)
    tz = 0.8
    fwd = torch.eye(4, dtype=torch.float64).repeat(2, 1, 1)
    fwd[:, 2, 3] = -tz
    got = L.warp_parallax(depth, intr, cfg, known_cam1_from_cam0=fwd)
    grid = G.pixel_grid(H, W, dtype=torch.float64)
    xn, yn = (grid[0] / W - 0.5) / 1.1, (grid[1] / H - 0.5) / 3.4
    z = depth[:, 0]
    k = tz * z / (z - tz) ** 2
    want = torch.sqrt((1.1 * W * xn * k) ** 2 + (3.4 * H * yn * k) ** 2)
    torch.testing.assert_close(got[:, 0], want, rtol=1e-10, atol=1e-10)
    rot = torch.eye(4, dtype=torch.float64).repeat(2, 1, 1)
    rot[:, :3, :3] = G.euler_sines_to_rotmat(torch.tensor([[0.01, -0.02, 0.005]] * 2, dtype=torch.float64))
    assert float(L.warp_parallax(depth, intr, cfg, known_cam1_from_cam0=rot).max()) < 1e-9
    # the predicted motion's form gives the same as the matrix it stands for
    cam = _camera_motion(fwd)
    torch.testing.assert_close(L.warp_parallax(depth, intr, cfg, cam), got, rtol=1e-10, atol=1e-10)
    # with a camera pivot and a half mask moving an object about its pivot: the finite difference
    import dataclasses

    masked = make_config("cpu_small", "seq_masks", height=H, width=W)
    mot = helpers.camera_motion(fwd @ rot, H, W, k=1)
    mot = dataclasses.replace(mot, masks=torch.full((2, 1, H, W), 0.5, dtype=torch.float64),
                              cam_pivot=torch.tensor([[0.3, -0.2, 4.0]] * 2, dtype=torch.float64),
                              obj_rot=rot[:, None, :3, :3].transpose(-1, -2).contiguous(),
                              obj_trans=torch.tensor([[[0.4, 0.1, 1.2]]] * 2, dtype=torch.float64),
                              obj_pivot=torch.tensor([[[1.0, 0.5, 9.0]]] * 2, dtype=torch.float64))
    eps = 1e-6
    up, down = (L.pair_geometry(depth * math.exp(e), torch.zeros(2, 3, H, W, dtype=torch.float64), intr, masked,
                                mot).coords for e in (eps, -eps))
    fd = ((up - down) / (2 * eps)).norm(dim=1, keepdim=True)
    torch.testing.assert_close(L.warp_parallax(depth, intr, masked, mot), fd, rtol=1e-6, atol=1e-7)


def test_parallax_gradient_scale_and_scale_gradient_by_hand():
    par = torch.tensor([[[[0.0, 0.5, 1.0], [2.0, 4.0, 1.0]]]], dtype=torch.float64)  # median (lower) 1.0
    got = L.parallax_gradient_scale(par, 4.0)
    torch.testing.assert_close(got, torch.tensor([[[[4.0, 2.0, 1.0], [1.0, 1.0, 1.0]]]], dtype=torch.float64))
    assert torch.equal(L.parallax_gradient_scale(par, 1.0), torch.ones_like(par))
    with pytest.raises(ValueError, match="max_boost"):
        L.parallax_gradient_scale(par, 0.5)
    with pytest.raises(ValueError, match=">= 0"):
        L.parallax_gradient_scale(-par, 2.0)
    x = torch.tensor([1.5, -2.0, 3.0], dtype=torch.float64, requires_grad=True)
    y = L.scale_gradient(x, torch.tensor([1.0, 2.0, 0.5], dtype=torch.float64))
    assert torch.equal(y, x.detach())
    (y * torch.tensor([1.0, 1.0, 4.0], dtype=torch.float64)).sum().backward()
    torch.testing.assert_close(x.grad, torch.tensor([1.0, 2.0, 2.0], dtype=torch.float64))


def test_parallax_grad_boost_scales_the_photometric_gradient_of_depth_only(street):
    """With one scale and the photometric term alone (two sources), the loss is unchanged and the
    gradient of depth is the plain one times the per-pixel factor; the motion's gradient is unchanged."""
    import dataclasses

    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet.config import make_config

    ds = SequencePairs([street], H, W, with_prev=True)
    batch = _batch(ds, 1)
    opts = dict(height=H, width=W, multi_scale=False, augment=False, auto_mask=False, weights={"smooth_disp_edge": 0.0})
    plain = make_config("cpu_small", "seq_nomasks", **opts)
    boosted = dataclasses.replace(plain, parallax_grad_boost=3.0)
    prev = _camera_motion(G.invert_motion(batch["tm1_from_t"]))  # the pair (t-1, t) in time order
    out = {}
    for name, cfg in (("plain", plain), ("boosted", boosted)):
        depth = (batch["depth_t"] * 1.2).requires_grad_(True)
        trans = batch["cam1_from_cam0"].clone().requires_grad_(True)
        cam = _camera_motion(trans)
        total, _, _ = L.sfmnet_losses(cfg, batch, [depth], cam, motion_prev=prev)
        total.backward()
        out[name] = (float(total.detach()), depth.grad.clone(), trans.grad.clone())
    factor = L.parallax_gradient_scale(L.warp_parallax(batch["depth_t"] * 1.2, batch["intr_n"], plain,
                                                       _camera_motion(batch["cam1_from_cam0"])), 3.0)
    assert out["boosted"][0] == out["plain"][0]
    assert float((factor > 1.5).double().mean()) > 0.1   # some pixels boosted
    torch.testing.assert_close(out["boosted"][1], out["plain"][1] * factor, rtol=1e-9, atol=1e-15)
    torch.testing.assert_close(out["boosted"][2], out["plain"][2], rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="parallax_grad_boost"):
        make_config("cpu_small", "seq_nomasks", parallax_grad_boost=0.5)
    with pytest.raises(ValueError, match="parallax_grad_boost"):
        make_config("cpu_small", "seq_nomasks", parallax_grad_boost=2.0, weights={"fb_consistency": 0.1})
