"""Velodyne scans (``velodyne_points/data/*.bin``) projected into a rectified camera as z-depth.

The KITTI devkit projection: ``x_img ~ P_rect_0k @ R_rect_00 @ cam0_from_velo @ X_velo``
(``R_rect_00`` padded to 4x4). Because ``P_rect_0k = K [I | t_k]`` with K's last row
(0, 0, 1), the homogeneous coordinate ``w`` of ``x_img`` is exactly the camera-k z-depth in
metres (not the LiDAR range along the ray; monodepth2's ``generate_depth_map`` stores the same
``w`` by default and the LiDAR x only with ``vel_depth=True``). Points with ``w <= 0`` are
dropped; a point lands on the pixel whose centre is nearest, ``(round(u), round(v))``, with
integer pixel centres (sfmbench.types). The ``- 1`` that monodepth2 and PackNet subtract from
both coordinates "to match the KITTI MATLAB code" is not applied, so a map projected here
from a ``.bin`` scan sits one pixel right of and below theirs (the ``.npz`` maps the loader
reads are used as stored). When several points land on one pixel, the nearest (smallest z)
wins.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import DatasetError

VELODYNE_FIELDS = 4          # x, y, z, reflectance (float32 each)
MIN_DEPTH_M = 0.0            # points with camera z <= this are behind the camera


def read_velodyne_bin(path: str | Path) -> np.ndarray:
    """Read a KITTI Velodyne scan -> Nx4 float32 (x, y, z metres in the LiDAR frame, reflectance)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: Velodyne scan not found")
    raw = path.read_bytes()
    item = 4 * VELODYNE_FIELDS
    if len(raw) % item != 0:
        raise DatasetError(
            f"{path}: {len(raw)} bytes is not a whole number of Velodyne points "
            f"(expected N x {VELODYNE_FIELDS} float32 = N x {item} bytes)"
        )
    return np.frombuffer(raw, dtype="<f4").reshape(-1, VELODYNE_FIELDS).copy()


def velo_to_image_matrix(P_rect: np.ndarray, R_rect_00: np.ndarray, cam0_from_velo: np.ndarray) -> np.ndarray:
    """3x4 matrix ``P_rect @ R_rect_00(4x4) @ cam0_from_velo`` mapping homogeneous LiDAR points to the image."""
    P_rect = np.asarray(P_rect, dtype=np.float64)
    R = np.asarray(R_rect_00, dtype=np.float64)
    Tr = np.asarray(cam0_from_velo, dtype=np.float64)
    if P_rect.shape != (3, 4) or R.shape != (3, 3) or Tr.shape != (4, 4):
        raise ValueError(f"expected P 3x4, R_rect 3x3, velo_to_cam 4x4; got {P_rect.shape}, {R.shape}, {Tr.shape}")
    R4 = np.eye(4)
    R4[:3, :3] = R
    return P_rect @ R4 @ Tr


def project_velodyne(
    points_velo: np.ndarray,
    P_rect: np.ndarray,
    R_rect_00: np.ndarray,
    cam0_from_velo: np.ndarray,
    width: int,
    height: int,
) -> np.ndarray:
    """Nx3 (or Nx4) LiDAR points -> HxW float32 camera z-depth (metres), 0 where no point lands."""
    pts = np.asarray(points_velo, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (3, 4):
        raise ValueError(f"points must be Nx3 or Nx4, got {pts.shape}")
    if int(width) <= 0 or int(height) <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    M = velo_to_image_matrix(P_rect, R_rect_00, cam0_from_velo)
    hom = np.concatenate([pts[:, :3], np.ones((pts.shape[0], 1))], axis=1)
    img = hom @ M.T  # N x 3: (u w, v w, w)
    z = img[:, 2]
    front = np.isfinite(z) & (z > MIN_DEPTH_M)
    img, z = img[front], z[front]
    u = np.rint(img[:, 0] / z)
    v = np.rint(img[:, 1] / z)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    u, v, z = u[inside].astype(np.int64), v[inside].astype(np.int64), z[inside]
    flat = np.full(int(width) * int(height), np.inf)
    np.minimum.at(flat, v * int(width) + u, z)
    flat[~np.isfinite(flat)] = 0.0
    return flat.reshape(int(height), int(width)).astype(np.float32)
