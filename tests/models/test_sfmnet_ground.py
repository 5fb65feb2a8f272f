"""The flat-ground bound (``ground_bound``): the ground line fitted to a rendered flat ground, the
bound's value and gradient by hand, its scale invariance, the refusals, and the loss term."""
from __future__ import annotations

import dataclasses
import math

import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.models.sfmnet import losses as L
from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.data import SequencePairs
from sfmbench.models.sfmnet.ground import GROUND_MARGIN, ground_bound, ground_disparity_fit, ground_rows
from sfmbench.models.sfmnet.toy_scene import toy_street

H, W = 32, 96  # the toy street's size (the loss term's test needs a multiple of 16 rows)
INTR = (0.5, 0.5, 0.6, 1.9)  # cx, cy, fx, fy (normalised)


def _ground_disparity(height_m: float = 1.5, pitch_deg: float = 2.0) -> torch.Tensor:
    """(1, 1, H, W) float64 disparity of a flat ground seen by a camera without roll at that
    height and pitch: 1 / Z = (r cos theta + sin theta) / h, r the ray's row coordinate; above
    the horizon a far sky at 1e-3 (the lowest 13 rows used are all ground)."""
    th = math.radians(pitch_deg)
    v = torch.arange(H, dtype=torch.float64)
    r = (v / H - INTR[1]) / INTR[3]
    disp = ((r * math.cos(th) + math.sin(th)) / height_m).clamp_min(1e-3)
    return disp.view(1, 1, H, 1).expand(1, 1, H, W).clone()


def test_rows_used():
    assert ground_rows(64) == 26 and ground_rows(20) == 8 and ground_rows(3) == 2
    assert ground_rows(10, 1.0) == 10
    with pytest.raises(ValueError):
        ground_rows(10, 0.0)


def test_the_fit_recovers_a_flat_ground_with_objects_in_front():
    disp = _ground_disparity()
    rows = ground_rows(H)
    torch.testing.assert_close(ground_disparity_fit(disp, rows)[0], disp[0, 0, H - rows:, 0], atol=1e-12, rtol=0)
    # objects standing on the ground occlude it with nearer points (larger disparity): with
    # 28 % of every lower row covered the 0.3 quantile is still the ground's
    with_objects = disp.clone()
    with_objects[..., :, :27] *= 1.8  # 27 of 96 columns
    torch.testing.assert_close(ground_disparity_fit(with_objects, rows), ground_disparity_fit(disp, rows),
                               atol=1e-12, rtol=0)
    assert float(ground_bound(with_objects)) == 0.0  # nothing lies under the ground
    assert float(ground_bound(disp)) == 0.0


def test_the_fit_is_a_least_squares_line_through_the_row_quantiles():
    # rows with quantiles 1, 2, 4 (a bent profile): the line through (0, 1), (1, 2), (2, 4)
    # by least squares is 0.8333 + 1.5 v (v centred on the middle row: 2.3333 + 1.5 (v - 1))
    disp = torch.tensor([1.0, 2.0, 4.0], dtype=torch.float64).view(1, 1, 3, 1).expand(1, 1, 3, 4)
    fit = ground_disparity_fit(disp, 3)[0]
    torch.testing.assert_close(fit, torch.tensor([7 / 3 - 1.5, 7 / 3, 7 / 3 + 1.5], dtype=torch.float64))


def test_the_bound_by_hand_and_its_gradient():
    rows = ground_rows(H)
    base = _ground_disparity()
    # a vehicle pushed too far: 4 pixels of the lowest row at half the ground's disparity
    # (twice the ground's depth), 4 pixels a row higher at 0.95 of it (within the margin)
    pushed = base.clone()
    pushed[0, 0, H - 1, 20:24] *= 0.5
    pushed[0, 0, H - 2, 20:24] *= 0.95
    pushed.requires_grad_(True)
    g_low = float(base[0, 0, H - 1, 0])
    value = ground_bound(pushed)
    # the fit is unchanged (the 0.3 quantile of each row is still the ground), so only the
    # 4 half-disparity pixels count: 1 - 0.5 g / (0.9 g) each, over the rows x W pixels
    expected = 4 * (1.0 - 0.5 / (1.0 - GROUND_MARGIN)) / (rows * W)
    assert abs(float(value.detach()) - expected) < 1e-12
    value.backward()
    grad = pushed.grad[0, 0]
    # d/d disp of (1 - disp / (0.9 g)) / N = -1 / (0.9 g N) on the 4 pixels, 0 elsewhere
    torch.testing.assert_close(grad[H - 1, 20:24], torch.full((4,), -1.0 / ((1 - GROUND_MARGIN) * g_low * rows * W),
                                                              dtype=torch.float64), atol=1e-12, rtol=1e-9)
    grad_elsewhere = grad.clone()
    grad_elsewhere[H - 1, 20:24] = 0
    assert float(grad_elsewhere.abs().max()) == 0.0  # no gradient through the fit, none above the rows


def test_the_bound_is_scale_free():
    disp = _ground_disparity()
    disp[0, 0, H - 3:, 5:8] *= 0.4
    a = float(ground_bound(disp))
    assert a > 0
    assert abs(float(ground_bound(disp * 7.3)) - a) < 1e-12


def test_rows_where_the_fitted_line_is_not_positive_do_not_count():
    # 13 rows used; the lowest row's disparity 1, the others 1e-3: the least-squares line is
    # negative in the upper used rows (above its horizon), positive in the lower ones
    disp = torch.full((1, 1, H, W), 1e-3, dtype=torch.float64)
    disp[0, 0, H - 1] = 1.0
    rows = ground_rows(H)
    fit = ground_disparity_fit(disp, rows)[0]
    assert bool((fit <= 0).any()) and bool((fit > 0).any())
    counted = fit > 0
    low = disp[0, 0, H - rows:]
    short = torch.relu(1 - low / ((1 - GROUND_MARGIN) * fit[:, None]))[counted]
    assert abs(float(ground_bound(disp)) - float(short.mean())) < 1e-12
    assert float(ground_bound(disp)) > 0  # the 1e-3 rows below the line's horizon count


def test_refusals():
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        ground_bound(torch.ones(1, 2, H, W))
    with pytest.raises(ValueError, match="positive and finite"):
        ground_bound(torch.zeros(1, 1, H, W))
    with pytest.raises(ValueError, match="positive and finite"):
        ground_bound(torch.full((1, 1, H, W), float("nan")))
    with pytest.raises(ValueError, match="at least 2 image rows"):
        ground_bound(torch.ones(1, 1, 1, W))
    with pytest.raises(ValueError, match="margin"):
        ground_bound(torch.ones(1, 1, H, W), margin=1.0)
    with pytest.raises(ValueError, match="rows"):
        ground_disparity_fit(torch.ones(1, 1, H, W), H + 1)


def test_the_loss_term():
    street = toy_street(3, H, W, seed=5)
    batch = {k: v.unsqueeze(0).double() for k, v in SequencePairs([street], H, W)[0].items()}
    disp = _ground_disparity()
    disp[0, 0, H - 1, 10:14] *= 0.5
    depth = 1.0 / disp
    motion = helpers.camera_motion(batch["cam1_from_cam0"], H, W)
    off = make_config("cpu_small", "seq_nomasks", height=H, width=W, min_reprojection=False, auto_mask=False,
                      multi_scale=False)
    on = dataclasses.replace(off, weights=dataclasses.replace(off.weights, ground_bound=2.0))
    total_off, terms_off, _ = L.sfmnet_losses(off, batch, [depth], motion)
    total_on, terms_on, _ = L.sfmnet_losses(on, batch, [depth], motion)
    assert "ground_bound" not in terms_off
    expected = float(ground_bound(disp))
    assert expected > 0 and abs(terms_on["ground_bound"] - expected) < 1e-12
    assert abs(float(total_on - total_off) - 2.0 * expected) < 1e-9
    assert make_config("cpu_small", "seq_nomasks").weights.ground_bound == 0.0  # off in the presets
