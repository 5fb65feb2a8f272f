"""rigid_flow: analytic cases (zero motion, sideways and forward translation, rotation) and its
agreement with a reprojection done by hand."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.geometry.rigid_flow import rigid_flow
from sfmbench.geometry.transforms import make_se3

K = np.array([[500.0, 0, 20.0], [0, 480.0, 15.0], [0, 0, 1]])
H, W = 30, 40


def _motion(R=np.eye(3), t=(0.0, 0.0, 0.0)):
    return make_se3(np.asarray(R, float), np.asarray(t, float))


def test_zero_motion_gives_zero_flow():
    depth = np.random.default_rng(0).uniform(2, 50, (H, W))
    np.testing.assert_allclose(rigid_flow(depth, K, np.eye(4)), 0.0, atol=1e-10)


def test_sideways_translation_is_fx_t_over_z():
    depth = np.full((H, W), 8.0)
    flow = rigid_flow(depth, K, _motion(t=(0.4, -0.2, 0.0)))
    np.testing.assert_allclose(flow[..., 0], 500.0 * 0.4 / 8.0)
    np.testing.assert_allclose(flow[..., 1], 480.0 * -0.2 / 8.0)


def test_forward_motion_expands_from_the_principal_point():
    depth = np.full((H, W), 10.0)
    # the camera moves 2 m forward: points come 2 m closer, pixels move away from (cx, cy) by 10 / 8
    flow = rigid_flow(depth, K, _motion(t=(0.0, 0.0, -2.0)))
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    np.testing.assert_allclose(flow[..., 0], (u - 20.0) * (10 / 8 - 1), atol=1e-12)
    np.testing.assert_allclose(flow[..., 1], (v - 15.0) * (10 / 8 - 1), atol=1e-12)
    assert np.all(flow[15, 20] == 0.0)


def test_rotation_about_the_optical_axis_and_depth_independence_of_rotation():
    a = np.deg2rad(2.0)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    near = rigid_flow(np.full((H, W), 3.0), K, _motion(R=Rz))
    far = rigid_flow(np.full((H, W), 300.0), K, _motion(R=Rz))
    np.testing.assert_allclose(near, far, atol=1e-9)          # a pure rotation's flow has no parallax
    # a pixel at (cx + 100 / fx * fx ...): by hand at (u, v) = (30, 15): x = 10 / 500, y = 0
    x1, y1 = np.cos(a) * 10 / 500, np.sin(a) * 10 / 500
    assert near[15, 30] == pytest.approx([500 * x1 + 20 - 30, 480 * y1 + 15 - 15])


def test_missing_depth_and_points_behind_camera_1_are_nan():
    depth = np.full((H, W), 5.0)
    depth[0, 0] = 0.0
    depth[1, 1] = np.nan
    flow = rigid_flow(depth, K, _motion(t=(0.0, 0.0, -1.0)))
    assert np.isnan(flow[0, 0]).all() and np.isnan(flow[1, 1]).all() and np.isfinite(flow[2:]).all()
    behind = rigid_flow(np.full((H, W), 5.0), K, _motion(t=(0.0, 0.0, -6.0)))
    assert np.isnan(behind).all()


def test_bad_input():
    with pytest.raises(ValueError, match="4x4"):
        rigid_flow(np.ones((H, W)), K, np.eye(3))
    with pytest.raises(ValueError, match="HxW"):
        rigid_flow(np.ones((H, W, 1)), K, np.eye(4))
