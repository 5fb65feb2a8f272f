"""The ground-contact prior (``contact_prior``): an object standing on a rendered flat ground at
its contact depth scores 0, one pushed too far scores its log ratio exactly, the gradient, the
scale invariance, which regions count, the region builders, the refusals, and the loss term."""
from __future__ import annotations

import dataclasses
import math

import pytest
import sfmbench_test_sfmnet as helpers
import torch
import torch.nn.functional as F

from sfmbench.models.sfmnet import losses as L
from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.contact import (
    CONTACT_MIN_PIXELS,
    connected_regions,
    contact_prior,
    mask_regions,
    pixel_lift,
    unexplained_pixels,
)
from sfmbench.models.sfmnet.data import SequencePairs
from sfmbench.models.sfmnet.ground import (
    ground_line,
    ground_line_through,
    ground_rows,
    horizon_row,
)
from sfmbench.models.sfmnet.toy_scene import toy_street

H, W = 32, 96  # the toy street's size (the loss term's test needs a multiple of 16 rows)
INTR = (0.5, 0.5, 0.6, 1.9)  # cx, cy, fx, fy (normalised)


def _ground_disparity(height_m: float = 1.5, pitch_deg: float = 2.0) -> torch.Tensor:
    """(1, 1, H, W) float64 disparity of a flat ground (1 / Z = (r cos theta + sin theta) / h, r
    the ray's row coordinate); above the horizon a far sky at 1e-3."""
    th = math.radians(pitch_deg)
    v = torch.arange(H, dtype=torch.float64)
    r = (v / H - INTR[1]) / INTR[3]
    disp = ((r * math.cos(th) + math.sin(th)) / height_m).clamp_min(1e-3)
    return disp.view(1, 1, H, 1).expand(1, 1, H, W).clone()


def _with_box(disp: torch.Tensor, rows: slice, cols: slice, factor: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """A vertical box face over ``rows`` x ``cols`` standing on the ground: every pixel at the
    ground's disparity of the box's lowest row, times ``factor`` (< 1: pushed too far). Returns
    (disparity, regions with the box as label 1)."""
    out = disp.clone()
    lowest = rows.stop - 1
    out[0, 0, rows, cols] = disp[0, 0, lowest, 0] * factor
    regions = torch.zeros(1, H, W, dtype=torch.long)
    regions[0, rows, cols] = 1
    return out, regions


def test_the_ground_line_of_a_flat_ground_is_exact_above_the_rows_it_is_fitted_on():
    # the contact row of a far object lies above the fitted rows: the line extrapolates exactly
    disp = _ground_disparity()
    rows = ground_rows(H)
    a, b = ground_line(disp, rows)[0]
    v = torch.arange(14, H - rows, dtype=torch.float64)  # below the horizon (row 13.9), above the fit
    assert len(v) == 5
    torch.testing.assert_close(a * v + b, disp[0, 0, 14:H - rows, 0], atol=1e-12, rtol=0)


def test_an_object_at_its_contact_depth_scores_zero_and_one_pushed_too_far_scores_its_log_ratio():
    disp = _ground_disparity()
    # a box standing on the ground at row 27 (below the fitted rows' top, 19) and one at row 20
    # (above the horizon's row 16, below the 19th: the line is extrapolated there)
    right, regions = _with_box(disp, slice(18, 28), slice(10, 20))
    assert float(contact_prior(right, regions)) < 1e-12
    pushed, regions = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)
    assert abs(float(contact_prior(pushed, regions)) - math.log(1.3)) < 1e-12
    # the same for a box whose lowest row lies above the fitted rows
    pushed_far, regions_far = _with_box(disp, slice(17, 21), slice(40, 50), factor=1 / 1.6)
    assert abs(float(contact_prior(pushed_far, regions_far)) - math.log(1.6)) < 1e-12


def test_one_sided_leaves_a_region_in_front_of_its_contact_alone():
    disp = _ground_disparity()
    far, regions = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)
    near, _ = _with_box(disp, slice(18, 28), slice(10, 20), factor=1.3)
    assert abs(float(contact_prior(far, regions, one_sided=True)) - math.log(1.3)) < 1e-12
    assert float(contact_prior(near, regions, one_sided=True)) == 0.0
    assert abs(float(contact_prior(near, regions)) - math.log(1.3)) < 1e-12


def test_min_lift_drops_a_patch_of_the_road_and_keeps_a_standing_object():
    disp = _ground_disparity()
    # a patch of the road itself (rows 22-29 at the ground's own disparity): lift 0, but its
    # mean disparity lies below that of its lowest row, so without the filter it is pulled
    road = torch.zeros(1, H, W, dtype=torch.long)
    road[0, 22:30, 60:70] = 1
    assert float(contact_prior(disp, road)) > 0.05
    assert float(contact_prior(disp, road, min_lift=0.1)) == 0.0
    # a vehicle 1.3 x too far still stands up from the ground behind its upper rows
    far, regions = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)
    assert abs(float(contact_prior(far, regions, min_lift=0.1)) - math.log(1.3)) < 1e-12
    assert float(contact_prior(far, regions, min_lift=5.0)) == 0.0  # the lift is capped at 1 a pixel
    # by hand: the road's own pixels lift 0, the box's log(g(27) / g(row)), the sky 1
    lift = pixel_lift(far, ground_line(far, ground_rows(H)))[0]
    assert float(lift[22:30, 60:70].abs().max()) < 1e-12 and float(lift[0, 0]) == 1.0
    g = disp[0, 0, :, 0]
    torch.testing.assert_close(lift[18:28, 12], torch.log(g[27] / 1.3 / g[18:28]).clamp(max=1.0), atol=1e-12, rtol=0)


def test_per_column_fits_a_receding_facade_that_the_region_mean_does_not():
    # a side facade: each column stands on the ground at its own row (farther columns higher
    # up) with one depth up the column, the ground's at that row
    disp = _ground_disparity()
    facade = disp.clone()
    regions = torch.zeros(1, H, W, dtype=torch.long)
    for c in range(10, 31):
        contact = 28 - (c - 10) // 3  # rows 28 .. 22
        facade[0, 0, contact - 6:contact + 1, c] = disp[0, 0, contact, 0]
        regions[0, contact - 6:contact + 1, c] = 1
    assert float(contact_prior(facade, regions, per_column=True)) < 1e-12
    assert float(contact_prior(facade, regions)) > 0.05  # the whole facade pulled to its nearest column's contact
    # a column pushed too far by 1.3 scores log 1.3 weighted by its 7 of the 147 pixels
    pushed = facade.clone()
    pushed[0, 0, :, 30] /= 1.3
    assert abs(float(contact_prior(pushed, regions, per_column=True)) - 7 * math.log(1.3) / 147) < 1e-12


def test_fitted_rows_only_skips_a_contact_above_the_fitted_rows():
    disp = _ground_disparity()
    near, near_regions = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)  # contact row 27
    far, far_regions = _with_box(disp, slice(14, 18), slice(40, 50), factor=1 / 1.6)  # contact row 17
    assert H - ground_rows(H) == 19  # the fitted rows: 19 .. 31
    assert abs(float(contact_prior(near, near_regions, fitted_rows_only=True)) - math.log(1.3)) < 1e-12
    assert float(contact_prior(far, far_regions, fitted_rows_only=True)) == 0.0
    assert abs(float(contact_prior(far, far_regions)) - math.log(1.6)) < 1e-12


def test_a_given_line_replaces_the_fitted_one():
    disp = _ground_disparity()
    pushed, regions = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)
    fitted = ground_line(disp, ground_rows(H))
    assert abs(float(contact_prior(pushed, regions, line=fitted)) - float(contact_prior(pushed, regions))) < 1e-12
    # a line with twice the ground's disparity: the box lies 2 x 1.3 beyond that contact
    assert abs(float(contact_prior(pushed, regions, line=2.0 * fitted)) - math.log(2.6)) < 1e-12
    with pytest.raises(ValueError, match=r"line must be \(B, 2\)"):
        contact_prior(pushed, regions, line=fitted[:, :1])
    with pytest.raises(ValueError, match="finite"):
        contact_prior(pushed, regions, line=fitted * float("nan"))


def test_regions_are_weighted_by_their_pixels():
    disp = _ground_disparity()
    a, ra = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)  # 100 px, log 1.3
    b, rb = _with_box(a, slice(22, 30), slice(60, 65), factor=1.2)  # 40 px, nearer: log 1.2
    regions = ra + 2 * rb
    expected = (100 * math.log(1.3) + 40 * math.log(1.2)) / 140
    assert abs(float(contact_prior(b, regions)) - expected) < 1e-12


def test_the_gradient_reaches_the_region_only_and_moves_its_mean_towards_the_contact():
    disp = _ground_disparity()
    pushed, regions = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)
    pushed.requires_grad_(True)
    contact_prior(pushed, regions).backward()
    grad = pushed.grad[0, 0]
    inside = regions[0] > 0
    # d/d disp_p of |mean log disp - log g| over the region's 100 pixels: sign / (100 disp_p),
    # the mean too far (below log g), so the loss falls as disparity rises
    torch.testing.assert_close(grad[inside], -1.0 / (100 * pushed.detach()[0, 0][inside]), atol=1e-12, rtol=1e-9)
    assert float(grad[~inside].abs().max()) == 0.0  # nothing through the ground fit


def test_the_prior_is_scale_free():
    disp = _ground_disparity()
    pushed, regions = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)
    a = float(contact_prior(pushed, regions))
    assert abs(float(contact_prior(pushed * 7.3, regions)) - a) < 1e-12


def test_regions_above_the_horizon_small_ones_and_none_do_not_count():
    disp = _ground_disparity()
    # sky: a region whose lowest row is above the horizon (the line's g <= 0 there)
    sky = torch.zeros(1, H, W, dtype=torch.long)
    sky[0, 2:10, 30:60] = 1
    assert float(contact_prior(disp, sky)) == 0.0
    # a region below the minimum size
    small, regions = _with_box(disp, slice(24, 28), slice(10, 14), factor=0.5)  # 16 px
    assert 16 < CONTACT_MIN_PIXELS and float(contact_prior(small, regions)) == 0.0
    assert float(contact_prior(small, regions, min_pixels=16)) > 0
    empty = contact_prior(disp.requires_grad_(True), torch.zeros(1, H, W, dtype=torch.long))
    assert float(empty.detach()) == 0.0
    empty.backward()  # a zero with a graph, so that a loss can always sum it


def test_labels_are_per_image_in_a_batch():
    disp = _ground_disparity()
    a, ra = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 1.3)
    b, rb = _with_box(disp, slice(18, 28), slice(10, 20), factor=1 / 2.0)
    both = contact_prior(torch.cat([a, b]), torch.cat([ra, rb]))
    assert abs(float(both) - (math.log(1.3) + math.log(2.0)) / 2) < 1e-12


def test_connected_regions():
    pixels = torch.zeros(2, H, W, dtype=torch.bool)
    pixels[0, 2:8, 2:8] = True  # 36 px
    pixels[0, 20:26, 40:46] = True  # 36 px, apart
    pixels[0, 8, 8] = True  # touches the first block diagonally: 8-connected, the same region
    pixels[0, 30, 90:93] = True  # 3 px: dropped
    pixels[1, 10:15, 10:15] = True  # 25 px
    lab = connected_regions(pixels)
    assert lab.dtype == torch.long and tuple(lab.shape) == (2, H, W)
    assert sorted(int(v) for v in lab[0].unique()) == [0, 1, 2]
    assert int(lab[0, 8, 8]) == int(lab[0, 2, 2]) != int(lab[0, 20, 40])
    assert int(lab[0, 30, 91]) == 0
    assert sorted(int(v) for v in lab[1].unique()) == [0, 1] and int((lab[1] > 0).sum()) == 25
    assert int((connected_regions(pixels, min_pixels=26)[1] > 0).sum()) == 0
    with pytest.raises(ValueError, match="bool"):
        connected_regions(pixels.float())


def test_unexplained_pixels_and_mask_regions():
    err = torch.tensor([[[[0.1, 0.3, 0.2, 0.5]]]])
    ident = torch.tensor([[[[0.2, 0.3, 0.1, 0.9]]]])
    valid = torch.tensor([[[[1.0, 1.0, 1.0, 0.0]]]])
    assert unexplained_pixels(err, ident, valid).tolist() == [[[False, True, True, False]]]
    with pytest.raises(ValueError, match="same"):
        unexplained_pixels(err, ident[..., :2], valid)
    masks = torch.tensor([[[[0.9, 0.2, 0.6, 0.1]], [[0.8, 0.7, 0.1, 0.4]]]])  # (1, 2, 1, 4)
    assert mask_regions(masks).tolist() == [[[1, 2, 1, 0]]]


def test_refusals():
    disp = _ground_disparity()
    regions = torch.zeros(1, H, W, dtype=torch.long)
    with pytest.raises(ValueError, match=r"\(B, H, W\)"):
        contact_prior(disp, regions[:, :-1])
    with pytest.raises(ValueError, match="integer"):
        contact_prior(disp, regions.float())
    with pytest.raises(ValueError, match=">= 0"):
        contact_prior(disp, regions - 1)
    with pytest.raises(ValueError, match="positive and finite"):
        contact_prior(disp * 0, regions)
    with pytest.raises(ValueError, match="contact_prior applies to the sequence"):
        make_config("cpu_small", "stereo", weights={"contact_prior": 0.1})
    with pytest.raises(ValueError, match="auto_mask=True"):
        make_config("cpu_small", "seq_nomasks", weights={"contact_prior": 0.1}, auto_mask=False)
    with pytest.raises(ValueError, match="seq_masks' masks"):
        make_config("cpu_small", "seq_nomasks", weights={"contact_prior": 0.1}, contact_regions="object_masks")
    with pytest.raises(ValueError, match="photometric_upscale=1"):
        make_config("cpu_small", "seq_nomasks", weights={"contact_prior": 0.1}, photometric_upscale=2)
    with pytest.raises(ValueError, match="contact_regions must be one of"):
        make_config("cpu_small", "seq_nomasks", contact_regions="boxes")
    with pytest.raises(ValueError, match="contact_horizon must be one of"):
        make_config("cpu_small", "seq_nomasks", contact_horizon="sky")
    # the under-ground sweep needs the temporal camera motion, auto-masking and the networks' resolution
    for kw in ({"auto_mask_under_ground": True, "auto_mask": False},
               {"auto_mask_under_ground": True, "photometric_upscale": 2},
               {"contact_regions": "under_ground", "weights": {"contact_prior": 0.1}, "auto_mask": False}):
        with pytest.raises(ValueError, match="sequence variant, auto_mask=True and photometric_upscale=1"):
            make_config("cpu_small", "seq_nomasks", **kw)
    with pytest.raises(ValueError, match="auto_mask_under_ground sweeps"):
        make_config("cpu_small", "stereo", auto_mask_under_ground=True)


def _toy_batch():
    street = toy_street(3, H, W, seed=5)
    return {k: v.unsqueeze(0).double() for k, v in SequencePairs([street], H, W)[0].items()}


def test_the_loss_term_on_unexplained_pixels():
    batch = _toy_batch()
    depth = (1.0 / _ground_disparity()).clone()
    # the identity motion: a forward-moving camera's frames are then explained no better than
    # standing still wherever the scene moves, so the unexplained pixels are a real region set
    motion = helpers.camera_motion(torch.eye(4, dtype=torch.float64).unsqueeze(0), H, W)
    off = make_config("cpu_small", "seq_nomasks", height=H, width=W, min_reprojection=False, multi_scale=False)
    on = dataclasses.replace(off, weights=dataclasses.replace(off.weights, contact_prior=2.0))
    _, terms_off, _ = L.sfmnet_losses(off, batch, [depth], motion, auto_mask=True)
    total_on, terms_on, _ = L.sfmnet_losses(on, batch, [depth], motion, auto_mask=True)
    assert "contact_prior" not in terms_off
    # by hand: the pixels whose identity-warp error is not below the unwarped one (equal here,
    # the warp being the identity up to the sampler), in components
    from sfmbench.models.sfmnet.losses import photometric_error

    img_t, img_t1 = batch["image_t"], batch["image_t1"]
    geo = L.pair_geometry(depth, img_t1, batch["intr_n"], on, motion)
    err = photometric_error(img_t, geo.warped, on.ssim, on.ssim_alpha)
    ident = photometric_error(img_t, img_t1, on.ssim, on.ssim_alpha)
    regions = connected_regions(unexplained_pixels(err, ident, geo.valid))
    expected = float(contact_prior(1.0 / depth, regions))
    assert int(regions.max()) >= 1
    assert abs(terms_on["contact_prior"] - expected) < 1e-12
    total_plain, _, _ = L.sfmnet_losses(off, batch, [depth], motion, auto_mask=True)
    assert abs(float(total_on - total_plain) - 2.0 * expected) < 1e-9
    # before auto-masking starts there are no regions: the term is 0
    _, terms_early, _ = L.sfmnet_losses(on, batch, [depth], motion, auto_mask=False)
    assert terms_early["contact_prior"] == 0.0


def test_the_loss_term_with_the_horizon_of_the_camera_motion():
    batch = _toy_batch()
    depth = (1.0 / _ground_disparity()).clone()
    # the camera moves 0.5 m straight ahead (no pitch in the motion): its horizon is the image's
    # middle row, 15.5 (the toy's principal point), while the rendered ground's vanishes at row
    # 13.9, where the free fit puts it
    forward = torch.eye(4, dtype=torch.float64)
    forward[2, 3] = -0.5
    motion = helpers.camera_motion(forward.unsqueeze(0), H, W)
    base = make_config("cpu_small", "seq_nomasks", height=H, width=W, min_reprojection=False, multi_scale=False,
                       weights={"contact_prior": 1.0})
    held = dataclasses.replace(base, contact_horizon="camera_motion")
    _, terms_free, _ = L.sfmnet_losses(base, batch, [depth], motion, auto_mask=True)
    _, terms_held, _ = L.sfmnet_losses(held, batch, [depth], motion, auto_mask=True)
    horizon = horizon_row(forward.unsqueeze(0), batch["intr_n"], H)
    assert abs(float(horizon[0]) - 15.5) < 1e-6
    # by hand: the same regions as the free line's term, against the line held at row 15.5
    geo = L.pair_geometry(depth, batch["image_t1"], batch["intr_n"], held, motion)
    err = L.photometric_error(batch["image_t"], geo.warped, held.ssim, held.ssim_alpha)
    ident = L.photometric_error(batch["image_t"], batch["image_t1"], held.ssim, held.ssim_alpha)
    regions = connected_regions(unexplained_pixels(err, ident, geo.valid))
    assert int(regions.max()) >= 1
    line = ground_line_through(1.0 / depth, ground_rows(H), horizon)
    assert abs(terms_held["contact_prior"] - float(contact_prior(1.0 / depth, regions, line=line))) < 1e-12
    assert abs(terms_free["contact_prior"] - float(contact_prior(1.0 / depth, regions))) < 1e-12
    assert abs(terms_held["contact_prior"] - terms_free["contact_prior"]) > 1e-3


def _toy_sweep():
    """The toy street's pair, a seq_nomasks configuration, the sweep's image arguments, the true
    camera motion and the true depth."""
    batch = _toy_batch()
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W)
    return batch, cfg, (batch["image_t"], batch["image_t1"], batch["intr_n"], cfg), batch["cam1_from_cam0"], \
        batch["depth_t"]


def test_the_depth_sweep_finds_the_true_depth_scale():
    # the toy street under its true camera motion: with the true depth the best static factor
    # is 1 (log 0) at most pixels, and with the depth e^2 times too near it is e^2
    batch, cfg, args, known, depth = _toy_sweep()
    best_log, best, at_depth = L.static_depth_sweep(depth, *args, known_cam1_from_cam0=known)
    assert best_log.shape == best.shape == at_depth.shape == (1, H, W)
    ok = torch.isfinite(at_depth)
    assert float(ok.double().mean()) > 0.7
    assert float(best_log[ok].median()) == 0.0 and float((best_log[ok] == 0).double().mean()) > 0.5
    assert bool((best[ok] <= at_depth[ok]).all())
    # the error at factor 1 is the loss's own photometric error of that warp
    geo = L.pair_geometry(depth, batch["image_t1"], batch["intr_n"], cfg, known_cam1_from_cam0=known)
    own = L.photometric_error(batch["image_t"], geo.warped, cfg.ssim, cfg.ssim_alpha)[:, 0]
    torch.testing.assert_close(at_depth[ok], own[ok], atol=1e-12, rtol=0)
    assert bool((~ok == (geo.valid[:, 0] == 0)).all())
    too_near = depth * math.exp(-2.0)
    best_log, _, at_near = L.static_depth_sweep(too_near, *args, known_cam1_from_cam0=known)
    assert abs(float(best_log[torch.isfinite(at_near)].median()) - 2.0) < 1e-9
    # farther_static_pixels flags (nearly) none with the true depth and most with the too-near one
    assert float(L.farther_static_pixels(depth, *args, known_cam1_from_cam0=known).double().mean()) < 0.05
    near_ok = torch.isfinite(at_near)
    flagged = L.farther_static_pixels(too_near, *args, known_cam1_from_cam0=known)
    assert float(flagged[near_ok].double().mean()) > 0.6 and not bool(flagged[~near_ok].any())


def test_camera_only_drops_the_object_motions():
    cam = torch.eye(4, dtype=torch.float64).unsqueeze(0)
    cam[0, 2, 3] = -0.5
    plain = helpers.camera_motion(cam, H, W)
    assert L.camera_only(plain, (H, W)) is plain
    with_objects = dataclasses.replace(helpers.camera_motion(cam, H, W, k=2), masks=torch.ones(1, 2, H, W,
                                                                                                 dtype=torch.float64))
    only = L.camera_only(with_objects, (H, W))
    assert float(only.masks.abs().sum()) == 0.0 and only.masks.shape == (1, 2, H, W)
    mode = make_config("cpu_small", "seq_masks").pivot_mode
    torch.testing.assert_close(only.cam1_from_cam0(mode), with_objects.cam1_from_cam0(mode))
    assert only.obj_trans is with_objects.obj_trans  # the object motions stay, their masks are zero


def test_the_loss_term_on_unexplained_pixels_that_a_farther_static_point_explains():
    batch = _toy_batch()
    # the true camera motion with the depth e^2 times too near: most pixels are better explained
    # by a static point farther away, and many warp worse than standing still
    depth = batch["depth_t"] * math.exp(-2.0)
    motion = helpers.camera_motion(batch["cam1_from_cam0"], H, W)
    base = make_config("cpu_small", "seq_nomasks", height=H, width=W, min_reprojection=False, multi_scale=False,
                       weights={"contact_prior": 1.0})
    far = dataclasses.replace(base, contact_regions="unexplained_far")
    _, terms_all, _ = L.sfmnet_losses(base, batch, [depth], motion, auto_mask=True)
    _, terms_far, _ = L.sfmnet_losses(far, batch, [depth], motion, auto_mask=True)
    geo = L.pair_geometry(depth, batch["image_t1"], batch["intr_n"], far, motion)
    err = L.photometric_error(batch["image_t"], geo.warped, far.ssim, far.ssim_alpha)
    ident = L.photometric_error(batch["image_t"], batch["image_t1"], far.ssim, far.ssim_alpha)
    unexplained = unexplained_pixels(err, ident, geo.valid)
    farther = L.farther_static_pixels(depth, batch["image_t"], batch["image_t1"], batch["intr_n"], far, motion)
    regions = connected_regions(unexplained & farther)
    assert int(regions.max()) >= 1
    assert int((regions > 0).sum()) < int((connected_regions(unexplained) > 0).sum())
    assert abs(terms_far["contact_prior"] - float(contact_prior(1.0 / depth, regions))) < 1e-12
    assert abs(terms_all["contact_prior"] - float(contact_prior(1.0 / depth, connected_regions(unexplained)))) < 1e-12


def test_a_static_scene_is_never_under_its_ground_and_what_moves_with_the_camera_is():
    # the toy street under its true camera motion with its true depth: a static scene, (nearly)
    # nothing stands behind its ground (18 pixels of 3072, near the horizon, where the ground
    # moves a fraction of a pixel; with a parallax floor of 1 px one is left)
    batch, cfg, args, known, depth = _toy_sweep()
    static = L.under_ground_static_pixels(depth, *args, known)
    assert float(static.double().mean()) < 0.01
    floored = L.under_ground_static_pixels(depth, *args, known, min_parallax_px=1.0)
    assert bool((floored <= static).all()) and int(floored.sum()) < int(static.sum())
    # a sweep the caller has already is used as it is: the same flags, and a different sweep changes them
    sweep = L.static_depth_sweep(depth, *args, known_cam1_from_cam0=known)
    assert torch.equal(L.under_ground_static_pixels(depth, *args, known, sweep=sweep), static)
    at_infinity = (torch.full_like(sweep[0], math.log(L.DEPTH_SWEEP_INFINITY)), sweep[1] * 0.0, sweep[2])
    everywhere = L.under_ground_static_pixels(depth, *args, known, sweep=at_infinity)
    assert int(everywhere.sum()) > 10 * int(static.sum())
    # a patch e^1.25 times nearer than the truth: the sweep finds its true depth there, which
    # farther_static_pixels flags, but which lies in front of the ground, so this does not where
    # the ground has a pixel of parallax (inside the patch; at its lower edge the SSIM windows see
    # both depths)
    patch = depth.clone()
    patch[..., 18:25, 20:40] *= math.exp(-1.25)
    farther = L.farther_static_pixels(patch, *args, known_cam1_from_cam0=known)
    assert float(farther[0, 18:23, 21:39].double().mean()) > 0.7
    in_patch = L.under_ground_static_pixels(patch, *args, known, min_parallax_px=1.0)[0, 18:23, 21:39]
    assert not bool(in_patch.any())
    # a patch of the road that moves with the camera (frame t+1 shows it where frame t does): its
    # best static explanation is the point at infinity, under the ground of its rows
    lead = dict(batch)
    source = batch["image_t1"].clone()
    source[..., 20:28, 30:60] = batch["image_t"][..., 20:28, 30:60]
    lead["image_t1"] = source
    flagged = L.under_ground_static_pixels(depth, lead["image_t"], source, batch["intr_n"], cfg, known)
    inside = torch.zeros(1, H, W, dtype=torch.bool)
    inside[0, 21:27, 32:58] = True  # its inside (the SSIM windows at its border see both)
    around = torch.ones(1, H, W, dtype=torch.bool)
    around[0, 18:30, 28:62] = False  # away from the patch and the SSIM windows over its border
    assert float(flagged[inside].double().mean()) > 0.8
    assert float(flagged[around].double().mean()) < 0.01
    assert flagged.shape == (1, H, W) and flagged.dtype == torch.bool

    # in the loss: the contact prior's regions are those pixels' components
    motion = helpers.camera_motion(known, H, W)
    plain = make_config("cpu_small", "seq_nomasks", height=H, width=W, min_reprojection=False, multi_scale=False)
    contact = dataclasses.replace(plain, contact_regions="under_ground",
                                  weights=dataclasses.replace(plain.weights, contact_prior=1.0))
    _, t_contact, _ = L.sfmnet_losses(contact, lead, [depth], motion, auto_mask=True)
    regions = connected_regions(flagged)
    assert int(regions.max()) >= 1
    assert abs(t_contact["contact_prior"] - float(contact_prior(1.0 / depth, regions))) < 1e-12
    _, t_early, _ = L.sfmnet_losses(contact, lead, [depth], motion, auto_mask=False)
    assert t_early["contact_prior"] == 0.0  # before auto-masking starts there are no regions


def test_auto_mask_under_ground_drops_the_flagged_pixels_at_every_scale(monkeypatch):
    # the flags replaced by a known block (the lead patch above is auto-masked already: its warp is
    # no better than standing still), to check the wiring: the input scale drops the block, the
    # coarser scales every pixel that pools any of it
    batch = _toy_batch()
    depth = batch["depth_t"]
    motion = helpers.camera_motion(batch["cam1_from_cam0"], H, W)
    block = torch.zeros(1, H, W, dtype=torch.bool)
    block[0, 20:27, 10:41] = True
    monkeypatch.setattr(L, "under_ground_static_pixels", lambda *args, **kw: block)
    plain = make_config("cpu_small", "seq_nomasks", height=H, width=W, min_reprojection=False, multi_scale=False)
    drop = dataclasses.replace(plain, auto_mask_under_ground=True)
    _, t_plain, _ = L.sfmnet_losses(plain, batch, [depth], motion, auto_mask=True)
    _, t_drop, _ = L.sfmnet_losses(drop, batch, [depth], motion, auto_mask=True)
    err, valid = helpers.pooled_photometric(batch, depth, plain, motion, 1)
    ident = L.photometric_error(batch["image_t"], batch["image_t1"], plain.ssim, plain.ssim_alpha)
    kept = valid * (err < ident + L.AUTO_MASK_TIE_BREAK).to(err.dtype)
    assert abs(t_plain["photometric"] - float(L.masked_mean(err, kept))) < 1e-12
    expected = float(L.masked_mean(err, kept * (~block)[:, None].to(err.dtype)))
    assert abs(t_drop["photometric"] - expected) < 1e-12 and abs(expected - float(t_plain["photometric"])) > 1e-4
    # before auto-masking starts nothing is dropped
    _, t_early, _ = L.sfmnet_losses(drop, batch, [depth], motion, auto_mask=False)
    _, t_early_plain, _ = L.sfmnet_losses(plain, batch, [depth], motion, auto_mask=False)
    assert t_early["photometric"] == t_early_plain["photometric"]
    # at scale 1 (2 x 2 pooling) the block covers rows 10-13 and columns 5-20 of the 16 x 48 map
    two = [F.avg_pool2d(depth, 2)]  # a depth map for scale 1
    pooled = F.adaptive_max_pool2d(block[:, None].double(), (H // 2, W // 2))[:, 0] > 0
    assert pooled[0].nonzero()[:, 0].unique().tolist() == [10, 11, 12, 13]
    assert pooled[0].nonzero()[:, 1].unique().tolist() == list(range(5, 21))
    multi = dataclasses.replace(drop, multi_scale=True, num_scales=2)
    multi_plain = dataclasses.replace(plain, multi_scale=True, num_scales=2)
    _, t_m, _ = L.sfmnet_losses(multi, batch, [depth, *two], motion, auto_mask=True)
    _, t_mp, _ = L.sfmnet_losses(multi_plain, batch, [depth, *two], motion, auto_mask=True)
    err1, valid1 = helpers.pooled_photometric(batch, two[0], plain, motion, 2)
    t1, t11 = F.avg_pool2d(batch["image_t"], 2), F.avg_pool2d(batch["image_t1"], 2)
    ident1 = L.photometric_error(t1, t11, plain.ssim, plain.ssim_alpha)
    kept1 = valid1 * (err1 < ident1 + L.AUTO_MASK_TIE_BREAK).to(err1.dtype)
    scale1 = float(L.masked_mean(err1, kept1 * (~pooled)[:, None].to(err1.dtype)))
    assert abs(t_m["photometric"] - (expected + scale1) / 2) < 1e-12
    assert abs(t_m["photometric"] - t_mp["photometric"]) > 1e-4
