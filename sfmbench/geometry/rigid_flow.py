"""The optical flow of a static scene under a camera motion (numpy; integer pixel centres)."""
from __future__ import annotations

import numpy as np

from .camera import backproject, pixel_grid, project


def rigid_flow(depth: np.ndarray, K: np.ndarray, cam1_from_cam0: np.ndarray) -> np.ndarray:
    """HxWx2 flow (px, float64) that frame 0's pixels would have if nothing but the camera moved.

    ``depth``: HxW camera-z depth of frame 0 (metres; 0 or NaN = none); ``K``: 3x3 pinhole
    intrinsics of both frames; ``cam1_from_cam0``: 4x4 rigid transform taking frame-0 camera
    coordinates to frame 1's. Pixel (u, v) with depth z goes to ``X = z K^-1 (u, v, 1)``, then
    ``X1 = R X + t``, then ``(u1, v1) = project(K X1)``; the flow is ``(u1 - u, v1 - v)``. NaN
    where the depth is missing or the point is not in front of camera 1.
    """
    d = np.asarray(depth, dtype=np.float64)
    T = np.asarray(cam1_from_cam0, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"cam1_from_cam0 must be a finite 4x4 matrix, got shape {T.shape}")
    points = backproject(d, K)                       # HxWx3, NaN where no depth (checks depth and K)
    moved = points @ T[:3, :3].T + T[:3, 3]
    uv1, _z1 = project(moved, K)                     # NaN where z1 <= 0
    u, v = pixel_grid(*d.shape)
    return np.stack([uv1[..., 0] - u, uv1[..., 1] - v], axis=-1)
