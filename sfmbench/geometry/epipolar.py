"""Which static point explains a pixel's motion best (numpy, float64).

A static point seen at pixel x of camera 0 at inverse depth rho (1 / metres, along the camera's
z axis) appears in camera 1 at p(rho) = pi(K (R K^-1 x~ + rho t)), with (R, t) = cam1_from_cam0
and pi the perspective division: as rho grows from 0 (the point at infinity, where only the
rotation moves it) the image point slides along the epipolar line towards the epipole pi(K t).
:func:`static_equivalent_inverse_depth` finds the rho whose p(rho) lies nearest a pixel's
observed position in camera 1: a moving point whose image motion lies on its epipolar line
(residual near 0) cannot be told from a static point at depth 1 / rho by two frames alone.
"""
from __future__ import annotations

import numpy as np

#: a static point must stay this far (metres along z, per metre of the unit ray) in front of camera 1
MIN_FRONT = 1e-6
#: an epipolar segment shorter than this (pixels) is a point: the ray runs through the epipole
MIN_SEGMENT_PX = 1e-6


def static_equivalent_inverse_depth(uv0: np.ndarray, uv1: np.ndarray, K: np.ndarray, cam1_from_cam0: np.ndarray,
                                    max_inv_depth: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """The static explanation of each pixel's motion from camera 0 to camera 1.

    uv0, uv1: (N, 2) pixel coordinates (u = column, v = row; integer pixel centres) of N points
    in camera 0 and where they are seen in camera 1; K: 3x3 intrinsics of both; cam1_from_cam0:
    4x4. Returns (rho (N,) in 1 / m, residual (N,) in pixels): rho in [0, ``max_inv_depth``]
    minimises |p(rho) - uv1| (module docstring) over the depths that keep the point in front of
    camera 1, and residual is that distance. Without translation (|t| = 0) every rho gives the
    same image point: rho is NaN and the residual the distance to it. A pixel whose point at
    infinity lies behind camera 1 gets NaN for both.
    """
    uv0, uv1 = np.asarray(uv0, np.float64), np.asarray(uv1, np.float64)
    if uv0.ndim != 2 or uv0.shape[1] != 2 or uv1.shape != uv0.shape:
        raise ValueError(f"need uv0 and uv1 of the same shape (N, 2), got {uv0.shape} and {uv1.shape}")
    K, T = np.asarray(K, np.float64), np.asarray(cam1_from_cam0, np.float64)
    if K.shape != (3, 3) or T.shape != (4, 4):
        raise ValueError(f"need K 3x3 and cam1_from_cam0 4x4, got {K.shape} and {T.shape}")
    if not max_inv_depth > 0:
        raise ValueError(f"need max_inv_depth > 0, got {max_inv_depth!r}")
    n = len(uv0)
    rays = np.linalg.solve(K, np.c_[uv0, np.ones(n)].T)  # (3, N), z = 1
    a = K @ (T[:3, :3] @ rays)  # (3, N): the point at infinity in camera 1, homogeneous pixels
    tk = K @ T[:3, 3]  # (3,): what rho adds
    rho = np.full(n, np.nan)
    resid = np.full(n, np.nan)
    front = a[2] > MIN_FRONT
    p0 = np.full((n, 2), np.nan)
    p0[front] = (a[:2, front] / a[2, front]).T
    if not np.any(T[:3, 3]):
        resid[front] = np.linalg.norm(p0[front] - uv1[front], axis=1)
        return rho, resid
    # the largest rho that keeps the point in front: a_z + rho t_z >= MIN_FRONT
    rho_hi = np.full(n, float(max_inv_depth))
    if tk[2] < 0:
        rho_hi = np.minimum(rho_hi, (a[2] - MIN_FRONT) / -tk[2])
    b = a + rho_hi[None] * tk[:, None]
    p1 = np.full((n, 2), np.nan)
    p1[front] = (b[:2, front] / b[2, front]).T
    d = p1 - p0
    dd = np.sum(d * d, axis=1)
    moves = front & (dd > MIN_SEGMENT_PX ** 2)
    s = np.zeros(n)
    s[moves] = np.clip(np.sum((uv1[moves] - p0[moves]) * d[moves], axis=1) / dd[moves], 0.0, 1.0)
    foot = p0 + s[:, None] * d
    resid[front] = np.linalg.norm(foot[front] - uv1[front], axis=1)
    # back from the image point to rho on the component along which the segment runs farther
    c = np.where(np.abs(d[:, 0]) >= np.abs(d[:, 1]), 0, 1)
    idx = np.arange(n)
    f_c, a_c, t_c = foot[idx, c], a[c, idx], tk[c]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (f_c * a[2] - a_c) / (t_c - f_c * tk[2])
    rho[moves] = np.clip(np.where(s[moves] == 0.0, 0.0, np.where(s[moves] == 1.0, rho_hi[moves], r[moves])),
                         0.0, rho_hi[moves])
    rho[front & ~moves] = 0.0  # the segment is a point (the ray runs through the epipole): any depth does
    return rho, resid
