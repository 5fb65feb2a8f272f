"""sfmbench.report.flow_color: the Middlebury wheel's known colours (Baker et al. 2007)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sfmbench.report.flow_color import flow_to_color

# The wheel's segments, counted from red (RY 15, YG 6, GC 4, CB 11, BM 13, MR 6 = 55 colours);
# hue index fk = (atan2(-v, -u) / pi + 1) / 2 * 54: +u -> 0 (red), +v -> 13.5 (between
# RY[13] and RY[14]), -u -> 27 (CB[2]), -v -> 40.5 (between BM[4] and BM[5]).
RED = (255, 0, 0)
PLUS_V = (255, math.floor((255 * 13 // 15 + 255 * 14 // 15) / 2), 0)       # G = (221 + 238) / 2
MINUS_U = (0, 255 - 255 * 2 // 11, 255)                                      # CB[2]: G = 255 - 46
MINUS_V = (math.floor((255 * 4 // 13 + 255 * 5 // 13) / 2), 0, 255)         # R = (78 + 98) / 2


def _colour(u, v, max_flow=1.0):
    return tuple(int(c) for c in flow_to_color(np.array([[[u, v]]], np.float32), max_flow=max_flow)[0, 0])


def test_zero_flow_is_white_and_directions_have_the_wheels_colours():
    assert _colour(0.0, 0.0) == (255, 255, 255)
    assert _colour(-0.0, -0.0) == (255, 255, 255)
    assert _colour(1.0, 0.0) == RED
    assert _colour(1.0, -0.0) == RED            # a negative zero does not turn the hue by 2 pi
    assert _colour(-1.0, 0.0) == MINUS_U == (0, 209, 255)
    assert _colour(0.0, 1.0) == PLUS_V == (255, 229, 0)
    assert _colour(0.0, -1.0) == MINUS_V == (88, 0, 255)


def test_saturation_follows_the_length_and_out_of_range_is_darkened():
    assert _colour(0.5, 0.0) == (255, 127, 127)                # half way from white to red
    assert _colour(2.0, 0.0) == (191, 0, 0)                    # beyond max_flow: 75 % of red
    assert _colour(10.0, 0.0, max_flow=20.0) == (255, 127, 127)


def test_default_scale_is_the_longest_valid_flow_and_invalid_pixels_are_black():
    flow = np.array([[[3.0, 0.0], [0.0, 0.0], [np.nan, 1.0], [500.0, 500.0]]], np.float32)
    valid = np.array([[True, True, True, False]])
    img = flow_to_color(flow, valid)
    assert img.shape == (1, 4, 3) and img.dtype == np.uint8
    assert tuple(img[0, 0]) == RED and tuple(img[0, 1]) == (255, 255, 255)
    assert tuple(img[0, 2]) == (0, 0, 0) and tuple(img[0, 3]) == (0, 0, 0)   # NaN, and marked invalid
    assert tuple(flow_to_color(np.zeros((2, 3, 2)))[1, 2]) == (255, 255, 255)
    assert (flow_to_color(np.full((2, 2, 2), np.nan)) == 0).all()


def test_input_checks():
    with pytest.raises(ValueError, match="HxWx2"):
        flow_to_color(np.zeros((4, 5)))
    with pytest.raises(ValueError, match="valid must be HxW"):
        flow_to_color(np.zeros((4, 5, 2)), np.ones((5, 4), bool))
    with pytest.raises(ValueError, match="max_flow"):
        flow_to_color(np.zeros((4, 5, 2)), max_flow=-1.0)
    with pytest.raises(ValueError, match="max_flow"):
        flow_to_color(np.zeros((4, 5, 2)), max_flow=float("nan"))
    # the longest flow of an all-zero ground truth is 0: white, and any motion beyond it darkened
    assert (flow_to_color(np.zeros((2, 2, 2)), max_flow=0.0) == 255).all()
    assert _colour(1.0, 0.0, max_flow=0.0) == (191, 0, 0)
