"""The upright-faces prior (``upright_faces``): which pixels stand up from the ground
(``lifted_pixels``), the term's value and one-sided gradient by hand, zero on a flat ground with
upright boxes, occlusion edges and rows near the horizon left alone, scale invariance, the
refusals, and the loss term."""
from __future__ import annotations

import dataclasses
import math

import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.ground import ground_line_through, ground_rows, horizon_row
from sfmbench.models.sfmnet.upright import UPRIGHT_MIN_ROWS, lifted_pixels, upright_faces

H, W = 32, 96
HORIZON = 8.0  # the ground line's zero row in the hand-made maps below
LINE = torch.tensor([[0.01, -0.01 * HORIZON]], dtype=torch.float64)  # g(v) = 0.01 (v - 8), disparity 1 / m


def _ground() -> torch.Tensor:
    """(1, 1, H, W) float64 disparity of the ground line above; far sky (1e-3) above the horizon."""
    v = torch.arange(H, dtype=torch.float64)
    return (0.01 * (v - HORIZON)).clamp_min(1e-3).view(1, 1, H, 1).expand(1, 1, H, W).clone()


def _with_box(disp: torch.Tensor, bottom: int, top: int, cols: slice, depth_m: float) -> torch.Tensor:
    """An upright face at ``depth_m`` over rows top..bottom (inclusive) and columns ``cols``,
    standing on the ground: its bottom row's ground is at that depth (bottom = 8 + 100 / depth)."""
    out = disp.clone()
    out[0, 0, top:bottom + 1, cols] = 1.0 / depth_m
    return out


NO_HORIZON = torch.tensor([float("nan")], dtype=torch.float64)


def test_lifted_pixels_are_those_nearer_than_the_ground_of_their_row():
    disp = _ground()
    assert not lifted_pixels(disp, LINE, NO_HORIZON).any()  # the ground itself has lift 0
    # a face at 5 m over rows 16..28 (its contact row 28 = 8 + 100 / 5): in row v its lift is
    # log(0.2 / (0.01 (v - 8))) = log(20 / (v - 8)) >= 0.2 for v - 8 <= 16.37, i.e. rows <= 24
    box = _with_box(disp, 28, 16, slice(10, 20), 5.0)
    lifted = lifted_pixels(box, LINE, NO_HORIZON)
    rows = torch.nonzero(lifted[0, :, 12]).flatten().tolist()
    assert rows == list(range(16, 25))
    assert not lifted[0, :, 30].any()  # the ground beside it
    # rows up to UPRIGHT_MIN_ROWS below the horizon never count (near it any depth is "on the ground")
    box_high = _with_box(disp, 28, 0, slice(10, 20), 5.0)
    rows_high = torch.nonzero(lifted_pixels(box_high, LINE, NO_HORIZON)[0, :, 12]).flatten().tolist()
    assert rows_high[0] == int(HORIZON + UPRIGHT_MIN_ROWS) + 1
    # a given horizon overrides the line's zero row
    rows_held = torch.nonzero(lifted_pixels(box_high, LINE, torch.tensor([12.0], dtype=torch.float64))[0, :, 12])
    assert int(rows_held.min()) == 15


def test_a_flat_ground_with_upright_faces_costs_nothing():
    disp = _with_box(_with_box(_ground(), 28, 12, slice(10, 20), 5.0), 18, 11, slice(50, 70), 10.0)
    assert lifted_pixels(disp, LINE, NO_HORIZON).sum() > 100  # the faces are lifted, yet upright
    assert float(upright_faces(disp, LINE, NO_HORIZON)) == 0.0


def test_a_leaning_face_by_hand():
    # one column: a face at 5 m over rows 20..24 that leans back upward by 0.05 in log disparity
    # a row (row 24 at 0.2, row 23 at 0.2 e^-0.05, ...): every pixel is lifted (lift >= 0.2 down
    # to 0.2 e^-0.2 at row 20, whose ground is 0.12: log(0.1637 / 0.12) = 0.31), so the 4 pairs
    # (20, 21) .. (23, 24) count, each with |step| = 0.05: the term is 0.05
    disp = _ground()[..., :1].clone()
    for k, v in enumerate(range(24, 19, -1)):
        disp[0, 0, v, 0] = 0.2 * math.exp(-0.05 * k)
    disp.requires_grad_(True)
    value = upright_faces(disp, LINE, NO_HORIZON)
    assert abs(float(value.detach()) - 0.05) < 1e-12
    value.backward()
    # d/d disp(v) of |log disp(v) - sg(log disp(v+1))| / 4 = sign / (4 disp(v)): the upper pixel of
    # each pair (rows 20..23) is pulled nearer (negative gradient: larger disparity lowers it), the
    # lowest (row 24) gets nothing, nor does the ground
    grad = disp.grad[0, 0, :, 0]
    for v in range(20, 24):
        assert abs(float(grad[v]) + 1.0 / (4 * float(disp.detach()[0, 0, v, 0]))) < 1e-9
    assert float(grad[24]) == 0.0 and float(grad[:20].abs().sum()) == 0.0 and float(grad[25:].abs().sum()) == 0.0


def test_occlusion_edges_are_left_alone():
    # one column: a near face at 4 m over rows 20..30 (its contact row, 33, lies under the image)
    # and a farther face at 4 e^0.5 = 6.6 m right above it over rows 15..19. Lifted: rows 15..19
    # (ground 0.07..0.11, lift log(0.152 / 0.11) = 0.32 and more) and 20..28; rows 29 and 30 lie
    # too close to their ground (lift log(0.25 / 0.21) = 0.17 and log(0.25 / 0.22) = 0.13, below
    # 0.2). So 13 pairs (15, 16) .. (27, 28) qualify by lift; all have step 0 except (19, 20),
    # whose step 0.5 is an occlusion edge
    disp = _ground()
    disp[0, 0, 20:31, 5] = 0.25
    disp[0, 0, 15:20, 5] = 0.25 * math.exp(-0.5)
    assert torch.nonzero(lifted_pixels(disp, LINE, NO_HORIZON)[0, :, 5]).flatten().tolist() == list(range(15, 29))
    assert float(upright_faces(disp, LINE, NO_HORIZON)) == 0.0  # the edge is left alone
    assert abs(float(upright_faces(disp, LINE, NO_HORIZON, max_step=1.0)) - 0.5 / 13) < 1e-12  # unless allowed
    # a small step (0.04 < max_step) is a leaning face, not an edge: it counts
    disp[0, 0, 15:20, 5] = 0.25 * math.exp(-0.04)
    assert abs(float(upright_faces(disp, LINE, NO_HORIZON)) - 0.04 / 13) < 1e-12
    assert float(upright_faces(disp, LINE, NO_HORIZON, max_step=0.03)) == 0.0


def test_scale_invariance_and_refusals():
    disp = _ground()
    disp[0, 0, 20:25, 30:40] = 0.2 * torch.exp(-0.03 * torch.arange(5, 0, -1, dtype=torch.float64)).view(5, 1)
    a = float(upright_faces(disp, LINE, NO_HORIZON))
    assert a > 0
    assert abs(float(upright_faces(disp * 7.3, LINE * 7.3, NO_HORIZON)) - a) < 1e-12
    with pytest.raises(ValueError, match="B, 1, H, W"):
        upright_faces(disp[0], LINE, NO_HORIZON)
    with pytest.raises(ValueError, match="line"):
        upright_faces(disp, LINE[0], NO_HORIZON)
    with pytest.raises(ValueError, match="positive"):
        upright_faces(disp * 0, LINE, NO_HORIZON)
    with pytest.raises(ValueError, match="positive"):
        upright_faces(torch.full_like(disp, float("nan")), LINE, NO_HORIZON)
    with pytest.raises(ValueError, match="min_lift"):
        upright_faces(disp, LINE, NO_HORIZON, min_lift=0.0)
    with pytest.raises(ValueError, match="max_step"):
        upright_faces(disp, LINE, NO_HORIZON, max_step=0.0)


def test_the_loss_term_and_the_configuration():
    disp = _ground()
    disp[0, 0, 20:25, 30:40] = 0.2 * torch.exp(-0.03 * torch.arange(5, 0, -1, dtype=torch.float64)).view(5, 1)
    total_off, terms_off, total_on, terms_on, batch, motion = helpers.losses_with_term("upright_faces", 2.0,
                                                                                      1.0 / disp, H, W)
    seq = make_config("cpu_small", "seq_nomasks")
    assert "upright_faces" not in terms_off
    # the loss holds the line at the horizon of the pair's camera motion
    cam = motion.cam1_from_cam0(seq.pivot_mode)
    horizon = horizon_row(cam, batch["intr_n"], H)
    expected = float(upright_faces(disp, ground_line_through(disp, ground_rows(H), horizon), horizon))
    assert abs(terms_on["upright_faces"] - expected) < 1e-12
    assert abs(float(total_on - total_off) - 2.0 * expected) < 1e-9
    assert seq.weights.upright_faces == 0.0  # off in the presets
    with pytest.raises(ValueError, match="sequence variants"):
        base = make_config("cpu_small", "stereo")
        dataclasses.replace(base, weights=dataclasses.replace(base.weights, upright_faces=1.0))
    with pytest.raises(ValueError, match="upright_min_lift"):
        dataclasses.replace(seq, upright_min_lift=0.0)
