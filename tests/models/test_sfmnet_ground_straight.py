"""The straight-ground prior (``ground_straight``): zero on a rendered flat ground held at its
vanishing row, a bent road by hand with its gradient, scale invariance, the rows and images that
do not count, the refusals, and the loss term."""
from __future__ import annotations

import dataclasses
import math

import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.ground import ground_straightness, horizon_row

H, W = 32, 96  # the toy street's size (the loss term's test needs a multiple of 16 rows)
INTR = (0.5, 0.5, 0.6, 1.9)  # cx, cy, fx, fy (normalised)


def _flat_ground(pitch_deg: float = 2.0, height_m: float = 1.5) -> tuple[torch.Tensor, float]:
    """(1, 1, H, W) float64 disparity of a flat ground under a camera without roll, a far sky
    (1e-3) above its horizon, and the horizon's row: 1 / Z = (r cos theta + sin theta) / h is 0
    at r = -tan theta, row v = H (c_y + f_y r)."""
    th = math.radians(pitch_deg)
    v = torch.arange(H, dtype=torch.float64)
    r = (v / H - INTR[1]) / INTR[3]
    disp = ((r * math.cos(th) + math.sin(th)) / height_m).clamp_min(1e-3)
    return disp.view(1, 1, H, 1).expand(1, 1, H, W).clone(), H * (INTR[1] - INTR[3] * math.tan(th))


def _rows(values: list[float], height: int = 10, width: int = 3) -> torch.Tensor:
    """(1, 1, height, width) float64: the lowest len(values) rows constant at ``values`` (top to
    bottom), the rows above at 1."""
    disp = torch.ones(1, 1, height, width, dtype=torch.float64)
    disp[0, 0, height - len(values):] = torch.tensor(values, dtype=torch.float64).view(-1, 1)
    return disp


def test_a_flat_ground_held_at_its_horizon_is_straight():
    disp, v_h = _flat_ground()
    assert abs(float(ground_straightness(disp, torch.tensor([v_h], dtype=torch.float64)))) < 1e-12
    # held at a wrong horizon, the same road bends away from the line
    assert float(ground_straightness(disp, torch.tensor([v_h - 4.0], dtype=torch.float64))) > 0.01


def test_a_bent_road_by_hand_and_its_gradient():
    # 10 rows: the lowest round(0.4 x 10) = 4 (rows 6..9) used; horizon at row 2, so v - v_h = 4..7.
    # The line held there through q = (4, 5, 6, 9): a = sum q dv / sum dv^2 = 140 / 126 = 10 / 9,
    # g = (40, 50, 60, 70) / 9; |log q / g| = log(10 / 9) for the first three rows, log(81 / 70) for
    # the last, all four rows more than 2 below the horizon
    disp = _rows([4.0, 5.0, 6.0, 9.0]).requires_grad_(True)
    horizon = torch.tensor([2.0], dtype=torch.float64)
    value = ground_straightness(disp, horizon)
    expected = (3 * math.log(10 / 9) + math.log(81 / 70)) / 4
    assert abs(float(value.detach()) - expected) < 1e-12
    value.backward()
    # d/dq(v) of |log q - log g| / 4 (g held) = sign / (4 q): q < g in the first three rows, q > g in
    # the last; the row's gradient lands on the pixels its quantile takes, nothing above those rows
    row_grad = disp.grad[0, 0].sum(dim=1)
    torch.testing.assert_close(row_grad[6:], torch.tensor([-1 / 16, -1 / 20, -1 / 24, 1 / 36], dtype=torch.float64))
    assert float(disp.grad[0, 0, :6].abs().max()) == 0.0


def test_straight_road_rows_are_zero_and_the_term_is_scale_free():
    straight = _rows([4.0, 5.0, 6.0, 7.0])  # q = v - 2: a line through the horizon at row 2
    horizon = torch.tensor([2.0], dtype=torch.float64)
    assert abs(float(ground_straightness(straight, horizon))) < 1e-12
    bent = _rows([4.0, 5.0, 6.0, 9.0])
    assert abs(float(ground_straightness(bent * 7.3, horizon)) - float(ground_straightness(bent, horizon))) < 1e-12


def test_rows_near_the_horizon_and_images_without_one_do_not_count():
    # horizon at row 5: only rows 8 and 9 lie more than 2 rows below it; the line through row 5
    # fitted to all four rows' quantiles (dv = 1..4, q = 3, 4, 3, 4): a = 36 / 30 = 1.2, g(8) = 3.6,
    # g(9) = 4.8, both rows 1.2 x under it (rows 6 and 7, over it, do not count)
    disp = _rows([3.0, 4.0, 3.0, 4.0])
    value = ground_straightness(disp, torch.tensor([5.0], dtype=torch.float64))
    assert abs(float(value) - math.log(1.2)) < 1e-12
    # a batch: the image without a horizon (NaN: the camera barely moves forward) does not count
    both = torch.cat([_rows([4.0, 5.0, 6.0, 9.0]), _rows([1.0, 1.0, 1.0, 50.0])])
    alone = ground_straightness(_rows([4.0, 5.0, 6.0, 9.0]), torch.tensor([2.0], dtype=torch.float64))
    pair = ground_straightness(both, torch.tensor([2.0, float("nan")], dtype=torch.float64))
    assert abs(float(pair) - float(alone)) < 1e-12
    # no image with a horizon: 0, with a graph
    none = ground_straightness(_rows([4.0, 5.0, 6.0, 9.0]).requires_grad_(True),
                               torch.tensor([float("nan")], dtype=torch.float64))
    assert float(none.detach()) == 0.0 and none.requires_grad


def test_refusals():
    horizon = torch.tensor([2.0], dtype=torch.float64)
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        ground_straightness(torch.ones(1, 2, 10, 3), horizon)
    with pytest.raises(ValueError, match="positive and finite"):
        ground_straightness(torch.zeros(1, 1, 10, 3), horizon)
    with pytest.raises(ValueError, match="positive and finite"):
        ground_straightness(torch.full((1, 1, 10, 3), float("nan")), horizon)
    with pytest.raises(ValueError, match=r"horizon must be \(B,\)"):
        ground_straightness(torch.ones(2, 1, 10, 3), horizon)
    with pytest.raises(ValueError, match="quantile"):
        ground_straightness(torch.ones(1, 1, 10, 3), horizon, quantile=1.5)


def test_the_loss_term_and_the_configuration():
    disp, _ = _flat_ground()
    disp = disp ** 0.75  # a depth range compressed in log bends the road
    total_off, terms_off, total_on, terms_on, batch, motion = helpers.losses_with_term("ground_straight", 2.0,
                                                                                      1.0 / disp, H, W)
    seq = make_config("cpu_small", "seq_nomasks")
    assert "ground_straight" not in terms_off
    # the loss holds the line at the horizon of the pair's camera motion
    horizon = horizon_row(motion.cam1_from_cam0(seq.pivot_mode), batch["intr_n"], H)
    expected = float(ground_straightness(disp, horizon))
    assert expected > 0 and abs(terms_on["ground_straight"] - expected) < 1e-12
    assert abs(float(total_on - total_off) - 2.0 * expected) < 1e-9
    assert seq.weights.ground_straight == 0.0  # off in the presets
    with pytest.raises(ValueError, match="sequence variants"):
        base = make_config("cpu_small", "stereo")
        dataclasses.replace(base, weights=dataclasses.replace(base.weights, ground_straight=1.0))
