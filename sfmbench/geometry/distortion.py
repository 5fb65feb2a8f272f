"""OpenCV's radial-tangential lens distortion (k1, k2, p1, p2, k3), pure numpy.

The model acts on the normalised coordinates ``(x, y) = (X / Z, Y / Z)`` of the ideal pinhole
camera, with ``r^2 = x^2 + y^2``::

    x' = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y' = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

and the stored image's pixel is ``(u, v) = (fx x' + cx, fy y' + cy)`` (integer pixel centres,
see :mod:`sfmbench.types`). This is OpenCV's ``projectPoints`` model and COLMAP's ``OPENCV`` /
``FULL_OPENCV`` (with k4 = k5 = k6 = 0).

Coefficients (:attr:`Intrinsics.distortion <sfmbench.types.Intrinsics.distortion>`): ``()`` or
all zeros = no distortion; 4 values (k1, k2, p1, p2; k3 = 0) or 5 in OpenCV's order. OpenCV's
longer vectors (rational k4..k6, thin prism, tilt: 8, 12 or 14 values) are refused.

Undistortion inverts the map with Newton's method started at the distorted point (the
Jacobian is analytic). A point comes back NaN, never as a wrong point, when the iteration does
not reach the tolerance within :data:`UNDISTORT_MAX_ITERATIONS` or converges where the model
folds over (Jacobian determinant <= 0: beyond the fold a distorted point has several
preimages and the one nearer the centre is the physical one).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..types import Intrinsics
from .camera import project

#: Names of the coefficients, OpenCV's order.
COEFFICIENT_NAMES = ("k1", "k2", "p1", "p2", "k3")
#: Accepted lengths of a distortion vector: none, (k1, k2, p1, p2), (k1, k2, p1, p2, k3).
ACCEPTED_LENGTHS = (0, 4, 5)
#: Newton iterations allowed per point when undistorting.
UNDISTORT_MAX_ITERATIONS = 20
#: Convergence: |distort(x) - x'| below this, in normalised image units (a pixel is 1 / f of
#: them, so at f ~ 500 px this is ~5e-10 px).
UNDISTORT_TOLERANCE = 1e-12


def distortion_coefficients(dist: Any) -> np.ndarray:
    """The 5 coefficients (k1, k2, p1, p2, k3) as float64, from ``()``, 4 or 5 finite values."""
    d = np.asarray(tuple(dist) if dist is not None else (), dtype=np.float64).reshape(-1)
    if d.size not in ACCEPTED_LENGTHS:
        raise ValueError(f"distortion must have {', '.join(map(str, ACCEPTED_LENGTHS))} coefficients "
                         f"({', '.join(COEFFICIENT_NAMES)}), got {d.size}: {tuple(d)}")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"distortion coefficients must be finite, got {tuple(d)}")
    out = np.zeros(len(COEFFICIENT_NAMES))
    out[: d.size] = d
    return out


def has_distortion(dist: Any) -> bool:
    """True when any coefficient is non-zero (``()`` and all zeros are the pinhole camera)."""
    return bool(np.any(distortion_coefficients(dist) != 0.0))


def _check_xy(xy: Any, name: str) -> np.ndarray:
    arr = np.asarray(xy, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must be Nx2, got shape {arr.shape}")
    return arr


def _check_intrinsics(intrinsics: Any) -> Intrinsics:
    if not isinstance(intrinsics, Intrinsics):
        raise TypeError(f"intrinsics must be sfmbench.types.Intrinsics, got {type(intrinsics).__name__}")
    return intrinsics


def _distort_with_jacobian(x: np.ndarray, y: np.ndarray, c: np.ndarray):
    """Distorted (x', y') and the Jacobian entries (dx'/dx, dx'/dy = dy'/dx, dy'/dy) at (x, y)."""
    k1, k2, p1, p2, k3 = c
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    g = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)          # d radial / d r^2
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    j_xx = radial + 2.0 * x * x * g + 2.0 * p1 * y + 6.0 * p2 * x
    j_xy = 2.0 * x * y * g + 2.0 * p1 * x + 2.0 * p2 * y
    j_yy = radial + 2.0 * y * y * g + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, j_xx, j_xy, j_yy


def distort_normalized(xy: Any, dist: Any) -> np.ndarray:
    """Apply the distortion to normalised coordinates.

    Shapes: ``xy`` Nx2 ideal pinhole coordinates (x, y) = (X/Z, Y/Z), unitless; ``dist`` 0, 4
    or 5 coefficients. Returns Nx2 float64 distorted normalised coordinates (NaN stays NaN).
    """
    xy = _check_xy(xy, "xy")
    c = distortion_coefficients(dist)
    xd, yd, *_ = _distort_with_jacobian(xy[:, 0], xy[:, 1], c)
    return np.stack([xd, yd], axis=1)


def undistort_normalized(xy_distorted: Any, dist: Any, *, max_iterations: int = UNDISTORT_MAX_ITERATIONS,
                         tolerance: float = UNDISTORT_TOLERANCE) -> np.ndarray:
    """Invert :func:`distort_normalized` (Newton's method, see the module docstring).

    Shapes: ``xy_distorted`` Nx2 distorted normalised coordinates; returns Nx2 float64 ideal
    pinhole coordinates, NaN where the input is not finite, the iteration does not reach
    ``tolerance`` (normalised units) in ``max_iterations``, or the solution lies beyond a fold.
    With zero distortion the input is returned unchanged (as float64).
    """
    xy_d = _check_xy(xy_distorted, "xy_distorted")
    c = distortion_coefficients(dist)
    if int(max_iterations) < 1 or not tolerance > 0:
        raise ValueError(f"need max_iterations >= 1 and tolerance > 0, got {max_iterations}, {tolerance}")
    if not np.any(c != 0.0):
        return xy_d.copy()
    xt, yt = xy_d[:, 0], xy_d[:, 1]
    x, y = xt.copy(), yt.copy()
    done = ~(np.isfinite(x) & np.isfinite(y))
    ok = np.zeros(len(x), dtype=bool)
    with np.errstate(all="ignore"):
        for _ in range(int(max_iterations) + 1):
            active = ~done
            if not active.any():
                break
            xa, ya = x[active], y[active]
            xd, yd, jxx, jxy, jyy = _distort_with_jacobian(xa, ya, c)
            ex, ey = xt[active] - xd, yt[active] - yd
            det = jxx * jyy - jxy * jxy
            converged = np.hypot(ex, ey) < tolerance
            idx = np.flatnonzero(active)
            ok[idx[converged]] = det[converged] > 0
            done[idx[converged]] = True
            bad = ~converged & ~(np.isfinite(det) & (det != 0))
            done[idx[bad]] = True
            step = ~converged & ~bad
            s = idx[step]
            d_, ex_, ey_ = det[step], ex[step], ey[step]
            x[s] = xa[step] + (jyy[step] * ex_ - jxy[step] * ey_) / d_
            y[s] = ya[step] + (jxx[step] * ey_ - jxy[step] * ex_) / d_
    out = np.stack([x, y], axis=1)
    out[~ok] = np.nan
    return out


def project_points(points_cam: Any, intrinsics: Intrinsics) -> np.ndarray:
    """Camera points to pixels of the stored (distorted) image.

    Shapes: ``points_cam`` Nx3 camera coordinates (x right, y down, z forward; any length
    unit); returns Nx2 float64 pixels (u, v), integer pixel centres, honouring
    ``intrinsics.distortion``; points with z <= 0 (or non-finite) give NaN. Without
    distortion this is exactly :func:`sfmbench.geometry.camera.project`.
    """
    intrinsics = _check_intrinsics(intrinsics)
    p = np.asarray(points_cam, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points_cam must be Nx3, got shape {p.shape}")
    if not has_distortion(intrinsics.distortion):
        return project(p, intrinsics.matrix)[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(p[:, 2] > 0, p[:, 2], np.nan)
        xy = p[:, :2] / z[:, None]
    return _to_pixels(distort_normalized(xy, intrinsics.distortion), intrinsics)


def _to_pixels(xy: np.ndarray, k: Intrinsics) -> np.ndarray:
    return np.stack([k.fx * xy[:, 0] + k.cx, k.fy * xy[:, 1] + k.cy], axis=1)


def _to_normalized(uv: np.ndarray, k: Intrinsics) -> np.ndarray:
    return np.stack([(uv[:, 0] - k.cx) / k.fx, (uv[:, 1] - k.cy) / k.fy], axis=1)


def undistort_points(pixels: Any, intrinsics: Intrinsics, *, max_iterations: int = UNDISTORT_MAX_ITERATIONS,
                     tolerance_px: float | None = None) -> np.ndarray:
    """Pixels of the stored (distorted) image to pixels of the ideal pinhole camera with the same K.

    Shapes: ``pixels`` Nx2 (u, v) pixels, integer pixel centres; returns Nx2 float64 pixels
    ``K undistort(K^-1 p)`` (what ``cv2.undistortPoints(p, K, dist, P=K)`` computes), NaN where
    the undistortion fails (see :func:`undistort_normalized`). ``tolerance_px`` defaults to
    :data:`UNDISTORT_TOLERANCE` in normalised units. Zero distortion returns the input unchanged.
    """
    intrinsics = _check_intrinsics(intrinsics)
    uv = _check_xy(pixels, "pixels")
    if not has_distortion(intrinsics.distortion):
        return uv.copy()
    tol = UNDISTORT_TOLERANCE if tolerance_px is None else float(tolerance_px) / max(intrinsics.fx, intrinsics.fy)
    xy = undistort_normalized(_to_normalized(uv, intrinsics), intrinsics.distortion,
                              max_iterations=max_iterations, tolerance=tol)
    return _to_pixels(xy, intrinsics)


def distort_points(pixels: Any, intrinsics: Intrinsics) -> np.ndarray:
    """Pixels of the ideal pinhole camera to pixels of the stored (distorted) image, same K.

    Shapes: ``pixels`` Nx2 (u, v) pinhole pixels; returns Nx2 float64 pixels
    ``K distort(K^-1 p)``, the inverse of :func:`undistort_points`. Zero distortion returns the
    input unchanged.
    """
    intrinsics = _check_intrinsics(intrinsics)
    uv = _check_xy(pixels, "pixels")
    if not has_distortion(intrinsics.distortion):
        return uv.copy()
    return _to_pixels(distort_normalized(_to_normalized(uv, intrinsics), intrinsics.distortion), intrinsics)
