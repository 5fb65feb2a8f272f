"""The static explanation of a pixel's motion (sfmbench.geometry.epipolar): static points, hand
values, a brute-force search, the degenerate motions, the refusals."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sfmbench.geometry.camera import project
from sfmbench.geometry.epipolar import static_equivalent_inverse_depth
from sfmbench.geometry.transforms import make_se3, transform_points

K = np.array([[200.0, 0.0, 103.5], [0.0, 200.0, 31.5], [0.0, 0.0, 1.0]])


def _project(points):
    uv, _ = project(points, K)
    return uv


def test_static_points_have_no_residual_and_their_own_depth():
    rng = np.random.default_rng(0)
    motion = make_se3(Rotation.from_euler("xyz", [0.5, 2.0, -0.3], degrees=True).as_matrix(), [0.1, -0.02, -0.7])
    uv0 = np.c_[rng.uniform(0, 207, 500), rng.uniform(0, 63, 500)]
    z = rng.uniform(2.0, 60.0, 500)
    pts = np.c_[(uv0 - K[:2, 2]) / 200.0 * z[:, None], z]
    uv1 = _project(transform_points(motion, pts))
    rho, resid = static_equivalent_inverse_depth(uv0, uv1, K, motion)
    np.testing.assert_allclose(resid, 0.0, atol=1e-8)
    np.testing.assert_allclose(rho, 1.0 / z, rtol=1e-6)


def test_hand_values_under_forward_motion():
    forward = make_se3(np.eye(3), [0.0, 0.0, -1.0])  # the scene comes 1 m closer
    cx, cy = K[0, 2], K[1, 2]
    # 10 px right of the epipole, seen 12 px right and 3 px down: the epipolar line is the row,
    # the foot (cx + 12, cy) is where cx + 10 / (1 - rho) puts it, rho = 1/6, residual 3
    rho, resid = static_equivalent_inverse_depth(np.array([[cx + 10, cy]]), np.array([[cx + 12, cy + 3]]), K, forward)
    assert rho[0] == pytest.approx(1 / 6) and resid[0] == pytest.approx(3.0)
    # a point that keeps its pixel (a vehicle driving ahead at the camera's speed) is the point at infinity
    rho, resid = static_equivalent_inverse_depth(np.array([[cx + 10, cy + 5]]), np.array([[cx + 10, cy + 5]]), K,
                                                 forward)
    assert rho[0] == 0.0 and resid[0] == pytest.approx(0.0, abs=1e-12)
    # one that moves towards the epipole is no static point: the nearest is at infinity again
    rho, resid = static_equivalent_inverse_depth(np.array([[cx + 10, cy]]), np.array([[cx + 8, cy]]), K, forward)
    assert rho[0] == 0.0 and resid[0] == pytest.approx(2.0)
    # the pixel at the epipole sees no parallax: any depth does (0), the residual is its motion
    rho, resid = static_equivalent_inverse_depth(np.array([[cx, cy]]), np.array([[cx + 1, cy]]), K, forward)
    assert rho[0] == 0.0 and resid[0] == pytest.approx(1.0)
    # the largest inverse depth caps rho: 10 / (1 - 0.5) puts the nearest point 20 px out, 20 px short
    rho, resid = static_equivalent_inverse_depth(np.array([[cx + 10, cy]]), np.array([[cx + 40, cy]]), K, forward,
                                                 max_inv_depth=0.5)
    assert rho[0] == pytest.approx(0.5) and resid[0] == pytest.approx(20.0)


def test_matches_a_brute_force_search():
    rng = np.random.default_rng(1)
    motion = make_se3(Rotation.from_euler("xyz", [1.0, -3.0, 0.5], degrees=True).as_matrix(), [0.3, 0.05, -0.6])
    uv0 = np.c_[rng.uniform(0, 207, 100), rng.uniform(0, 63, 100)]
    uv1 = uv0 + rng.normal(0, 6, (100, 2))
    rho, resid = static_equivalent_inverse_depth(uv0, uv1, K, motion, max_inv_depth=2.0)
    grid = np.linspace(0.0, 2.0, 40_001)
    rays = np.c_[(uv0 - K[:2, 2]) / 200.0, np.ones(100)]
    for i in range(100):
        p = (motion[:3, :3] @ rays[i])[:, None] + grid[None] * motion[:3, 3][:, None]
        ok = p[2] > 1e-6
        img = (K @ p[:, ok])
        d = np.linalg.norm((img[:2] / img[2]).T - uv1[i], axis=1)
        j = np.argmin(d)
        assert resid[i] <= d[j] + 1e-9
        assert resid[i] == pytest.approx(d[j], abs=1e-3)
        if d[j] < d.max() - 1e-3:  # a unique minimum along the segment
            assert rho[i] == pytest.approx(grid[ok][j], abs=2e-3)


def test_degenerate_motions_and_refusals():
    turn = make_se3(Rotation.from_euler("y", 2.0, degrees=True).as_matrix(), [0.0, 0.0, 0.0])
    uv0 = np.array([[50.0, 20.0]])
    at_inf = _project(transform_points(turn, np.c_[(uv0 - K[:2, 2]) / 200.0, [1.0]]))
    rho, resid = static_equivalent_inverse_depth(uv0, at_inf + [[3.0, 4.0]], K, turn)
    assert np.isnan(rho[0]) and resid[0] == pytest.approx(5.0)
    behind = make_se3(Rotation.from_euler("y", 120.0, degrees=True).as_matrix(), [0.0, 0.0, -1.0])
    rho, resid = static_equivalent_inverse_depth(np.array([[200.0, 30.0]]), np.array([[0.0, 0.0]]), K, behind)
    assert np.isnan(rho[0]) and np.isnan(resid[0])
    with pytest.raises(ValueError, match="same shape"):
        static_equivalent_inverse_depth(uv0, np.zeros((2, 2)), K, turn)
    with pytest.raises(ValueError, match="K 3x3"):
        static_equivalent_inverse_depth(uv0, uv0, K[:2], turn)
    with pytest.raises(ValueError, match="max_inv_depth"):
        static_equivalent_inverse_depth(uv0, uv0, K, turn, max_inv_depth=0.0)
