"""Differentiable SfM-Net geometry (torch, batched).

Conventions (see :mod:`sfmbench.types`): pixel centres at integer coordinates, camera x right,
y down, z forward, depth = camera z in metres.

Intrinsics are the paper's normalised form, one row per batch element::

    intr_n = (cx_n, cy_n, fx_n, fy_n) = (cx / w, cy / h, fx / w, fy / h)     # (B, 4)

and back-projection is eq. 1 of the paper, ``X = d * ((x/w - cx_n) / fx_n, (y/h - cy_n) / fy_n, 1)``
(the paper writes one ``f``; we keep fx_n and fy_n). With unknown intrinsics use
:data:`PAPER_DEFAULT_INTRINSICS` = (0.5, 0.5, 1.0, 1.0).

Motion (eq. 2-3 of the paper)::

    X'  = X + sum_k m_k (M_k(X) - X)          object motions, masks m_k in [0, 1]
    X'' = M_c(X')                             camera motion

The paper prints ``M(X) = R (X - p) + t``: the pivot is subtracted and never added back, so it
would only re-parameterise the translation (``t - R p``). We read it as SE3-Nets do, rotating
*about* the pivot, ``M(X) = R (X - p) + p + t``: the pivot is then the fixed point of the
rotation (an object's rotation centre) and a zero translation means "no displacement of the
pivot".

Rotations come from three sines of Euler angles, clamped to [-1, 1] (angles in
[-pi/2, pi/2], cosines >= 0), ``R = Rx(alpha) @ Ry(beta) @ Rz(gamma)`` as printed in the paper.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

PAPER_DEFAULT_INTRINSICS = (0.5, 0.5, 1.0, 1.0)
#: Smallest depth a projected point may have (metres); points behind it are marked invalid.
MIN_PROJECTION_DEPTH = 1e-3
#: Floor under 1 - sin^2 when forming cosines, so the gradient at |sin| = 1 stays finite.
COS_SQ_FLOOR = 1e-12
#: Tolerance (pixels) on the image border for the warp's validity mask (round-off of a zero flow).
VALID_BORDER_TOLERANCE_PX = 1e-4


def _check(name: str, t: torch.Tensor, ndim: int, dims: dict[int, int]) -> None:
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(t).__name__}")
    if t.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {tuple(t.shape)}")
    for axis, size in dims.items():
        if t.shape[axis] != size:
            raise ValueError(f"{name} must have size {size} on axis {axis}, got shape {tuple(t.shape)}")


def pixel_grid(height: int, width: int, *, device=None, dtype=torch.float32) -> torch.Tensor:
    """(2, H, W) pixel-centre coordinates: channel 0 = x (column), channel 1 = y (row)."""
    if height <= 0 or width <= 0:
        raise ValueError(f"grid size must be positive, got {height}x{width}")
    ys, xs = torch.meshgrid(
        torch.arange(height, device=device, dtype=dtype),
        torch.arange(width, device=device, dtype=dtype),
        indexing="ij",
    )
    return torch.stack([xs, ys], dim=0)


def normalized_intrinsics_tensor(intr_n, batch: int, *, device=None, dtype=torch.float32) -> torch.Tensor:
    """(B, 4) tensor from a 4-tuple/(4,) or (B, 4) of normalised intrinsics; None -> paper defaults."""
    if intr_n is None:
        intr_n = PAPER_DEFAULT_INTRINSICS
    t = torch.as_tensor(intr_n, device=device, dtype=dtype)
    if t.ndim == 1:
        t = t.unsqueeze(0).expand(batch, -1)
    _check("intrinsics", t, 2, {0: batch, 1: 4})
    if not bool(torch.all(t[:, 2:] > 0)):
        raise ValueError("normalised focal lengths (fx_n, fy_n) must be positive")
    return t


def rescale_normalized_intrinsics(intr_n: torch.Tensor, from_hw: tuple[int, int], to_hw: tuple[int, int]) -> torch.Tensor:
    """(B, 4) normalised intrinsics of an image resized from ``from_hw`` to ``to_hw`` (H, W).

    Focal lengths are resolution-free in the normalised form; with integer pixel centres the
    principal point moves as ``c' = (c + 0.5) s - 0.5`` (same rule as ``Intrinsics.scaled``),
    i.e. ``c_n' = c_n + 0.5 / w - 0.5 / w'``.
    """
    _check("intr_n", intr_n, 2, {1: 4})
    (h0, w0), (h1, w1) = from_hw, to_hw
    shift = torch.tensor([0.5 / w0 - 0.5 / w1, 0.5 / h0 - 0.5 / h1, 0.0, 0.0], dtype=intr_n.dtype, device=intr_n.device)
    return intr_n + shift


def backproject(depth: torch.Tensor, intr_n: torch.Tensor) -> torch.Tensor:
    """Depth (B, 1, H, W) metres and normalised intrinsics (B, 4) -> points (B, 3, H, W) metres."""
    _check("depth", depth, 4, {1: 1})
    b, _, h, w = depth.shape
    _check("intr_n", intr_n, 2, {0: b, 1: 4})
    grid = pixel_grid(h, w, device=depth.device, dtype=depth.dtype)
    cx, cy, fx, fy = (intr_n[:, i].view(b, 1, 1) for i in range(4))
    x = (grid[0] / w - cx) / fx
    y = (grid[1] / h - cy) / fy
    rays = torch.stack([x, y, torch.ones_like(x)], dim=1)  # (B, 3, H, W)
    return rays * depth


def project(points: torch.Tensor, intr_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Points (B, 3, H, W) -> (pixel coordinates (B, 2, H, W), in-front mask (B, 1, H, W) bool).

    Depths below :data:`MIN_PROJECTION_DEPTH` are clamped for the division and flagged False.
    """
    _check("points", points, 4, {1: 3})
    b, _, h, w = points.shape
    _check("intr_n", intr_n, 2, {0: b, 1: 4})
    cx, cy, fx, fy = (intr_n[:, i].view(b, 1, 1) for i in range(4))
    z = points[:, 2]
    in_front = (z > MIN_PROJECTION_DEPTH).unsqueeze(1)
    zc = z.clamp(min=MIN_PROJECTION_DEPTH)
    u = (points[:, 0] / zc * fx + cx) * w
    v = (points[:, 1] / zc * fy + cy) * h
    return torch.stack([u, v], dim=1), in_front


def euler_sines_to_rotmat(sines: torch.Tensor) -> torch.Tensor:
    """(..., 3) sines of (alpha, beta, gamma), clamped to [-1, 1] -> (..., 3, 3) R = Rx Ry Rz."""
    if sines.shape[-1] != 3:
        raise ValueError(f"sines must have trailing dimension 3, got {tuple(sines.shape)}")
    s = sines.clamp(-1.0, 1.0)
    c = torch.sqrt((1.0 - s * s).clamp(min=COS_SQ_FLOOR))
    sa, sb, sg = s.unbind(-1)
    ca, cb, cg = c.unbind(-1)
    one, zero = torch.ones_like(sa), torch.zeros_like(sa)

    def mat(rows):
        return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)

    rx = mat([(one, zero, zero), (zero, ca, -sa), (zero, sa, ca)])
    ry = mat([(cb, zero, sb), (zero, one, zero), (-sb, zero, cb)])
    rz = mat([(cg, -sg, zero), (sg, cg, zero), (zero, zero, one)])
    return rx @ ry @ rz


def rigid_transform(points: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor, pivot: torch.Tensor) -> torch.Tensor:
    """Apply one rigid motion per batch element: points (B, 3, H, W) metres, rot (B, 3, 3), trans
    (B, 3) metres, pivot (B, 3) metres -> (B, 3, H, W) metres, ``R (X - p) + p + t``."""
    _check("points", points, 4, {1: 3})
    b = points.shape[0]
    _check("rot", rot, 3, {0: b, 1: 3, 2: 3})
    _check("trans", trans, 2, {0: b, 1: 3})
    _check("pivot", pivot, 2, {0: b, 1: 3})
    p = pivot.view(b, 3, 1, 1)
    moved = torch.einsum("bij,bjhw->bihw", rot, points - p) + trans.view(b, 3, 1, 1)
    return moved + p


def apply_object_motions(points: torch.Tensor, masks: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor,
                         pivot: torch.Tensor) -> torch.Tensor:
    """X' = X + sum_k m_k (M_k(X) - X) (the paper's eq. 2).

    points (B, 3, H, W) metres; masks (B, K, H, W) in [0, 1]; rot (B, K, 3, 3); trans (B, K, 3)
    metres; pivot (B, K, 3) metres; M_k(X) = R_k (X - p_k) + p_k + t_k. K = 0 returns the points.
    """
    _check("points", points, 4, {1: 3})
    b, _, h, w = points.shape
    _check("masks", masks, 4, {0: b, 2: h, 3: w})
    k = masks.shape[1]
    _check("rot", rot, 4, {0: b, 1: k, 2: 3, 3: 3})
    _check("trans", trans, 3, {0: b, 1: k, 2: 3})
    _check("pivot", pivot, 3, {0: b, 1: k, 2: 3})
    out = points
    for i in range(k):
        moved = rigid_transform(points, rot[:, i], trans[:, i], pivot[:, i])
        out = out + masks[:, i : i + 1] * (moved - points)
    return out


def motion_matrix(rot: torch.Tensor, trans: torch.Tensor, pivot: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3), (..., 3) metres, (..., 3) metres -> (..., 4, 4) homogeneous matrix of the
    rigid motion ``R (X - p) + p + t`` (translation t - R p + p)."""
    t = trans - (rot @ pivot.unsqueeze(-1)).squeeze(-1)
    t = t + pivot
    top = torch.cat([rot, t.unsqueeze(-1)], dim=-1)
    bottom = torch.zeros(top.shape[:-2] + (1, 4), dtype=rot.dtype, device=rot.device)
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], dim=-2)


def flow_from_points(points_moved: torch.Tensor, points: torch.Tensor, intr_n: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Optical flow of moved points.

    points_moved, points (B, 3, H, W) -> (flow (B, 2, H, W) pixels = projection - pixel grid,
    target coordinates (B, 2, H, W), scene-flow depth change W (B, 1, H, W) metres, in-front
    mask (B, 1, H, W)).
    """
    _check("points_moved", points_moved, 4, {1: 3})
    if points.shape != points_moved.shape:
        raise ValueError(f"points {tuple(points.shape)} and points_moved {tuple(points_moved.shape)} differ")
    _, _, h, w = points.shape
    coords, in_front = project(points_moved, intr_n)
    grid = pixel_grid(h, w, device=points.device, dtype=points.dtype)
    flow = coords - grid.unsqueeze(0)
    w_z = (points_moved[:, 2] - points[:, 2]).unsqueeze(1)
    return flow, coords, w_z, in_front


def warp_backward(image: torch.Tensor, coords: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample ``image`` (B, C, H, W) at pixel ``coords`` (B, 2, Hc, Wc) bilinearly.

    Returns (warped (B, C, Hc, Wc), valid (B, 1, Hc, Wc) float: 1 where the sample lies inside
    [0, W-1] x [0, H-1]; outside, the border value is used and valid = 0). With the coordinates
    of the target frame's pixels in the source frame this is the backward warp of the paper
    (spatial-transformer sampling of I_t+1 at x + U, y + V).
    """
    _check("image", image, 4, {})
    b, _, h, w = image.shape
    _check("coords", coords, 4, {0: b, 1: 2})
    gx = coords[:, 0] / max(w - 1, 1) * 2.0 - 1.0
    gy = coords[:, 1] / max(h - 1, 1) * 2.0 - 1.0
    grid = torch.stack([gx, gy], dim=-1)
    warped = F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=True)
    tol = VALID_BORDER_TOLERANCE_PX
    x, y = coords[:, 0], coords[:, 1]
    valid = (x >= -tol) & (x <= w - 1 + tol) & (y >= -tol) & (y <= h - 1 + tol)
    return warped, valid.unsqueeze(1).to(image.dtype)


def relative_motion_error(pred_b_from_a: torch.Tensor, gt_b_from_a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., 4, 4) predicted and ground-truth transforms -> (translation error (...) metres,
    rotation error (...) radians) of ``E = inv(gt) @ pred``."""
    if pred_b_from_a.shape != gt_b_from_a.shape or pred_b_from_a.shape[-2:] != (4, 4):
        raise ValueError(f"expected matching (..., 4, 4) transforms, got {tuple(pred_b_from_a.shape)} and {tuple(gt_b_from_a.shape)}")
    r_gt, t_gt = gt_b_from_a[..., :3, :3], gt_b_from_a[..., :3, 3]
    r_gt_inv = r_gt.transpose(-1, -2)
    r_err = r_gt_inv @ pred_b_from_a[..., :3, :3]
    t_err = (r_gt_inv @ (pred_b_from_a[..., :3, 3] - t_gt).unsqueeze(-1)).squeeze(-1)
    trace = r_err.diagonal(dim1=-2, dim2=-1).sum(-1)
    # angle = atan2(sin, cos) with sin = |vee(R - R^T)| / 2 and cos = (trace - 1) / 2: the same
    # angle as acos(cos), but accurate (and with a useful gradient) for the small angles of
    # consecutive frames, where acos in float32 loses its digits near 1.
    skew = torch.stack([r_err[..., 2, 1] - r_err[..., 1, 2], r_err[..., 0, 2] - r_err[..., 2, 0],
                        r_err[..., 1, 0] - r_err[..., 0, 1]], dim=-1)
    sin = 0.5 * torch.sqrt((skew * skew).sum(-1) + 1e-12)
    cos = (trace - 1.0) / 2.0
    t_norm = torch.sqrt((t_err * t_err).sum(-1) + 1e-12)
    return t_norm, torch.atan2(sin, cos)


def invert_motion(b_from_a: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) rigid transform -> its inverse a_from_b."""
    r, t = b_from_a[..., :3, :3], b_from_a[..., :3, 3:]
    rt = r.transpose(-1, -2)
    top = torch.cat([rt, -rt @ t], dim=-1)
    return torch.cat([top, b_from_a[..., 3:, :]], dim=-2)


def transform_points(b_from_a: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """(B, 4, 4) and points (B, 3, H, W) -> (B, 3, H, W)."""
    _check("points", points, 4, {1: 3})
    _check("b_from_a", b_from_a, 3, {0: points.shape[0], 1: 4, 2: 4})
    return torch.einsum("bij,bjhw->bihw", b_from_a[:, :3, :3], points) + b_from_a[:, :3, 3].view(-1, 3, 1, 1)
