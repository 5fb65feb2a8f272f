"""Lens distortion (sfmbench.geometry.distortion): known answers, round trips, OpenCV cross-checks."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.geometry.camera import project
from sfmbench.geometry.distortion import (distort_normalized, distort_points, distortion_coefficients,
                                          has_distortion, project_points, undistort_normalized,
                                          undistort_points)
from sfmbench.types import Intrinsics

#: TUM RGB-D freiburg1, as published (fx, fy, cx, cy; k1, k2, p1, p2, k3).
FR1_K = (517.3, 516.5, 318.6, 255.3)
FR1_DIST = (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
FR1 = Intrinsics(*FR1_K, 640, 480, FR1_DIST)
ROUND_TRIP_PX = 1e-6
#: Distorted normalised radius up to which undistortion must converge for freiburg1 (the
#: image corners lie near 0.79); see the report for the measured limit.
FR1_CONVERGED_RADIUS = 10.0
GRID_STEP_PX = 4


def _image_pixels(k: Intrinsics, step: int = GRID_STEP_PX) -> np.ndarray:
    """Nx2 pixels covering the whole image, borders (the pixel edges at -0.5 and W - 0.5) included."""
    us = np.r_[np.arange(-0.5, k.width, step), k.width - 0.5]
    vs = np.r_[np.arange(-0.5, k.height, step), k.height - 0.5]
    u, v = np.meshgrid(us, vs)
    return np.c_[u.ravel(), v.ravel()]


def _random_points(n=500, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.5, 5.0, n)
    xy = rng.uniform([-0.6, -0.5], [0.6, 0.5], (n, 2)) * z[:, None]
    return np.c_[xy, z]


@pytest.mark.parametrize("dist", [(), (0.0,) * 4, (0.0,) * 5])
def test_zero_distortion_is_the_pinhole_projection(dist):
    k = Intrinsics(*FR1_K, 640, 480, dist)
    pts = _random_points()
    expected, _ = project(pts, k.matrix)
    np.testing.assert_array_equal(project_points(pts, k), expected)
    pix = _image_pixels(k)
    np.testing.assert_array_equal(undistort_points(pix, k), pix)
    np.testing.assert_array_equal(distort_points(pix, k), pix)
    assert not has_distortion(dist)


def test_hand_computed_point():
    # X = (0.4, -0.2, 2.0): x = 0.2, y = -0.1, r^2 = 0.05, r^4 = 0.0025, r^6 = 0.000125
    # radial = 1 + 0.2624 * 0.05 - 0.9531 * 0.0025 + 1.1633 * 0.000125 = 1.0108826625
    # x' = 0.2 * radial + 2 * (-0.0054) * 0.2 * (-0.1) + 0.0026 * (0.05 + 2 * 0.04) = 0.2027305325
    # y' = -0.1 * radial + (-0.0054) * (0.05 + 2 * 0.01) + 2 * 0.0026 * 0.2 * (-0.1) = -0.10157026625
    # u = 517.3 x' + 318.6 = 423.47250446..., v = 516.5 y' + 255.3 = 202.838957481875
    np.testing.assert_allclose(distort_normalized([[0.2, -0.1]], FR1_DIST), [[0.2027305325, -0.10157026625]],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(project_points([[0.4, -0.2, 2.0]], FR1), [[423.4725044622, 202.838957481875]],
                               rtol=0, atol=1e-9)


def test_four_coefficients_mean_k3_zero():
    xy = _random_points()[:, :2] / 3.0
    np.testing.assert_array_equal(distort_normalized(xy, FR1_DIST[:4]), distort_normalized(xy, (*FR1_DIST[:4], 0.0)))


def test_round_trip_over_the_whole_image():
    pix = _image_pixels(FR1)
    ideal = undistort_points(pix, FR1)
    assert np.all(np.isfinite(ideal))
    assert np.max(np.linalg.norm(distort_points(ideal, FR1) - pix, axis=1)) < ROUND_TRIP_PX
    # the other direction: pinhole pixels over the image, distorted and undistorted again
    back = undistort_points(distort_points(pix, FR1), FR1)
    assert np.max(np.linalg.norm(back - pix, axis=1)) < ROUND_TRIP_PX
    # the correction is not small: the stored image is far from a pinhole one near the edges
    assert np.max(np.linalg.norm(ideal - pix, axis=1)) > 10.0


def test_undistortion_converges_far_beyond_the_image_for_freiburg1():
    theta = np.linspace(0.0, 2 * np.pi, 361)
    for r in np.linspace(0.05, FR1_CONVERGED_RADIUS, 60):
        xd = np.c_[r * np.cos(theta), r * np.sin(theta)]
        x = undistort_normalized(xd, FR1_DIST)
        err_px = np.linalg.norm(distort_normalized(x, FR1_DIST) - xd, axis=1) * max(FR1_K[:2])
        assert np.all(err_px < ROUND_TRIP_PX), r


def test_iteration_cap_gives_nan_not_a_wrong_point():
    xd = np.array([[3.0, 2.0]])
    assert np.all(np.isnan(undistort_normalized(xd, FR1_DIST, max_iterations=1)))
    assert np.all(np.isfinite(undistort_normalized(xd, FR1_DIST)))


def test_beyond_a_fold_is_nan_and_inside_it_the_inner_preimage():
    # x' = x (1 - 0.5 r^2) along a ray: it rises to its maximum at r = sqrt(2/3), then falls (a fold).
    dist = (-0.5, 0.0, 0.0, 0.0, 0.0)
    r_max = np.sqrt(2 / 3) * (1 - 0.5 * 2 / 3)
    assert np.all(np.isnan(undistort_normalized([[r_max * 1.01, 0.0], [0.0, 0.7]], dist)))
    inner = undistort_normalized([[0.5, 0.0]], dist)   # preimages 0.5 = r - 0.5 r^3 at r = 0.6180 and 1.0
    np.testing.assert_allclose(inner, [[(np.sqrt(5) - 1) / 2, 0.0]], atol=1e-12)


def test_non_finite_input_stays_nan():
    out = undistort_points([[np.nan, 3.0], [100.0, 100.0]], FR1)
    assert np.all(np.isnan(out[0])) and np.all(np.isfinite(out[1]))
    proj = project_points([[0.0, 0.0, 0.0], [0.1, 0.1, -1.0], [0.1, 0.1, 1.0]], FR1)
    assert np.all(np.isnan(proj[:2])) and np.all(np.isfinite(proj[2]))


def test_agrees_with_opencv():
    import cv2

    pts = _random_points(seed=3)
    ours = project_points(pts, FR1)
    theirs, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), FR1.matrix, np.array(FR1_DIST))
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), rtol=0, atol=1e-9)
    pix = _image_pixels(FR1)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)   # converged, not the 5-step default
    cv_ideal = cv2.undistortPoints(pix.reshape(-1, 1, 2), FR1.matrix, np.array(FR1_DIST), R=None, P=FR1.matrix,
                                   criteria=criteria).reshape(-1, 2)
    assert np.max(np.linalg.norm(undistort_points(pix, FR1) - cv_ideal, axis=1)) < ROUND_TRIP_PX


def test_input_checks():
    with pytest.raises(ValueError, match="coefficients"):
        distortion_coefficients((0.1, 0.2, 0.0))
    with pytest.raises(ValueError, match="coefficients"):
        distortion_coefficients((0.1,) * 8)
    with pytest.raises(ValueError, match="finite"):
        distortion_coefficients((np.nan, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="Nx2"):
        distort_normalized(np.zeros((3, 3)), FR1_DIST)
    with pytest.raises(ValueError, match="Nx2"):
        undistort_points(np.zeros(2), FR1)
    with pytest.raises(ValueError, match="Nx3"):
        project_points(np.zeros((4, 2)), FR1)
    with pytest.raises(TypeError, match="Intrinsics"):
        project_points(np.zeros((4, 3)), FR1.matrix)
    with pytest.raises(ValueError, match="max_iterations"):
        undistort_normalized([[0.1, 0.1]], FR1_DIST, max_iterations=0)
