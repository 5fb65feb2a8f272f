"""``mask_competition``: seq_masks' motions compete per pixel instead of blending (the hypotheses,
the assignment with its margin and validity, the mask term, the loss on the toy street with a
known object motion, the schedule, the refusals, a short training run)."""
from __future__ import annotations

import math

import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.models.sfmnet import losses as L
from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.data import SequencePairs
from sfmbench.models.sfmnet.toy_scene import toy_street
from sfmbench.models.sfmnet.train import mask_competition_on

H, W = 32, 96


@pytest.fixture(scope="module")
def street():
    return toy_street(4, H, W, seed=5)


def _maps(*rows):
    """(1, 1, 1, n) maps from lists of pixel values."""
    return [torch.tensor(r, dtype=torch.float64).view(1, 1, 1, -1) for r in rows]


def test_assignment_known_values():
    cam, o1, o2 = _maps([0.10, 0.10, 0.10, 0.10, 0.10],
                        [0.05, 0.097, 0.20, 0.08, 0.09],
                        [0.06, 0.20, 0.20, 0.07, 0.09])
    ones = [torch.ones_like(cam)] * 3
    err, valid, claims = L.competition_assignment([cam, o1, o2], ones, margin=0.05)
    # pixel 0: object 1 wins (0.05 < 0.095); 1: 0.097 is within the margin, the camera keeps it;
    # 2: the camera's; 3: object 2 (0.07); 4: a tie between the objects goes to the first
    torch.testing.assert_close(err.flatten(), torch.tensor([0.05, 0.10, 0.10, 0.07, 0.09], dtype=torch.float64))
    torch.testing.assert_close(claims[0, 0].flatten(), torch.tensor([1.0, 0, 0, 0, 1], dtype=torch.float64))
    torch.testing.assert_close(claims[0, 1].flatten(), torch.tensor([0.0, 0, 0, 1, 0], dtype=torch.float64))
    assert bool((valid == 1).all())
    # margin 0: pixel 1 goes to object 1 as well
    _, _, c0 = L.competition_assignment([cam, o1, o2], ones, margin=0.0)
    assert float(c0[0, 0, 0, 1]) == 1.0
    # an object equal to the camera everywhere never claims (strictly below), even at margin 0
    _, _, tie = L.competition_assignment([cam, cam.clone()], ones[:2], margin=0.0)
    assert not tie.any()


def test_assignment_with_more_static_explanations():
    cam, o1, alt1, alt2 = _maps([0.10, 0.10, 0.10], [0.05, 0.05, 0.05], [0.04, 0.2, 0.06], [0.3, 0.052, 0.3])
    ones = [torch.ones_like(cam)] * 2
    v_alt1, v_alt2 = torch.ones_like(cam), torch.tensor([1.0, 1.0, 0.0], dtype=torch.float64).view(1, 1, 1, 3)
    err, valid, claims = L.competition_assignment([cam, o1], ones, 0.05, [alt1, alt2], [v_alt1, v_alt2])
    # pixel 0: a static explanation (0.04) beats the object; 1: 0.05 is not below 0.95 x 0.052; 2: the
    # object beats 0.95 x 0.06 (the other static map is invalid there)
    torch.testing.assert_close(claims.flatten(), torch.tensor([0.0, 0, 1], dtype=torch.float64))
    # an unclaimed pixel keeps the camera-only error, not the static explanations'
    torch.testing.assert_close(err.flatten(), torch.tensor([0.10, 0.10, 0.05], dtype=torch.float64))
    with pytest.raises(ValueError, match="static ones"):
        L.competition_assignment([cam, o1], ones, 0.05, [alt1], [])


def test_assignment_over_windows():
    cam, o1 = _maps([0.1] * 5, [0.0, 0.3, 0.0, 0.0, 0.0])
    ones = [torch.ones_like(cam)] * 2
    _, _, per_pixel = L.competition_assignment([cam, o1], ones, 0.05)
    torch.testing.assert_close(per_pixel.flatten(), torch.tensor([1.0, 0, 1, 1, 1], dtype=torch.float64))
    # 3 x 3 windows on a one-row image (outside pixels do not count): object 1's means are 0.15,
    # 0.1, 0.1, 0, 0 against the camera's 0.1, so only the last two pixels are claimed
    err, _, claims = L.competition_assignment([cam, o1], ones, 0.05, window=3)
    torch.testing.assert_close(claims.flatten(), torch.tensor([0.0, 0, 0, 1, 1], dtype=torch.float64))
    torch.testing.assert_close(err.flatten(), torch.tensor([0.1, 0.1, 0.1, 0.0, 0.0], dtype=torch.float64))
    # an invalid neighbour does not count: with pixel 1 invalid for object 1, pixel 2's mean is 0
    v1 = torch.tensor([1.0, 0, 1, 1, 1], dtype=torch.float64).view(1, 1, 1, 5)
    _, _, claims = L.competition_assignment([cam, o1], [ones[0], v1], 0.05, window=3)
    torch.testing.assert_close(claims.flatten(), torch.tensor([1.0, 0, 1, 1, 1], dtype=torch.float64))
    with pytest.raises(ValueError, match="odd integer window"):
        L.competition_assignment([cam, o1], ones, 0.05, window=2)
    with pytest.raises(ValueError, match="mask_competition_window"):
        make_config("cpu_small", "seq_masks", mask_competition=True, mask_competition_window=4)


def test_assignment_validity():
    cam, o1 = _maps([0.1, 0.1, 0.1, 0.1], [0.05, 0.05, 0.3, 0.3])
    v_cam, v_o1 = _maps([1, 1, 0, 0], [0, 1, 1, 0])
    err, valid, claims = L.competition_assignment([cam, o1], [v_cam, v_o1], margin=0.05)
    # pixel 0: object 1 invalid, the camera keeps it; 1: object 1; 2: only object 1 is valid there;
    # 3: nothing valid (error 0, invalid)
    torch.testing.assert_close(claims.flatten(), torch.tensor([0.0, 1, 1, 0], dtype=torch.float64))
    torch.testing.assert_close(valid.flatten(), torch.tensor([1.0, 1, 1, 0], dtype=torch.float64))
    torch.testing.assert_close(err.flatten(), torch.tensor([0.1, 0.05, 0.3, 0.0], dtype=torch.float64))


def test_assignment_gradient_reaches_the_chosen_hypothesis_only():
    cam, o1, o2 = (t.requires_grad_() for t in _maps([0.1, 0.1, 0.1], [0.01, 0.2, 0.2], [0.2, 0.2, 0.02]))
    ones = [torch.ones_like(cam)] * 3
    err, _, _ = L.competition_assignment([cam, o1, o2], ones, margin=0.05)
    err.sum().backward()
    torch.testing.assert_close(cam.grad.flatten(), torch.tensor([0.0, 1, 0], dtype=torch.float64))
    torch.testing.assert_close(o1.grad.flatten(), torch.tensor([1.0, 0, 0], dtype=torch.float64))
    torch.testing.assert_close(o2.grad.flatten(), torch.tensor([0.0, 0, 1], dtype=torch.float64))


def test_assignment_refuses_bad_input():
    cam, o1 = _maps([0.1], [0.1])
    one = torch.ones_like(cam)
    with pytest.raises(ValueError, match="K \\+ 1 >= 2"):
        L.competition_assignment([cam], [one], 0.05)
    with pytest.raises(ValueError, match="margin"):
        L.competition_assignment([cam, o1], [one, one], 1.0)
    with pytest.raises(ValueError, match="like the first"):
        L.competition_assignment([cam, torch.zeros(1, 1, 1, 2)], [one, one], 0.05)


def test_mask_assignment_loss_known_values():
    claims = torch.tensor([[1.0, 0.0], [0.0, 1.0]]).view(1, 2, 1, 2)
    valid = torch.ones(1, 1, 1, 2)
    half = torch.full_like(claims, 0.5)
    assert float(L.mask_assignment_loss(half, claims, valid)) == pytest.approx(math.log(2.0))
    # masks equal to the claims: only the clamp's -log(1 - 1e-6) is left
    exact = claims.double()
    assert float(L.mask_assignment_loss(exact.clone(), exact, valid.double())) == pytest.approx(1e-6, rel=1e-3)
    # hand value with one pixel counted: mask 0.8 on a claimed pixel, 0.3 on an unclaimed one
    m = torch.tensor([[0.8, 0.5], [0.3, 0.5]]).view(1, 2, 1, 2)
    only_first = torch.tensor([1.0, 0.0]).view(1, 1, 1, 2)
    expected = (-math.log(0.8) - math.log(0.7)) / 2
    assert float(L.mask_assignment_loss(m, claims, only_first)) == pytest.approx(expected, rel=1e-6)
    assert float(L.mask_assignment_loss(m, claims, torch.zeros_like(only_first))) == 0.0  # nothing valid
    # the gradient: d/dm of -log m is -1/m, spread over the mean's 2 counted values
    mg = m.clone().requires_grad_()
    L.mask_assignment_loss(mg, claims, only_first).backward()
    assert float(mg.grad[0, 0, 0, 0]) == pytest.approx(-1 / 0.8 / 2, rel=1e-6)
    assert float(mg.grad[0, 1, 0, 0]) == pytest.approx(1 / 0.7 / 2, rel=1e-6)
    assert float(mg.grad[0, 0, 0, 1]) == 0.0
    with pytest.raises(ValueError, match="need masks and claims"):
        L.mask_assignment_loss(m, claims[:, :1], only_first)


def test_hypothesis_motions_select_one_object_each():
    motion = helpers.camera_motion(torch.eye(4)[None].repeat(2, 1, 1), H, W, k=3)
    hyps = L.hypothesis_motions(motion, (8, 24))
    assert len(hyps) == 4
    assert not hyps[0].masks.any() and hyps[0].masks.shape == (2, 3, 8, 24)
    for i, h in enumerate(hyps[1:]):
        assert bool((h.masks[:, i] == 1).all()) and float(h.masks.sum()) == 2 * 8 * 24
        assert h.obj_trans is motion.obj_trans  # the rest of the motion is shared
    with pytest.raises(ValueError, match="at least one object"):
        L.hypothesis_motions(helpers.camera_motion(torch.eye(4)[None], H, W, k=0), (8, 24))


def _batch(street):
    return {k: v.unsqueeze(0).double() for k, v in SequencePairs([street], H, W)[1].items()}


def test_an_object_motion_that_explains_the_scene_claims_it(street):
    """The camera predicted still, object 1 moving the scene as the true camera motion does,
    object 2 still: object 1 claims the pixels that move, the loss with the competition reaches
    the true motion's floor, the paper's blend with zero masks stays at the still camera's."""
    batch = _batch(street)
    common = dict(height=H, width=W, multi_scale=False, auto_mask=False, min_reprojection=False,
                  normalize_disparity=False, weights={"smooth_disp_edge": 0.0, "smooth_mask": 0.0})
    blend = make_config("cpu_small", "seq_masks", num_masks=2, **common)
    comp = make_config("cpu_small", "seq_masks", num_masks=2, mask_competition=True,
                       **{**common, "weights": {**common["weights"], "mask_assignment": 1.0}})
    true = batch["cam1_from_cam0"]
    still = helpers.camera_motion(torch.eye(4, dtype=torch.float64)[None], H, W, k=2)
    still.obj_rot = torch.stack([true[:, :3, :3], torch.eye(3, dtype=torch.float64)[None]], dim=1)
    still.obj_trans = torch.stack([true[:, :3, 3], torch.zeros(1, 3, dtype=torch.float64)], dim=1)
    floor = L.sfmnet_losses(blend, batch, [batch["depth_t"]], helpers.camera_motion(true, H, W, k=2))[1]["photometric"]
    off = L.sfmnet_losses(blend, batch, [batch["depth_t"]], still)[1]["photometric"]
    total, terms, geo = L.sfmnet_losses(comp, batch, [batch["depth_t"]], still)
    assert floor < 0.5 * off, (floor, off)
    # the pixels that leave the view under the true motion stay with the still camera, so the
    # competition's mean lies between the floor (which drops them) and the still camera's
    assert floor < terms["photometric"] < 0.5 * off, (terms["photometric"], floor, off)
    # the masks (zeros) are far from the claims, so the mask term is large, and it is in the total
    assert terms["mask_assignment"] > 1.0
    assert float(total) == pytest.approx(terms["photometric"] + terms["mask_assignment"], rel=1e-9)
    # the claims themselves: recompute the input scale's assignment
    hyps = L.hypothesis_motions(still, (H, W))
    errs, valids = [], []
    for m in hyps:
        g = L.pair_geometry(batch["depth_t"], batch["image_t1"], batch["intr_n"], comp, m)
        errs.append(L.photometric_error(batch["image_t"], g.warped, comp.ssim, comp.ssim_alpha))
        valids.append(g.valid)
    err, valid, claims = L.competition_assignment(errs, valids, comp.mask_competition_margin)
    warped = L.competing_warps(batch["depth_t"], batch["image_t"], batch["image_t1"], batch["intr_n"], comp, still)
    for a, b in zip(warped[:2] + warped[3:], (err, valid, claims)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert float(L.masked_mean(err, valid)) == pytest.approx(terms["photometric"], rel=1e-9)
    claimed = claims[:, :1] > 0
    torch.testing.assert_close(err[claimed], errs[1][claimed])
    assert float(errs[1][claimed].mean()) < 0.5 * float(errs[0][claimed].mean())
    share1 = float((claims[:, 0] * valid[:, 0]).sum() / valid.sum())
    assert share1 > 0.6, share1  # most of the image moves 0.6 m a frame
    assert not claims[:, 1].any()  # the still object ties with the still camera
    # the returned geometry is the camera-only (still) warp's: zero flow
    assert float(geo.flow.abs().max()) < 1e-9
    # the gradient reaches object 1's translation, not object 2's
    t = still.obj_trans.clone().requires_grad_()
    still.obj_trans = t
    L.sfmnet_losses(comp, batch, [batch["depth_t"]], still)[0].backward()
    assert float(t.grad[0, 0].abs().sum()) > 0 and float(t.grad[0, 1].abs().sum()) == 0.0
    # the depth learns from the camera-only warp only: with half the true translation on the
    # camera and half on object 1, the depth of a pixel whose 3x3 neighbourhood (the SSIM window)
    # object 1 claims gets no gradient, the rest does
    half = helpers.camera_motion(true.clone(), H, W, k=2)
    half.cam_trans = true[:, :3, 3] / 2
    half.obj_trans = torch.stack([true[:, :3, 3] / 2, torch.zeros(1, 3, dtype=torch.float64)], dim=1)
    d = batch["depth_t"].clone().requires_grad_()
    L.sfmnet_losses(comp, batch, [d], half)[0].backward()
    *_, claims_h = L.competing_warps(batch["depth_t"], batch["image_t"], batch["image_t1"], batch["intr_n"], comp, half)
    unclaimed_near = torch.nn.functional.max_pool2d(1.0 - claims_h[:, :1], 3, 1, 1) > 0
    assert float((~unclaimed_near).double().mean()) > 0.3  # object 1 claims much of the image
    assert not d.grad[~unclaimed_near].any() and d.grad[unclaimed_near].abs().sum() > 1e-6
    # switched off for this call: the camera alone warps, the mask term is 0
    _, off_terms, _ = L.sfmnet_losses(comp, batch, [batch["depth_t"]], still, competition=False)
    assert off_terms["photometric"] == pytest.approx(off, rel=1e-9) and off_terms["mask_assignment"] == 0.0


def test_a_rescaled_depth_is_no_object(street):
    """The true camera motion with the depth 1.41 x too far, and object 1 adding 0.41 x the camera's
    translation, which makes up for it: object 1 claims the moving pixels, unless the camera motion
    with the depth x 0.71 competes too."""
    batch = _batch(street)
    kw = dict(height=H, width=W, multi_scale=False, auto_mask=False, min_reprojection=False,
              normalize_disparity=False, num_masks=1, mask_competition=True, mask_competition_margin=0.05)
    plain = make_config("cpu_small", "seq_masks", **kw)
    scaled = make_config("cpu_small", "seq_masks", mask_competition_depth_scales=(0.71, 2.0), **kw)
    true = batch["cam1_from_cam0"]
    motion = helpers.camera_motion(true, H, W, k=1)
    motion.obj_trans = (0.41 * true[:, :3, 3])[:, None]
    far = batch["depth_t"] * 1.41
    shares = []
    for cfg in (plain, scaled):
        _, valid, _, claims = L.competing_warps(far, batch["image_t"], batch["image_t1"], batch["intr_n"], cfg, motion)
        shares.append(float((claims * valid).sum() / valid.sum()))
    assert shares[0] > 0.5 and shares[1] < 0.1 * shares[0], shares
    with pytest.raises(ValueError, match="positive"):
        make_config("cpu_small", "seq_masks", mask_competition=True, mask_competition_depth_scales=(0.0,))
    assert isinstance(make_config("cpu_small", "seq_masks", mask_competition=True,
                                  mask_competition_depth_scales=[0.5]).mask_competition_depth_scales, tuple)


def test_schedule_and_refusals():
    cfg = make_config("cpu_small", "seq_masks", mask_competition=True, mask_competition_from_step=150)
    assert not mask_competition_on(cfg, 149) and mask_competition_on(cfg, 150)
    assert not mask_competition_on(make_config("cpu_small", "seq_masks"), 10_000)
    with pytest.raises(ValueError, match="has none"):
        make_config("cpu_small", "seq_nomasks", mask_competition=True)
    with pytest.raises(ValueError, match="smooth_flow"):
        make_config("cpu_small", "seq_masks", mask_competition=True, weights={"smooth_flow": 0.1})
    with pytest.raises(ValueError, match="object_masks_gt"):
        make_config("cpu_small", "seq_masks", mask_competition=True, object_masks_gt=True)
    with pytest.raises(ValueError, match="photometric_upscale"):
        make_config("cpu_small", "seq_masks", mask_competition=True, photometric_upscale=2)
    with pytest.raises(ValueError, match="mask_competition_margin"):
        make_config("cpu_small", "seq_masks", mask_competition=True, mask_competition_margin=1.0)
    with pytest.raises(ValueError, match="mask_competition_from_step"):
        make_config("cpu_small", "seq_masks", mask_competition=True, mask_competition_from_step=-1)
    with pytest.raises(ValueError, match="set mask_competition=True"):
        make_config("cpu_small", "seq_masks", weights={"mask_assignment": 0.1})


def test_a_short_training_run_is_deterministic(tmp_path, street):
    from sfmbench.models.sfmnet.train import read_checkpoint, train

    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, batch_size=2, mask_competition=True,
                      mask_competition_from_step=2, auto_mask_from_step=2, weights={"mask_assignment": 0.1})
    seqs = [street, toy_street(4, H, W, seed=6)]
    ckpts = [read_checkpoint(train(cfg, seqs, tmp_path / f"r{i}", seed=0, steps=4, progress=False)) for i in range(2)]
    for name, a in ckpts[0]["model"].items():
        torch.testing.assert_close(a, ckpts[1]["model"][name], rtol=0, atol=0)
    hist = ckpts[0]["history"]
    assert hist["mask_assignment"][:2] == [0.0, 0.0]  # before the competition starts
    assert all(v > 0 for v in hist["mask_assignment"][2:]) and all(math.isfinite(v) for v in hist["photometric"])
    assert '"mask_competition": true' in ckpts[0]["config_json"]


def test_identity_and_rescaled_static_errors(street):
    batch = _batch(street)
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, mask_competition=True)
    img_t, img_t1, intr = batch["image_t"], batch["image_t1"], batch["intr_n"]
    # the identity error: the unwarped error, and the minimum with frame t-1 where it exists
    one = L.photometric_error(img_t, img_t1, cfg.ssim, cfg.ssim_alpha)
    prev = torch.flip(img_t1, dims=[-1])
    both = torch.minimum(one, L.photometric_error(img_t, prev, cfg.ssim, cfg.ssim_alpha))
    torch.testing.assert_close(L.identity_error(img_t, img_t1, cfg), one, rtol=0, atol=0)
    torch.testing.assert_close(L.identity_error(img_t, img_t1, cfg, prev, torch.ones(1, 1, 1, 1)), both, rtol=0, atol=0)
    torch.testing.assert_close(L.identity_error(img_t, img_t1, cfg, prev, torch.zeros(1, 1, 1, 1)), one, rtol=0, atol=0)
    assert bool((both < one).any())  # frame t-1 does change it somewhere
    # the rescaled static warps: scale 1 is the plain warp; the true depth x 2 is worse; no gradient
    true = batch["cam1_from_cam0"]
    d = batch["depth_t"].clone().requires_grad_()
    errs, valids = L.rescaled_static_errors(d, img_t, img_t1, intr, cfg, (1.0, 2.0), known_cam1_from_cam0=true)
    g = L.pair_geometry(batch["depth_t"], img_t1, intr, cfg, known_cam1_from_cam0=true)
    torch.testing.assert_close(errs[0], L.photometric_error(img_t, g.warped, cfg.ssim, cfg.ssim_alpha))
    torch.testing.assert_close(valids[0], g.valid)
    assert float(L.masked_mean(errs[1], valids[1])) > 1.5 * float(L.masked_mean(errs[0], valids[0]))
    assert not any(e.requires_grad for e in errs)
