"""The flat-ground bound (``ground_bound``): the ground line fitted to a rendered flat ground, the
bound's value and gradient by hand, its scale invariance, the refusals, and the loss term; the
horizon of a camera motion and the ground line held at it (``contact_horizon``); which pixels lie
under the ground (``under_ground``)."""
from __future__ import annotations

import math

import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.ground import (
    GROUND_MARGIN,
    ground_bound,
    ground_disparity_fit,
    ground_line,
    ground_line_through,
    ground_rows,
    horizon_row,
    under_ground,
)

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


PITCH_DEG = 2.0


def _motion_along_the_ground(distance_m: float, yaw_deg: float = 0.0, pitch_deg: float = PITCH_DEG) -> torch.Tensor:
    """(4, 4) float64 cam1_from_cam0 of a camera pitched as :func:`_ground_disparity` whose centre
    moves ``distance_m`` along the ground (perpendicular to its normal (0, cos theta, sin theta)
    in camera coordinates), turning by ``yaw_deg`` about its y axis: [R | -R c]."""
    th, ya = math.radians(pitch_deg), math.radians(yaw_deg)
    c = distance_m * torch.tensor([0.0, -math.sin(th), math.cos(th)], dtype=torch.float64)
    rot = torch.tensor([[math.cos(ya), 0.0, math.sin(ya)], [0.0, 1.0, 0.0], [-math.sin(ya), 0.0, math.cos(ya)]],
                       dtype=torch.float64)
    out = torch.eye(4, dtype=torch.float64)
    out[:3, :3], out[:3, 3] = rot, -rot @ c
    return out


def test_the_horizon_of_a_camera_moving_along_the_ground_is_where_the_ground_vanishes():
    th = math.radians(PITCH_DEG)
    expected = H * (INTR[1] - INTR[3] * math.tan(th))  # r = -tan(theta): (r cos + sin) / h = 0
    motions = torch.stack([_motion_along_the_ground(1.2), _motion_along_the_ground(0.7, yaw_deg=3.0),
                           _motion_along_the_ground(-0.5),  # backwards: the focus of contraction, same row
                           torch.eye(4, dtype=torch.float64)])  # standing still: no horizon
    sideways = torch.eye(4, dtype=torch.float64)
    sideways[:3, 3] = torch.tensor([-1.0, 0.0, -0.2])  # mostly sideways: |c_z| < half |c|
    motions = torch.cat([motions, sideways[None]])
    intr = torch.tensor(INTR, dtype=torch.float64).expand(5, 4)
    rows = horizon_row(motions, intr, H)
    torch.testing.assert_close(rows[:3], torch.full((3,), expected, dtype=torch.float64), atol=1e-12, rtol=0)
    assert torch.isnan(rows[3:]).all()
    # the rendered ground's disparity is 0 there (13.9 rows from the top)
    r = (expected / H - INTR[1]) / INTR[3]
    assert abs(r * math.cos(th) + math.sin(th)) < 1e-15 and 13.8 < expected < 14.0
    with pytest.raises(ValueError, match=r"\(B, 4, 4\)"):
        horizon_row(motions[:, :3], intr, H)
    with pytest.raises(ValueError, match=r"\(B, 4\)"):
        horizon_row(motions, intr[:2], H)


def test_the_ground_line_held_at_the_horizon():
    disp = _ground_disparity()
    rows = ground_rows(H)
    true_horizon = H * (INTR[1] - INTR[3] * math.tan(math.radians(PITCH_DEG)))
    # at the true horizon the held line is the ground's, as the free fit is, objects in front or not
    with_objects = disp.clone()
    with_objects[..., :, :27] *= 1.8
    for d in (disp, with_objects):
        held = ground_line_through(d, rows, torch.tensor([true_horizon], dtype=torch.float64))
        torch.testing.assert_close(held, ground_line(disp, rows), atol=1e-12, rtol=0)
    # a horizon 3 rows lower: the line crosses 0 there, its slope the least-squares fit through it
    # (sum q (v - v_h) / sum (v - v_h)^2 over the fitted rows), and a depth scaled by 2 only
    # scales the slope: the network cannot move the horizon by bending its road
    low = true_horizon + 3.0
    a, b = ground_line_through(disp, rows, torch.tensor([low], dtype=torch.float64))[0]
    v = torch.arange(H - rows, H, dtype=torch.float64)
    q = disp[0, 0, H - rows:, 0]
    torch.testing.assert_close(a, (q * (v - low)).sum() / ((v - low) ** 2).sum(), atol=1e-12, rtol=0)
    assert abs(float(a * low + b)) < 1e-12
    a2, b2 = ground_line_through(2.0 * disp, rows, torch.tensor([low], dtype=torch.float64))[0]
    torch.testing.assert_close(torch.stack([a2, b2]), 2.0 * torch.stack([a, b]), atol=1e-12, rtol=0)
    # no horizon (NaN): the free fit stands
    both = torch.cat([disp, disp])
    out = ground_line_through(both, rows, torch.tensor([low, float("nan")], dtype=torch.float64))
    torch.testing.assert_close(out[1], ground_line(disp, rows)[0], atol=1e-12, rtol=0)
    torch.testing.assert_close(out[0], torch.stack([a, b]), atol=1e-12, rtol=0)
    with pytest.raises(ValueError, match=r"horizon must be \(B,\)"):
        ground_line_through(disp, rows, torch.tensor([low, low]))
    with pytest.raises(ValueError, match="rows"):
        ground_line_through(disp, H + 1, torch.tensor([low]))


def test_under_ground_flags_what_lies_beyond_the_ground_of_its_row_below_the_horizon():
    disp = _ground_disparity()
    rows = ground_rows(H)
    line = ground_line(disp, rows)
    horizon = float(-line[0, 1] / line[0, 0])
    assert 13.8 < horizon < 14.0  # the rendered ground vanishes there
    nan = torch.tensor([float("nan")], dtype=torch.float64)
    # the ground itself and anything in front of it: nothing
    assert not bool(under_ground(disp, line, nan).any())
    assert not bool(under_ground(1.5 * disp, line, nan).any())
    # within the margin (0.95 x the ground's disparity) nothing either; a patch at 0.8 x its row's
    # ground disparity (1.25 x farther) in rows 26-28: flagged, and the far sky above the horizon
    # (1e-6, above the line's negative values there) is not
    assert not bool(under_ground(0.95 * disp, line, nan).any())
    assert bool(under_ground(0.95 * disp, line, nan, margin=0.0)[:, 16:].all())
    far = disp.clone()
    far[0, 0, 26:29, 40:50] *= 0.8
    far[0, 0, :10, :] = 1e-6
    flagged = under_ground(far, line, nan)
    expected = torch.zeros(1, H, W, dtype=torch.bool)
    expected[0, 26:29, 40:50] = True
    assert torch.equal(flagged, expected)
    # rows within min_rows of the horizon do not count (a ray there meets the ground at any depth):
    # a patch pushed away in rows 14-17 counts from row 16 on (> 13.9 + 2), or from 18 with 4
    near_horizon = disp.clone()
    near_horizon[0, 0, 14:18, 0:5] *= 0.5
    got = under_ground(near_horizon, line, nan)
    assert got[0, :, 0].nonzero().flatten().tolist() == [16, 17]
    assert not bool(under_ground(near_horizon, line, nan, min_rows=4).any())
    # a given horizon stands in for the line's own zero row (the held line of contact_horizon)
    assert under_ground(near_horizon, line, torch.tensor([11.5], dtype=torch.float64))[0, :, 0] \
        .nonzero().flatten().tolist() == [14, 15, 16, 17]
    # a point at infinity (disparity 0) below the horizon is under the ground; shapes are checked
    inf = disp.clone()
    inf[0, 0, 30, 7] = 0.0
    assert under_ground(inf, line, nan).nonzero().tolist() == [[0, 30, 7]]
    with pytest.raises(ValueError, match=r"line \(B, 2\)"):
        under_ground(disp, line[:, :1], nan)
    with pytest.raises(ValueError, match=r"horizon \(B,\)"):
        under_ground(disp, line, torch.tensor([1.0, 2.0]))
    with pytest.raises(ValueError, match="margin"):
        under_ground(disp, line, nan, margin=1.0)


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
    disp = _ground_disparity()
    disp[0, 0, H - 1, 10:14] *= 0.5
    total_off, terms_off, total_on, terms_on, _, _ = helpers.losses_with_term("ground_bound", 2.0, 1.0 / disp, H, W)
    assert "ground_bound" not in terms_off
    expected = float(ground_bound(disp))
    assert expected > 0 and abs(terms_on["ground_bound"] - expected) < 1e-12
    assert abs(float(total_on - total_off) - 2.0 * expected) < 1e-9
    assert make_config("cpu_small", "seq_nomasks").weights.ground_bound == 0.0  # off in the presets
