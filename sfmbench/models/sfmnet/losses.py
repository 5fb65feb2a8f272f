"""SfM-Net losses: each term a pure function, and :func:`sfmnet_losses` that weights them.

Shapes: images (B, 3, H, W) in [0, 1]; depth (B, 1, H, W) metres (gt: 0 or NaN = invalid);
flow (B, 2, H, W) pixels (gt: NaN = invalid); transforms (B, 4, 4).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F

from . import geometry as G
from .config import SfMNetConfig, Variant
from .contact import connected_regions, contact_prior, mask_regions, unexplained_pixels
from .ground import (
    ground_bound,
    ground_line_through,
    ground_rows,
    ground_straightness,
    horizon_row,
    under_ground,
)
from .upright import upright_faces

SSIM_C1 = 0.01 ** 2
SSIM_C2 = 0.03 ** 2
#: Tiny noise on the identity error so auto-masking breaks ties in favour of the warp (monodepth2).
AUTO_MASK_TIE_BREAK = 1e-5
EPS = 1e-7
#: the camera translation that the object-motion regularisers divide by is at least this
MIN_CAMERA_TRANSLATION_M = 1e-3


def _check_img(name: str, x: torch.Tensor) -> None:
    if x.ndim != 4:
        raise ValueError(f"{name} must be (B, C, H, W), got {tuple(x.shape)}")


def masked_mean(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Mean of ``x`` over pixels where ``mask`` (broadcastable, {0,1} or weights) is set; 0 if empty."""
    if mask is None:
        return x.mean()
    mask = mask.expand_as(x).to(x.dtype)
    return (x * mask).sum() / mask.sum().clamp(min=1.0)


def dssim(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(1 - SSIM) / 2 per pixel and channel, 3x3 windows with reflection padding: (B, C, H, W)."""
    _check_img("x", x)
    if x.shape != y.shape:
        raise ValueError(f"x {tuple(x.shape)} and y {tuple(y.shape)} differ")
    xp, yp = F.pad(x, (1, 1, 1, 1), mode="reflect"), F.pad(y, (1, 1, 1, 1), mode="reflect")
    mu_x, mu_y = F.avg_pool2d(xp, 3, 1), F.avg_pool2d(yp, 3, 1)
    sx = F.avg_pool2d(xp * xp, 3, 1) - mu_x ** 2
    sy = F.avg_pool2d(yp * yp, 3, 1) - mu_y ** 2
    sxy = F.avg_pool2d(xp * yp, 3, 1) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * sxy + SSIM_C2)
    den = (mu_x ** 2 + mu_y ** 2 + SSIM_C1) * (sx + sy + SSIM_C2)
    return ((1 - num / den) / 2).clamp(0.0, 1.0)


def photometric_error(target: torch.Tensor, warped: torch.Tensor, use_ssim: bool, alpha: float) -> torch.Tensor:
    """Per-pixel error (B, 1, H, W): L1 (paper) or alpha * DSSIM + (1 - alpha) * L1 (channel mean)."""
    _check_img("target", target)
    l1 = (target - warped).abs().mean(1, keepdim=True)
    if not use_ssim:
        return l1
    return alpha * dssim(target, warped).mean(1, keepdim=True) + (1 - alpha) * l1


def _mean_normalised(disp: torch.Tensor) -> torch.Tensor:
    """Each (B, 1, H, W) disparity map divided by its own mean (scale-free smoothness)."""
    return disp / (disp.mean(dim=(2, 3), keepdim=True) + EPS)


def smoothness_edge_aware(disp: torch.Tensor, image: torch.Tensor, gamma: float = 1.0) -> torch.Tensor:
    """First-order smoothness of mean-normalised disparity (B, 1, H, W), down-weighted at image
    edges by exp(-gamma |dI|) (Godard et al.: gamma = 1; |dI| the channel mean of the image's
    (B, C, H, W) difference, intensities in [0, 1]); scalar."""
    _check_img("disp", disp)
    if not gamma >= 0.0:
        raise ValueError(f"need gamma >= 0, got {gamma!r}")
    d = _mean_normalised(disp)
    dx = (d[..., :, 1:] - d[..., :, :-1]).abs()
    dy = (d[..., 1:, :] - d[..., :-1, :]).abs()
    ix = (image[..., :, 1:] - image[..., :, :-1]).abs().mean(1, keepdim=True)
    iy = (image[..., 1:, :] - image[..., :-1, :]).abs().mean(1, keepdim=True)
    return (dx * torch.exp(-gamma * ix)).mean() + (dy * torch.exp(-gamma * iy)).mean()


def smoothness_edge_aware_second_order(disp: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """Second-order smoothness of mean-normalised disparity (B, 1, H, W): |d_xx| and |d_yy|
    down-weighted by exp(-|central image difference|); zero on planes of constant disparity
    slope (a road, a facade seen at an angle); scalar."""
    _check_img("disp", disp)
    d = _mean_normalised(disp)
    dxx = (d[..., :, 2:] - 2 * d[..., :, 1:-1] + d[..., :, :-2]).abs()
    dyy = (d[..., 2:, :] - 2 * d[..., 1:-1, :] + d[..., :-2, :]).abs()
    ix = (image[..., :, 2:] - image[..., :, :-2]).abs().mean(1, keepdim=True)
    iy = (image[..., 2:, :] - image[..., :-2, :]).abs().mean(1, keepdim=True)
    return (dxx * torch.exp(-ix)).mean() + (dyy * torch.exp(-iy)).mean()


def smoothness_first_order(x: torch.Tensor) -> torch.Tensor:
    """L1 of first differences of (B, C, H, W) (flow, masks); scalar."""
    _check_img("x", x)
    if x.shape[1] == 0:
        return x.new_zeros(())
    return (x[..., :, 1:] - x[..., :, :-1]).abs().mean() + (x[..., 1:, :] - x[..., :-1, :]).abs().mean()


def smoothness_second_order(x: torch.Tensor) -> torch.Tensor:
    """L1 of second differences (xx, yy) of (B, C, H, W) (the paper's depth smoothness); scalar."""
    _check_img("x", x)
    dxx = x[..., :, 2:] - 2 * x[..., :, 1:-1] + x[..., :, :-2]
    dyy = x[..., 2:, :] - 2 * x[..., 1:-1, :] + x[..., :-2, :]
    return dxx.abs().mean() + dyy.abs().mean()


def sqrt_sparsity(field: torch.Tensor) -> torch.Tensor:
    """Li et al. 2020's sparsity of a motion field (their ``sqrt_sparsity``): field (B, C, H, W)
    -> mean over b, c, x of 2 m_bc sqrt(1 + |f_bc(x)| / m_bc), m_bc = mean_x |f_bc(x)| taken as
    a constant (no gradient). Near zero it is an L1 penalty (gradient sign(f) as f -> 0), far from
    the channel's mean it grows like a square root, so a field that is large on a few pixels
    costs less than one spread evenly with the same mean. An all-zero channel gives 0 (its m is
    0; ``EPS`` keeps the division finite). Scalar, in the field's units."""
    _check_img("field", field)
    mag = field.abs()
    m = mag.mean(dim=(-2, -1), keepdim=True).detach()
    return (2.0 * m * torch.sqrt(1.0 + mag / (m + EPS))).mean()


def smoothness_l2_gradient(field: torch.Tensor) -> torch.Tensor:
    """Total variation of a (B, C, H, W) field with the L2 norm of its forward differences over
    (channels, x, y): mean over b, x of sqrt(sum_c (dx f_c)^2 + (dy f_c)^2) on the (H-1) x (W-1)
    pixels that have both (Li et al. 2020's motion-field smoothness without the wrap-around;
    the sum over channels and the ``EPS`` inside the root are ours: a rigid object's field is
    one vector and only its outline costs). Scalar, in the field's units."""
    _check_img("field", field)
    dx = field[..., :-1, 1:] - field[..., :-1, :-1]
    dy = field[..., 1:, :-1] - field[..., :-1, :-1]
    return torch.sqrt((dx ** 2 + dy ** 2).sum(1) + EPS ** 2).mean()


def fb_depth_consistency(depth_t: torch.Tensor, w_z: torch.Tensor, depth_t1: torch.Tensor, coords: torch.Tensor,
                         valid: torch.Tensor) -> torch.Tensor:
    """|d_t + W_t - d_t+1(x + U, y + V)| averaged over ``valid`` pixels (metres); scalar.

    depth_t, w_z, valid (B, 1, H, W); depth_t1 (B, 1, H, W); coords (B, 2, H, W) pixels in t+1.
    """
    sampled, inside = G.warp_backward(depth_t1, coords)
    return masked_mean((depth_t + w_z - sampled).abs(), valid * inside)


def _valid_depth(gt: torch.Tensor) -> torch.Tensor:
    return torch.isfinite(gt) & (gt > 0)


def depth_supervision(pred: torch.Tensor, gt: torch.Tensor, log: bool) -> torch.Tensor:
    """Masked L1 between predicted and ground-truth depth (B, 1, H, W), on log depth if ``log``."""
    if pred.shape != gt.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} differ")
    valid = _valid_depth(gt)
    safe_gt = torch.where(valid, gt, torch.ones_like(gt))
    if log:
        err = (torch.log(pred.clamp(min=EPS)) - torch.log(safe_gt)).abs()
    else:
        err = (pred - safe_gt).abs()
    return masked_mean(err, valid)


def egomotion_supervision(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """Mean over the batch of |t(E)| (m) + angle(R(E)) (rad), E = inv(gt) pred, (B, 4, 4) each;
    ``valid`` (B,) selects pairs with ground truth."""
    t_err, r_err = G.relative_motion_error(pred, torch.where(torch.isfinite(gt), gt, torch.eye(4, dtype=gt.dtype, device=gt.device)))
    err = t_err + r_err
    if valid is None:
        return err.mean()
    return masked_mean(err, valid.to(err.dtype))


def flow_supervision(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Masked L1 between predicted and ground-truth flow (B, 2, H, W); NaN in gt = invalid."""
    if pred.shape != gt.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} differ")
    valid = torch.isfinite(gt).all(1, keepdim=True)
    err = (pred - torch.nan_to_num(gt)).abs().sum(1, keepdim=True)
    return masked_mean(err, valid)


@dataclass
class ScaleResult:
    """Geometry of one scale: flow (B, 2, h, w), coords, w_z (B, 1, h, w), valid (B, 1, h, w)."""

    flow: torch.Tensor
    coords: torch.Tensor
    w_z: torch.Tensor
    valid: torch.Tensor
    warped: torch.Tensor
    #: (B, 3, h, w) metres: what the object motions add to each point before the camera motion,
    #: X' - X (None without object motions: no masks, or a known motion replacing them all)
    object_displacement: torch.Tensor | None = None


def _moved_points(depth: torch.Tensor, intr_n: torch.Tensor, cfg: SfMNetConfig, motion,
                  known_cam1_from_cam0: torch.Tensor | None, camera_cam1_from_cam0: torch.Tensor | None
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Frame t's points (B, 3, h, w) metres, the same points moved into frame t+1's camera, and
    the object displacement X' - X (or None); arguments as in :func:`pair_geometry`."""
    pts = G.backproject(depth, intr_n)
    if known_cam1_from_cam0 is not None:
        return pts, G.transform_points(known_cam1_from_cam0, pts), None

    def camera(points: torch.Tensor) -> torch.Tensor:
        if camera_cam1_from_cam0 is not None:
            return G.transform_points(camera_cam1_from_cam0, points)
        return G.rigid_transform(points, motion.cam_rot, motion.cam_trans, motion.cam_pivot, cfg.pivot_mode)

    if not motion.masks.shape[1]:
        return pts, camera(pts), None
    masks = _to_resolution(motion.masks, depth.shape[-2:])
    trans = motion.obj_trans
    if trans.dim() == 5:  # a translation per pixel, resized like the masks
        b, k = trans.shape[:2]
        trans = _to_resolution(trans.flatten(1, 2), depth.shape[-2:]).view(b, k, 3, *depth.shape[-2:])
    if cfg.object_motion_frame == "camera":
        # X'' = C(X) + sum_k m_k (M_k(X) - C(X)): the same as the scene frame's form with
        # the object motions C^-1 M_k (C is affine), so X' - X = R_c^T (X'' - C(X))
        cam_only = camera(pts)
        moved = G.apply_object_motions(pts, masks, motion.obj_rot, trans, motion.obj_pivot, cfg.pivot_mode,
                                       base=cam_only)
        rot_c = camera_cam1_from_cam0[:, :3, :3] if camera_cam1_from_cam0 is not None else motion.cam_rot
        displacement = torch.einsum("bji,bjhw->bihw", rot_c, moved - cam_only)
    else:
        pts_obj = G.apply_object_motions(pts, masks, motion.obj_rot, trans, motion.obj_pivot, cfg.pivot_mode)
        moved = camera(pts_obj)
        displacement = pts_obj - pts
    return pts, moved, displacement


def pair_geometry(depth: torch.Tensor, source: torch.Tensor, intr_n: torch.Tensor, cfg: SfMNetConfig, motion=None,
                  known_cam1_from_cam0: torch.Tensor | None = None,
                  camera_cam1_from_cam0: torch.Tensor | None = None) -> ScaleResult:
    """Move frame t's points by the predicted (or known) motion and warp ``source`` back.

    depth (B, 1, h, w) at this scale; source (B, 3, h, w) image of frame t+1 (or the right
    camera) at this scale; intr_n (B, 4) for this scale. ``known_cam1_from_cam0`` (B, 4, 4)
    replaces the whole motion (no object motions); ``camera_cam1_from_cam0`` (B, 4, 4) only
    the predicted camera motion, after the predicted object motions (``camera_motion_gt``).
    """
    pts, moved, displacement = _moved_points(depth, intr_n, cfg, motion, known_cam1_from_cam0, camera_cam1_from_cam0)
    flow, coords, w_z, in_front = G.flow_from_points(moved, pts, intr_n)
    warped, inside = G.warp_backward(source, coords)
    in_front = in_front.to(inside.dtype)
    valid = inside * in_front if cfg.mask_out_of_view else in_front
    return ScaleResult(flow=flow, coords=coords, w_z=w_z, valid=valid, warped=warped,
                       object_displacement=displacement)


def warp_parallax(depth: torch.Tensor, intr_n: torch.Tensor, cfg: SfMNetConfig, motion=None,
                  known_cam1_from_cam0: torch.Tensor | None = None,
                  camera_cam1_from_cam0: torch.Tensor | None = None) -> torch.Tensor:
    """How far each pixel's warp moves per unit of log depth: |d coords / d log Z| (B, 1, h, w)
    in pixels of this scale, exact, no gradient. Arguments as in :func:`pair_geometry`.

    Every motion here (the camera's rigid motion about its pivot, the masked object motions) maps
    a pixel's point X = Z r affinely, X'' = A X + c with A, c independent of depth, so
    dX'' / dlog Z = A X = X'' - c, where c is the point moved from depth 0; the projection's
    derivative then gives d(u, v) = (fx w, fy h) (dX'' z'' - X'' dz'') / z''^2 (per component).
    For a camera motion alone it is the part of the flow that the translation makes (a rotation's
    flow does not depend on depth): near the focus of expansion of a forward-moving camera, and
    far away, it is a fraction of a pixel, and so is the photometric gradient there.
    """
    _check_img("depth", depth)
    with torch.no_grad():
        d = depth.detach()
        _, moved, _ = _moved_points(d, intr_n, cfg, motion, known_cam1_from_cam0, camera_cam1_from_cam0)
        _, origin, _ = _moved_points(torch.zeros_like(d), intr_n, cfg, motion, known_cam1_from_cam0,
                                     camera_cam1_from_cam0)
        dm = moved - origin
        h, w = d.shape[-2:]
        z = moved[:, 2].clamp(min=G.MIN_PROJECTION_DEPTH)
        fx, fy = intr_n[:, 2].view(-1, 1, 1) * w, intr_n[:, 3].view(-1, 1, 1) * h
        du = fx * (dm[:, 0] * z - moved[:, 0] * dm[:, 2]) / z ** 2
        dv = fy * (dm[:, 1] * z - moved[:, 1] * dm[:, 2]) / z ** 2
        return torch.sqrt(du ** 2 + dv ** 2).unsqueeze(1)


def parallax_gradient_scale(parallax: torch.Tensor, max_boost: float) -> torch.Tensor:
    """Per-pixel factor (B, 1, h, w) in [1, max_boost] for the photometric gradient of depth:
    each image's median of ``parallax`` (B, 1, h, w) >= 0, pixels per log depth, divided by the
    pixel's, at least 1 and at most ``max_boost`` (>= 1). A pixel of the median's parallax or more
    keeps its gradient; one of a quarter of it gets 4 x (at most ``max_boost``); zero parallax
    gets ``max_boost``."""
    _check_img("parallax", parallax)
    if not max_boost >= 1.0:
        raise ValueError(f"max_boost must be >= 1, got {max_boost!r}")
    if (parallax < 0).any() or not torch.isfinite(parallax).all():
        raise ValueError("parallax must be finite and >= 0")
    med = parallax.flatten(1).median(dim=1).values.view(-1, 1, 1, 1)
    return (med / parallax.clamp_min(1e-12)).clamp(1.0, max_boost)


def scale_gradient(x: torch.Tensor, factor: torch.Tensor) -> torch.Tensor:
    """``x`` unchanged (exactly) in the forward pass; its gradient multiplied by ``factor``
    (broadcast to x, no gradient) in the backward pass."""
    return x.detach() + (x - x.detach()) * factor.detach()


def _to_resolution(maps: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
    """(B, C, H, W) full-resolution motion maps (masks, per-pixel translations) at a depth map's
    resolution: average-pooled to a coarser one, bilinear to a finer one."""
    if tuple(maps.shape[-2:]) == tuple(hw):
        return maps
    if maps.shape[-1] > hw[-1]:
        return F.adaptive_avg_pool2d(maps, hw)
    return F.interpolate(maps, size=hw, mode="bilinear", align_corners=False)


def upsample_depth(depth: torch.Tensor, factor: int) -> torch.Tensor:
    """Depth (B, 1, h, w) metres -> (B, 1, factor h, factor w), bilinear in disparity (1 / depth)
    with pixel centres aligned (``align_corners=False``, the half-pixel rule of
    :func:`~.geometry.rescale_normalized_intrinsics`); ``factor`` 1 returns ``depth``."""
    _check_img("depth", depth)
    if isinstance(factor, bool) or not isinstance(factor, int) or factor < 1:
        raise ValueError(f"factor must be an integer >= 1, got {factor!r}")
    if factor == 1:
        return depth
    return 1.0 / F.interpolate(1.0 / depth, scale_factor=factor, mode="bilinear", align_corners=False)


def trimmed_mask(err: torch.Tensor, mask: torch.Tensor, trim: float) -> torch.Tensor:
    """Drop each image's ``trim`` fraction of highest-error pixels from ``mask``.

    ``err``: (B, 1, H, W) per-pixel error (any unit, no gradient needed); ``mask``: (B, 1, H, W)
    with 1 where a pixel counts (any value > 0 counts). Returns the mask (same dtype) times 1
    where ``err`` is at most the image's threshold, the k-th smallest error of its n counted
    pixels with k = max(1, ceil((1 - trim) n)), else 0: at least k pixels stay (more only on ties
    with the threshold). An image with no counted pixel keeps its all-zero mask. ``trim`` in
    [0, 1); 0 returns ``mask`` unchanged.
    """
    if err.dim() != 4 or err.shape[1] != 1 or mask.shape != err.shape:
        raise ValueError(f"need err and mask of the same shape (B, 1, H, W), got {tuple(err.shape)} and "
                         f"{tuple(mask.shape)}")
    if not 0.0 <= trim < 1.0:
        raise ValueError(f"need 0 <= trim < 1, got {trim!r}")
    if trim == 0.0:
        return mask
    e = err.detach().flatten(1)  # (B, HW)
    counted = (mask > 0).flatten(1)
    k = torch.ceil((1.0 - trim) * counted.sum(dim=1).to(torch.float64)).long().clamp_min(1)  # (B,)
    thr = e.masked_fill(~counted, float("inf")).sort(dim=1).values.gather(1, (k - 1).view(-1, 1))  # inf if none
    keep = (e <= thr).view_as(mask)
    return mask * keep.to(mask.dtype)


def min_reprojection_error(errors: list[torch.Tensor], valids: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-pixel minimum of photometric errors over the sources where each is valid.

    errors, valids: lists of (B, 1, h, w), one per source (valid in {0, 1}). Returns (the
    minimum over the valid sources, 0 where none is; (B, 1, h, w) float 1 where some source
    is valid). The gradient reaches the chosen source only (monodepth2's per-pixel minimum).
    """
    if not errors or len(errors) != len(valids):
        raise ValueError(f"need one validity map per error map, got {len(errors)} and {len(valids)}")
    inf = torch.full_like(errors[0], float("inf"))
    best = torch.stack([torch.where(v > 0, e, inf) for e, v in zip(errors, valids)]).amin(dim=0)
    any_valid = torch.stack([v > 0 for v in valids]).any(dim=0)
    return torch.where(any_valid, best, torch.zeros_like(best)), any_valid.to(errors[0].dtype)


def hypothesis_motions(motion, hw: tuple[int, int]) -> list:
    """``mask_competition``'s hypotheses: copies of ``motion`` (a MotionOutput with K >= 1 masks)
    whose masks (B, K, h, w) at resolution ``hw`` select, for the whole image, no object (the
    camera motion alone) and then object 1, ..., K: a list of K + 1 motions."""
    b, k = motion.masks.shape[:2]
    if k < 1:
        raise ValueError("mask_competition needs at least one object motion")
    out = []
    for i in range(k + 1):
        masks = motion.masks.new_zeros(b, k, *hw)
        if i:
            masks[:, i - 1] = 1.0
        out.append(replace(motion, masks=masks))
    return out


def _window_mean(err: torch.Tensor, valid: torch.Tensor, window: int) -> torch.Tensor:
    """The mean of ``err`` (B, 1, h, w) over the valid pixels of each pixel's ``window`` x
    ``window`` neighbourhood (zero padding: pixels outside the image do not count); inf where
    the pixel itself or its whole neighbourhood is invalid; ``window`` 1 returns ``err`` with inf
    where invalid."""
    inf = torch.full_like(err, float("inf"))
    if window == 1:
        return torch.where(valid > 0, err, inf)
    v = (valid > 0).to(err.dtype)
    num = F.avg_pool2d(torch.where(v > 0, err, torch.zeros_like(err)), window, 1, window // 2)
    den = F.avg_pool2d(v, window, 1, window // 2)
    return torch.where((v > 0) & (den > 0), num / den.clamp_min(1e-12), inf)


def competition_assignment(errors: list[torch.Tensor], valids: list[torch.Tensor], margin: float,
                           static_errors: list[torch.Tensor] = (), static_valids: list[torch.Tensor] = (),
                           window: int = 1) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Each pixel's error under the hypothesis that explains it (``mask_competition``).

    errors, valids: K + 1 maps (B, 1, h, w) each (valid in {0, 1}): the camera motion alone
    first, then the camera motion after object motion k = 1..K. Object k claims a pixel where
    it is valid, its error is the lowest of the valid objects' (the first on ties), and it is
    below (1 - ``margin``) x the camera-only error (any valid error where the camera-only warp
    is invalid). ``static_errors`` / ``static_valids`` (maps of the same shape, no gradient
    needed): more static explanations, as the camera motion alone with the depth rescaled; the
    object must then beat (1 - ``margin``) x the lowest valid one of them and the camera-only
    error, while an unclaimed pixel keeps the camera-only error. With ``window`` w > 1 (odd) the
    comparisons take each map's mean over the valid pixels of the w x w neighbourhood instead of
    the pixel's own value (a rigid motion that explains a patch, not a chance match of one
    pixel), the returned error staying per pixel. Returns (the error (B, 1, h, w):
    the claiming object's, else the camera-only one, the gradient reaching that hypothesis only;
    the validity (B, 1, h, w) float: 1 where the chosen hypothesis is valid; the claims
    (B, K, h, w) float in {0, 1}, at most one per pixel).
    """
    if len(errors) < 2 or len(errors) != len(valids) or len(static_errors) != len(static_valids):
        raise ValueError(f"need K + 1 >= 2 error maps and as many validity maps, got {len(errors)} and {len(valids)} "
                         f"(and {len(static_errors)} and {len(static_valids)} static ones)")
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"need 0 <= margin < 1, got {margin!r}")
    shape = errors[0].shape
    maps = list(zip(errors, valids)) + list(zip(static_errors, static_valids))
    if any(e.shape != shape or v.shape != shape for e, v in maps) or shape[1] != 1:
        raise ValueError(f"every error and validity map must be (B, 1, h, w) like the first, {tuple(shape)}")
    if isinstance(window, bool) or not isinstance(window, int) or window < 1 or window % 2 == 0:
        raise ValueError(f"need an odd integer window >= 1, got {window!r}")
    with torch.no_grad():
        cam = _window_mean(errors[0], valids[0], window)
        for e, v in zip(static_errors, static_valids):
            cam = torch.minimum(cam, _window_mean(e, v, window))
        obj = torch.cat([_window_mean(e, v, window) for e, v in zip(errors[1:], valids[1:])], dim=1)  # (B, K, h, w)
        best, idx = obj.min(dim=1, keepdim=True)
        claimed = torch.isfinite(best) & ((best < (1.0 - margin) * cam) | torch.isinf(cam))
        claims = F.one_hot(idx[:, 0], obj.shape[1]).permute(0, 3, 1, 2).to(errors[0].dtype) * claimed
    chosen = torch.cat(errors[1:], dim=1).gather(1, idx)
    err = torch.where(claimed, chosen, errors[0])
    valid = torch.where(claimed, torch.ones_like(valids[0]), valids[0])
    return torch.where(valid > 0, err, torch.zeros_like(err)), valid.to(errors[0].dtype), claims


def competing_warps(depth: torch.Tensor, target: torch.Tensor, source: torch.Tensor, intr_n: torch.Tensor,
                    cfg: SfMNetConfig, motion, compete: bool = True,
                    camera_cam1_from_cam0: torch.Tensor | None = None
                    ) -> tuple[torch.Tensor, torch.Tensor, ScaleResult, torch.Tensor | None]:
    """``mask_competition``'s photometric error of one scale: ``source`` (B, 3, h, w) warped to
    ``target`` (B, 3, h, w) under each of :func:`hypothesis_motions` of ``motion``, with depth
    (B, 1, h, w) metres and intr_n (B, 4) of this scale (``camera_cam1_from_cam0`` as in
    :func:`pair_geometry`). Returns (the error (B, 1, h, w) and validity (B, 1, h, w) of
    :func:`competition_assignment`, the camera-only warp's geometry, the claims (B, K, h, w));
    with ``compete`` False the camera-only warp's error, validity and geometry, and None.

    The object hypotheses warp with the depth detached: a pixel's depth learns from the camera
    motion alone, where no object claims it, and not at all where one does, so that a static
    region cannot move to another hypothesis together with its depth (an object motion that adds
    a fraction of the camera's translation explains it as well at a depth scaled by as much). On
    the built-in streets that did not make the claims purer: by step 400 the objects claimed
    50 / 38 % of the pixels without the detach and 46 / 37 % with it (margins 0.2 / 0.4), on the
    moving objects no more often than elsewhere (benchmarks/sfmnet_claims_probe.py).

    With ``cfg.mask_competition_depth_scales`` the camera motion alone also warps with the depth
    (detached) multiplied by each factor, and an object claims a pixel only where it beats all of
    them (:func:`competition_assignment`'s ``static_errors``): an object motion that adds a
    fraction of the camera's translation does what a rescaled depth does, and so claims the
    pixels whose depth is off, not the moving ones."""
    hyps = hypothesis_motions(motion, tuple(depth.shape[-2:]))
    geos = [pair_geometry(depth if i == 0 else depth.detach(), source, intr_n, cfg, m,
                          camera_cam1_from_cam0=camera_cam1_from_cam0)
            for i, m in enumerate(hyps if compete else hyps[:1])]
    errs = [photometric_error(target, g.warped, cfg.ssim, cfg.ssim_alpha) for g in geos]
    if not compete:
        return errs[0], geos[0].valid, geos[0], None
    static_e, static_v = rescaled_static_errors(depth, target, source, intr_n, cfg, cfg.mask_competition_depth_scales,
                                                hyps[0], camera_cam1_from_cam0=camera_cam1_from_cam0)
    err, valid, claims = competition_assignment(errs, [g.valid for g in geos], cfg.mask_competition_margin,
                                                static_e, static_v, cfg.mask_competition_window)
    return err, valid, geos[0], claims


def rescaled_static_errors(depth: torch.Tensor, target: torch.Tensor, source: torch.Tensor, intr_n: torch.Tensor,
                           cfg: SfMNetConfig, scales, motion=None, known_cam1_from_cam0: torch.Tensor | None = None,
                           camera_cam1_from_cam0: torch.Tensor | None = None
                           ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """The photometric errors and validities (B, 1, h, w) each of ``source`` warped to ``target``
    with the depth (B, 1, h, w, detached) multiplied by each of ``scales``, under ``motion`` or a
    known motion as in :func:`pair_geometry`; no gradient. ``mask_competition``'s extra static
    explanations (:func:`competition_assignment`'s ``static_errors``)."""
    errs, valids = [], []
    with torch.no_grad():
        for f in scales:
            g = pair_geometry(depth.detach() * f, source, intr_n, cfg, motion, known_cam1_from_cam0,
                              camera_cam1_from_cam0=camera_cam1_from_cam0)
            errs.append(photometric_error(target, g.warped, cfg.ssim, cfg.ssim_alpha))
            valids.append(g.valid)
    return errs, valids


#: :func:`static_depth_sweep`'s log depth factors, and the factor that stands for the point at infinity
DEPTH_SWEEP_LOG = tuple(-1.5 + 0.25 * i for i in range(19))
DEPTH_SWEEP_INFINITY = 1e4
#: :func:`farther_static_pixels`: the best factor above e^this, its error below (1 - margin) x the depth's own
FARTHER_STATIC_LOG = 1.0
FARTHER_STATIC_MARGIN = 0.2
#: :func:`under_ground_static_pixels` judges only pixels where a point at the ground's depth warps at
#: least this many pixels per unit of log depth (:func:`warp_parallax`): about its displacement from
#: the point at infinity, below which two frames cannot tell the ground from a point beyond it. 0:
#: every pixel; floors of 0.5 / 1 px cost recall (0.25 / 0.21 against 0.28) and gained no precision
#: (0.62 / 0.61 against 0.63; benchmarks/sfmnet_sweep_probe.py --under-ground, the preset's
#: seq_nomasks seed 0): the lead vehicles sit near the focus of expansion too
UNDER_GROUND_MIN_PARALLAX_PX = 0.0


def static_depth_sweep(depth: torch.Tensor, target: torch.Tensor, source: torch.Tensor, intr_n: torch.Tensor,
                       cfg: SfMNetConfig, camera=None, known_cam1_from_cam0: torch.Tensor | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Each pixel's best static depth along its epipolar line, relative to ``depth``; no gradient.

    ``source`` (B, 3, h, w) is warped to ``target`` under a camera-only motion (``camera``, a
    MotionOutput without object motions, or ``known_cam1_from_cam0`` (B, 4, 4)) with ``depth``
    (B, 1, h, w) metres multiplied by each factor exp(:data:`DEPTH_SWEEP_LOG`) and by
    :data:`DEPTH_SWEEP_INFINITY` (the point at infinity), through
    :func:`rescaled_static_errors`. Returns (B, h, w) each: the log factor of the lowest
    photometric error (log 1e4 for infinity), that error, and the error at factor 1; inf where a
    warp leaves the image (a pixel invalid at factor 1 has inf there)."""
    scales = tuple(math.exp(x) for x in DEPTH_SWEEP_LOG) + (DEPTH_SWEEP_INFINITY,)
    logs = torch.tensor(DEPTH_SWEEP_LOG + (math.log(DEPTH_SWEEP_INFINITY),), dtype=depth.dtype, device=depth.device)
    errs, valids = rescaled_static_errors(depth, target, source, intr_n, cfg, scales, camera,
                                          known_cam1_from_cam0=known_cam1_from_cam0)
    e = torch.cat([torch.where(v > 0, x, torch.full_like(x, math.inf)) for x, v in zip(errs, valids)], dim=1)
    best, arg = e.min(dim=1)
    return logs[arg], best, e[:, DEPTH_SWEEP_LOG.index(0.0)]


def farther_static_pixels(depth: torch.Tensor, target: torch.Tensor, source: torch.Tensor, intr_n: torch.Tensor,
                          cfg: SfMNetConfig, camera=None, known_cam1_from_cam0: torch.Tensor | None = None
                          ) -> torch.Tensor:
    """(B, h, w) bool, no gradient: the pixels whose best static depth (:func:`static_depth_sweep`,
    same arguments) lies more than e^:data:`FARTHER_STATIC_LOG` times beyond ``depth`` with an
    error below (1 - :data:`FARTHER_STATIC_MARGIN`) times the error at ``depth``: what a moving
    object that two frames see as a far static point looks like (benchmarks/sfmnet_sweep_probe.py:
    precision 0.38 on the moving objects of the built-in streets under a trained seq_nomasks)."""
    return _farther(*static_depth_sweep(depth, target, source, intr_n, cfg, camera, known_cam1_from_cam0))


def _farther(best_log: torch.Tensor, best: torch.Tensor, at_depth: torch.Tensor) -> torch.Tensor:
    """:func:`farther_static_pixels`' rule on :func:`static_depth_sweep`'s three (B, h, w) maps."""
    return torch.isfinite(at_depth) & (best_log > FARTHER_STATIC_LOG) & (best < (1.0 - FARTHER_STATIC_MARGIN) * at_depth)


def under_ground_static_pixels(depth: torch.Tensor, target: torch.Tensor, source: torch.Tensor,
                               intr_n: torch.Tensor, cfg: SfMNetConfig, cam1_from_cam0: torch.Tensor,
                               camera=None, min_parallax_px: float = UNDER_GROUND_MIN_PARALLAX_PX,
                               sweep: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
    """(B, h, w) bool, no gradient: the pixels whose best static explanation is impossible.

    The pixels of :func:`farther_static_pixels` (their best static depth along the epipolar
    line, :func:`static_depth_sweep`, lies more than e^:data:`FARTHER_STATIC_LOG` times beyond
    ``depth`` and explains frame t+1 better by :data:`FARTHER_STATIC_MARGIN`) where that depth
    also lies under the ground of the pixel's row (:func:`~.ground.under_ground`, margin 0): the
    network's own ground, :func:`~.ground.ground_line_through` of ``depth``'s disparity held at the
    horizon of the camera motion (:func:`~.ground.horizon_row`). A static point there would stand
    behind the ground it occludes, so the pixel moves (or its texture misleads the sweep). The
    rule presumes a depth whose ground agrees with the camera motion (a trained network's road,
    the best-seen part of a street); a depth uniformly too near for the motion puts the true
    static scene beyond its ground, and the rule then flags static pixels. Only pixels where a point
    at that ground's depth warps at least ``min_parallax_px`` per unit of log depth
    (:func:`warp_parallax`) count: where it moves less, near the horizon, two frames cannot tell
    the ground from a point beyond it.

    ``depth``: (B, 1, h, w) metres; ``target`` / ``source``: (B, 3, h, w) frames t and t+1;
    ``intr_n``: (B, 4); ``cam1_from_cam0``: (B, 4, 4) the camera motion of the pair (for the
    horizon); ``camera``: the MotionOutput to warp with (None: ``cam1_from_cam0`` itself, a known
    motion); ``sweep``: :func:`static_depth_sweep`'s result for these same arguments, when the
    caller has it already (it is the costly part: a warp per depth factor). Measured offline
    (benchmarks/sfmnet_sweep_probe.py --under-ground, the preset's seq_nomasks seed 0, 12
    training drives): precision 0.63 on the moving objects at recall 0.28, against 0.38 / 0.35
    for :func:`farther_static_pixels` alone.
    """
    known = cam1_from_cam0 if camera is None else None
    best_log, best, at_depth = sweep if sweep is not None else \
        static_depth_sweep(depth, target, source, intr_n, cfg, camera, known)
    h = depth.shape[2]
    with torch.no_grad():
        disp = 1.0 / depth.detach()
        swept = disp / torch.exp(best_log).unsqueeze(1)  # the best static depth's disparity
        horizon = horizon_row(cam1_from_cam0, intr_n, h)
        line = ground_line_through(disp, ground_rows(h), horizon)
        # margin 0: the swept depth is already more than e times the network's, on a grid of
        # factors 1.28 apart; any point beyond the ground's depth counts
        flagged = _farther(best_log, best, at_depth) & under_ground(swept, line, horizon, margin=0.0)
        if min_parallax_px <= 0.0:
            return flagged
        v = torch.arange(h, dtype=disp.dtype, device=disp.device).view(1, 1, h, 1)
        ground = line[:, 0].view(-1, 1, 1, 1) * v + line[:, 1].view(-1, 1, 1, 1)  # (B, 1, h, 1)
        ground_depth = (1.0 / ground.clamp_min(1.0 / DEPTH_SWEEP_INFINITY)).expand_as(depth)
        return flagged & (warp_parallax(ground_depth, intr_n, cfg, camera, known)[:, 0] >= min_parallax_px)


def camera_only(motion, hw: tuple[int, int]):
    """``motion`` (a MotionOutput) without its object motions: itself when it has no masks, else
    :func:`hypothesis_motions`' first (every mask zero, at resolution ``hw``)."""
    return motion if motion.masks.shape[1] == 0 else hypothesis_motions(motion, hw)[0]


def identity_error(target: torch.Tensor, source: torch.Tensor, cfg: SfMNetConfig, prev: torch.Tensor | None = None,
                   prev_ok: torch.Tensor | None = None) -> torch.Tensor:
    """Auto-masking's unwarped error (B, 1, h, w): the photometric error of ``target`` against
    ``source`` (B, 3, h, w) as they are, and with ``prev`` (frame t-1) the minimum of both where
    ``prev_ok`` (B, 1, 1, 1) is set; no gradient."""
    with torch.no_grad():
        ident = photometric_error(target, source, cfg.ssim, cfg.ssim_alpha)
        if prev is not None:
            ident = torch.where(prev_ok > 0, torch.minimum(ident, photometric_error(target, prev, cfg.ssim,
                                                                                    cfg.ssim_alpha)), ident)
    return ident


#: keeps :func:`mask_assignment_loss`'s logarithms finite
MASK_BCE_EPS = 1e-6


def mask_assignment_loss(masks: torch.Tensor, claims: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy -[c log m + (1 - c) log(1 - m)] of masks (B, K, h, w) in [0, 1]
    (clamped to [1e-6, 1 - 1e-6]) against claims (B, K, h, w) in {0, 1} (no gradient), the mean
    over the K masks and the pixels where ``valid`` (B, 1, h, w) is set (0 if none); nats."""
    if masks.dim() != 4 or claims.shape != masks.shape or valid.shape != (masks.shape[0], 1, *masks.shape[2:]):
        raise ValueError(f"need masks and claims (B, K, h, w) and valid (B, 1, h, w), got {tuple(masks.shape)}, "
                         f"{tuple(claims.shape)} and {tuple(valid.shape)}")
    m = masks.clamp(MASK_BCE_EPS, 1.0 - MASK_BCE_EPS)
    c = claims.detach()
    bce = -(c * torch.log(m) + (1.0 - c) * torch.log(1.0 - m))
    return masked_mean(bce, valid)


def _ground_truth_cameras(cfg: SfMNetConfig, batch: dict) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``camera_motion_gt``: the batch's cam1_from_cam0 (B, 4, 4) and, with ``min_reprojection``,
    its tm1_from_t (B, 4, 4) (else None), after checking that every pair that counts has them."""
    if not bool((batch["cam_valid"] > 0).all()):
        raise ValueError(f"camera_motion_gt needs the ground-truth camera motion of every training pair, but "
                         f"{int((batch['cam_valid'] <= 0).sum())} of the batch's {len(batch['cam_valid'])} pairs have "
                         "no poses (train on a dataset with world_from_cam for every frame)")
    if not cfg.min_reprojection:
        return batch["cam1_from_cam0"], None
    if "tm1_from_t" not in batch:
        raise ValueError("camera_motion_gt with min_reprojection needs tm1_from_t in the batch (a dataset built with "
                         "with_prev=True)")
    missing = (batch["prev_valid"] > 0) & (batch["prev_cam_valid"] <= 0)
    if bool(missing.any()):
        raise ValueError(f"camera_motion_gt needs the ground-truth motion to frame t-1, but {int(missing.sum())} pairs "
                         "with a previous frame have no poses for it")
    return batch["cam1_from_cam0"], batch["tm1_from_t"]


def moving_gt_at(batch: dict, hw: tuple[int, int]) -> torch.Tensor:
    """(B, 1, h, w) {0, 1}: the batch's true moving-object masks ``masks_t`` (B, K, H, W) merged
    over K and pooled to ``hw`` by maximum (a pixel of ``hw`` is moving where any pixel it pools
    is: ``moving_pixels_gt_dropped``)."""
    if "masks_t" not in batch:
        raise ValueError("moving_pixels_gt_dropped needs the true moving-object masks masks_t in the batch "
                         "(a dataset built with masks_k >= 1 from frames with an instance_mask)")
    m = batch["masks_t"]
    if m.ndim != 4:
        raise ValueError(f"masks_t must be (B, K, H, W), got {tuple(m.shape)}")
    merged = m.amax(dim=1, keepdim=True)
    return merged if tuple(merged.shape[-2:]) == tuple(hw) else F.adaptive_max_pool2d(merged, hw)


def sfmnet_losses(cfg: SfMNetConfig, batch: dict, depths: list[torch.Tensor], motion, depths_t1=None, motion_prev=None,
                  auto_mask: bool | None = None, competition: bool | None = None
                  ) -> tuple[torch.Tensor, dict[str, float], ScaleResult]:
    """Weighted total loss, its terms (floats, unweighted) and the full-resolution geometry.

    ``batch``: image_t, image_t1 (B, 3, H, W); intr_n (B, 4); optional cam1_from_cam0 (B, 4, 4)
    (stereo: the known baseline; sequences: ground truth for egomotion supervision, with
    ``cam_valid`` (B,)); depth_t (B, 1, H, W) gt; flow (B, 2, H, W) gt; for the
    ``photometric_stereo`` term (sequence variants) image_r (B, 3, H, W), right_from_left
    (B, 4, 4) and stereo_valid (B,).

    ``photometric_stereo`` is the same per-scale photometric error as ``photometric`` (SSIM
    option included, no auto-masking), with the right frame warped by the known rig
    transform instead of frame t+1 by the predicted motion; pairs without a right partner
    (``stereo_valid`` 0) do not count.

    ``min_reprojection`` (sequence variants; ``batch`` has image_tm1 (B, 3, H, W) and
    prev_valid (B,), ``motion_prev`` is the motion output of the pair (t-1, t) in time order,
    whose inverted camera motion warps frame t-1, or with ``prev_pair_reversed`` of (t, t-1),
    whose camera and object motions warp it, its masks joining the mask terms):
    frame t-1 warped that way is a second source, and the ``photometric`` term takes the
    per-pixel minimum of the two errors (:func:`min_reprojection_error`); with ``auto_mask``
    the identity error is the minimum over both neighbours too. ``auto_mask`` switches
    auto-masking for this call; None takes ``cfg.auto_mask`` as it is, without the schedule
    ``cfg.auto_mask_from_step``, which a training loop applies by passing
    ``train.auto_mask_on(cfg, step)``.

    With ``cfg.camera_motion_gt`` the batch's ground-truth camera motions replace the predicted
    ones: ``cam1_from_cam0`` for frame t+1, ``tm1_from_t`` for frame t-1 (``min_reprojection``),
    after the predicted object motions where the source has them; every pair needs them
    (``cam_valid``, and ``prev_cam_valid`` where ``prev_valid``). (``cfg.object_masks_gt``: the
    training loop has the motion network use the batch's ``masks_t``, so ``motion`` carries them.)

    ``object_motion_sparsity`` and ``object_motion_smooth`` (seq_masks) regularise the full-
    resolution object displacement field of the t+1 source (``ScaleResult.object_displacement``)
    divided per pair by the norm of the camera translation used (predicted, or the true one with
    ``camera_motion_gt``; no gradient through it; at least ``MIN_CAMERA_TRANSLATION_M``):
    :func:`sqrt_sparsity` and :func:`smoothness_l2_gradient` of it. ``object_translation_l1``
    (seq_masks) is the mean over pairs and objects (and pixels, for per-pixel translations) of
    the L1 norm of the predicted object translation t_k in units of that camera translation.

    With ``cfg.photometric_upscale`` = u > 1 the batch's images are at u x the depth's
    resolution (a dataset built with ``upscale=u``): the finest photometric term warps them at
    that resolution with ``depths[0]`` upsampled (:func:`upsample_depth`), the term of scale s >= 1
    uses them pooled by u 2^s, the smoothness terms the images pooled to each depth map's
    resolution; the returned geometry is then the upsampled one's. With
    ``cfg.multi_scale_full_res`` every scale's photometric terms warp the finest images with that
    scale's depth upsampled to them (by u 2^s).

    ``cfg.moving_pixels_gt_dropped`` (a diagnostic) drops the batch's true moving pixels
    (:func:`moving_gt_at`) from the photometric term of every scale, after auto-masking.

    ``cfg.photometric_trim`` drops each image's highest-error pixels from the photometric term of
    every scale, after min-reprojection and auto-masking (:func:`trimmed_mask`).

    ``cfg.parallax_grad_boost`` > 1 multiplies, per scale, the gradient that the ``photometric``
    term (both sources) sends to each pixel's depth by :func:`parallax_gradient_scale` of the
    t+1 warp's :func:`warp_parallax`; the loss's value, the stereo and smoothness terms and the
    motion's gradient are unchanged.

    ``ground_bound`` is :func:`~.ground.ground_bound` of the finest disparity ``1 / depths[0]``.

    With ``cfg.mask_competition`` the t+1 source is warped under each of
    :func:`hypothesis_motions` at every scale and each pixel takes the error of the hypothesis
    that :func:`competition_assignment` picks; ``mask_assignment`` is :func:`mask_assignment_loss`
    of ``motion.masks`` against the input scale's claims, over the pixels valid there. The
    returned geometry is then the camera-only warp's. ``competition`` switches it for this call
    (a training loop passes ``train.mask_competition_on(cfg, step)``; while off, the camera motion
    alone warps and ``mask_assignment`` is 0); None takes ``cfg.mask_competition`` as it is.

    ``ground_straight`` is :func:`~.ground.ground_straightness` of the finest disparity at the
    horizon row of the pair's camera motion (the predicted one, or the true one with
    ``camera_motion_gt``).

    ``upright_faces`` is :func:`~.upright.upright_faces` of the finest disparity, its ground line
    held at the horizon row of the pair's camera motion (the predicted one, or the true one with
    ``camera_motion_gt``), as ``contact_horizon="camera_motion"`` holds it.

    ``contact_prior`` is :func:`~.contact.contact_prior` of the finest disparity over the regions
    of ``cfg.contact_regions``: "unexplained" - :func:`~.contact.connected_regions` of the
    input scale's :func:`~.contact.unexplained_pixels` (after min-reprojection, against the
    identity error of the same neighbours; only while auto-masking is on in this call, else
    the term is 0), "unexplained_far" - the same pixels where also :func:`farther_static_pixels`
    holds for frame t+1 under the camera motion alone, "object_masks" -
    :func:`~.contact.mask_regions` of ``motion.masks``. With
    ``cfg.contact_horizon="camera_motion"`` its ground line is held at the horizon row of the
    pair's camera motion (:func:`~.ground.horizon_row` of the predicted motion, or of the true
    one with ``camera_motion_gt``; :func:`~.ground.ground_line_through`).
    """
    w = cfg.weights
    img_t, img_t1, intr = batch["image_t"], batch["image_t1"], batch["intr_n"]
    up = cfg.photometric_upscale
    h, wd = depths[0].shape[-2:]  # the networks' resolution, which intr_n is normalised for
    if up > 1 and tuple(img_t.shape[-2:]) != (up * h, up * wd):
        raise ValueError(f"photometric_upscale={up}: images {tuple(img_t.shape)} should be {up} x the depth's "
                         f"{(h, wd)} (a dataset built with upscale={up})")
    stereo = cfg.variant is Variant.STEREO
    known = batch["cam1_from_cam0"] if stereo else None
    with_right = bool(w.photometric_stereo)  # sequence variants only (the configuration checks)
    if with_right and "image_r" not in batch:
        raise ValueError("the photometric_stereo term needs image_r, right_from_left and stereo_valid in the batch "
                         "(a dataset built with with_right=True)")
    with_prev = cfg.min_reprojection  # sequence variants only (the configuration checks)
    if with_prev and ("image_tm1" not in batch or motion_prev is None):
        raise ValueError("min_reprojection needs image_tm1 and prev_valid in the batch (a dataset built with "
                         "with_prev=True) and the motion of the pair (t-1, t)")
    reversed_prev = with_prev and cfg.prev_pair_reversed
    use_auto_mask = cfg.auto_mask if auto_mask is None else auto_mask
    competing = cfg.mask_competition and motion is not None and known is None
    compete = competing and (competition is None or competition)
    claims0 = claims_valid0 = None  # the input scale's claims and their validity (mask_competition)
    gt_next, gt_prev = _ground_truth_cameras(cfg, batch) if cfg.camera_motion_gt else (None, None)
    tm1_from_t = None
    if with_prev and not reversed_prev:
        tm1_from_t = gt_prev if gt_prev is not None else G.invert_motion(motion_prev.cam1_from_cam0(cfg.pivot_mode))
    terms: dict[str, torch.Tensor] = {}
    photo, photo_r, smooth_e, smooth_e2, smooth_2 = [], [], [], [], []
    full = None
    regions = None  # the contact prior's objects on frame t at the networks' resolution
    for s in range(cfg.scales):
        f = 2 ** s  # the depth map's down-sampling
        # the images' pooling for this scale's photometric terms, and the depth map's upsampling to them
        fi = 1 if s == 0 or cfg.multi_scale_full_res else up * f
        t_s = F.avg_pool2d(img_t, fi) if fi > 1 else img_t
        t1_s = F.avg_pool2d(img_t1, fi) if fi > 1 else img_t1
        d = upsample_depth(depths[s], up * f // fi)  # factor 1 (itself) where the images are pooled to it
        if d.shape[-2:] != t_s.shape[-2:]:
            raise ValueError(f"scale {s}: depth {tuple(d.shape)} does not match image {tuple(t_s.shape)}")
        intr_s = G.rescale_normalized_intrinsics(intr, (h, wd), tuple(t_s.shape[-2:])) if d.shape[-2:] != (h, wd) else intr
        d_photo = d  # the depth that warps the temporal sources, its gradient boosted where parallax is small
        if cfg.parallax_grad_boost > 1.0:
            parallax = warp_parallax(d, intr_s, cfg, motion, known, camera_cam1_from_cam0=gt_next)
            d_photo = scale_gradient(d, parallax_gradient_scale(parallax, cfg.parallax_grad_boost))
        if competing:
            err, mask, geo, claims = competing_warps(d_photo, t_s, t1_s, intr_s, cfg, motion, compete, gt_next)
            if s == 0:
                claims0, claims_valid0 = claims, mask
        else:
            geo = pair_geometry(d_photo, t1_s, intr_s, cfg, motion, known, camera_cam1_from_cam0=gt_next)
            err = photometric_error(t_s, geo.warped, cfg.ssim, cfg.ssim_alpha)
            mask = geo.valid
        if with_prev:
            tm1_s = F.avg_pool2d(batch["image_tm1"], fi) if fi > 1 else batch["image_tm1"]
            prev_ok = batch["prev_valid"].view(-1, 1, 1, 1).to(err.dtype)
            geo_p = (pair_geometry(d_photo, tm1_s, intr_s, cfg, motion_prev, camera_cam1_from_cam0=gt_prev)
                     if reversed_prev else pair_geometry(d_photo, tm1_s, intr_s, cfg, known_cam1_from_cam0=tm1_from_t))
            err_p = photometric_error(t_s, geo_p.warped, cfg.ssim, cfg.ssim_alpha)
            err, mask = min_reprojection_error([err, err_p], [mask, geo_p.valid * prev_ok])
        if use_auto_mask:
            with torch.no_grad():
                ident = identity_error(t_s, t1_s, cfg, tm1_s if with_prev else None, prev_ok if with_prev else None)
                under_regions = bool(w.contact_prior) and cfg.contact_regions == "under_ground"
                if s == 0 and (cfg.auto_mask_under_ground or under_regions):
                    cam = camera_only(motion, tuple(d.shape[-2:])) if gt_next is None else None
                    cam4 = gt_next if gt_next is not None else motion.cam1_from_cam0(cfg.pivot_mode)
                    impossible0 = under_ground_static_pixels(d, t_s, t1_s, intr_s, cfg, cam4, cam)
                    if under_regions:
                        regions = connected_regions(impossible0)
                if w.contact_prior and cfg.contact_regions in ("unexplained", "unexplained_far") and s == 0:
                    pixels = unexplained_pixels(err.detach(), ident, mask)
                    if cfg.contact_regions == "unexplained_far":
                        cam = camera_only(motion, tuple(d.shape[-2:])) if gt_next is None else None
                        pixels = pixels & farther_static_pixels(d, t_s, t1_s, intr_s, cfg, cam, gt_next)
                    regions = connected_regions(pixels)
                mask = mask * (err.detach() < (1.0 - cfg.auto_mask_margin) * ident + AUTO_MASK_TIE_BREAK).to(mask.dtype)
                if cfg.auto_mask_under_ground:  # the input scale's flags, pooled (any) to this scale
                    drop = impossible0 if s == 0 else \
                        F.adaptive_max_pool2d(impossible0[:, None].to(mask.dtype), tuple(mask.shape[-2:]))[:, 0] > 0
                    mask = mask * (~drop)[:, None].to(mask.dtype)
        if cfg.moving_pixels_gt_dropped:  # a diagnostic: the true moving pixels of frame t, pooled (any)
            mask = mask * (moving_gt_at(batch, tuple(mask.shape[-2:])) == 0).to(mask.dtype)
        if cfg.photometric_trim:
            mask = trimmed_mask(err, mask, cfg.photometric_trim)
        photo.append(masked_mean(err, mask))
        if with_right:
            r_s = F.avg_pool2d(batch["image_r"], fi) if fi > 1 else batch["image_r"]
            geo_r = pair_geometry(d, r_s, intr_s, cfg, known_cam1_from_cam0=batch["right_from_left"])
            err_r = photometric_error(t_s, geo_r.warped, cfg.ssim, cfg.ssim_alpha)
            photo_r.append(masked_mean(err_r, geo_r.valid * batch["stereo_valid"].view(-1, 1, 1, 1).to(err_r.dtype)))
        # smoothness on the depth map of this scale, edges from the image pooled to it
        d_net, t_net = depths[s], (F.avg_pool2d(img_t, up * f) if up * f > 1 else img_t)
        if w.smooth_disp_edge:
            smooth_e.append(smoothness_edge_aware(1.0 / d_net, t_net, cfg.smooth_edge_gamma) / f)
        if w.smooth_disp2_edge:
            smooth_e2.append(smoothness_edge_aware_second_order(1.0 / d_net, t_net) / f)
        if w.smooth_depth2:
            smooth_2.append(smoothness_second_order(d_net) / f)
        if s == 0:
            full = geo
    terms["photometric"] = torch.stack(photo).mean()
    if photo_r:
        terms["photometric_stereo"] = torch.stack(photo_r).mean()
    if smooth_e:
        terms["smooth_disp_edge"] = torch.stack(smooth_e).mean()
    if smooth_e2:
        terms["smooth_disp2_edge"] = torch.stack(smooth_e2).mean()
    if smooth_2:
        terms["smooth_depth2"] = torch.stack(smooth_2).mean()
    if w.smooth_flow:
        terms["smooth_flow"] = smoothness_first_order(full.flow)
    # the masks on frame t: those of (t, t+1), and of (t, t-1) when that pair runs reversed
    masks_t = [m.masks for m in (motion, motion_prev if reversed_prev else None) if m is not None and m.masks.shape[1]]
    if w.smooth_mask and masks_t:
        terms["smooth_mask"] = torch.stack([smoothness_first_order(m) for m in masks_t]).mean()
    if w.mask_assignment and competing:
        terms["mask_assignment"] = (mask_assignment_loss(motion.masks, claims0, claims_valid0) if claims0 is not None
                                    else motion.masks.sum() * 0.0)
    if w.mask_sparsity and masks_t:
        terms["mask_sparsity"] = torch.stack([m.mean() for m in masks_t]).mean()
    if motion is not None and motion.masks.shape[1] and (w.object_translation_l1 or w.object_motion_sparsity
                                                         or w.object_motion_smooth):
        # the norm of the pair's camera translation (B,), the unit of the object-motion terms
        cam_norm = (gt_next[:, :3, 3] if gt_next is not None else motion.cam_trans).detach().norm(dim=1) \
            .clamp_min(MIN_CAMERA_TRANSLATION_M)
        if w.object_translation_l1:
            l1 = motion.obj_trans.abs().sum(dim=2).flatten(1).mean(dim=1)  # (B,): mean over objects (and pixels)
            terms["object_translation_l1"] = (l1 / cam_norm).mean()
        field = full.object_displacement / cam_norm.view(-1, 1, 1, 1)  # in camera translations
        if w.object_motion_sparsity:
            terms["object_motion_sparsity"] = sqrt_sparsity(field)
        if w.object_motion_smooth:
            terms["object_motion_smooth"] = smoothness_l2_gradient(field)
    disp0 = 1.0 / depths[0]  # the finest disparity, which the ground priors take
    if w.ground_bound:
        terms["ground_bound"] = ground_bound(disp0)
    if w.contact_prior and cfg.contact_regions == "object_masks" and motion is not None and motion.masks.shape[1]:
        regions = mask_regions(motion.masks)
    # the horizon row of the pair's camera motion and the ground line held at it, once for every
    # prior that holds its line there
    contact_held = bool(w.contact_prior) and regions is not None and cfg.contact_horizon == "camera_motion"
    horizon = held_line = None
    if contact_held or w.ground_straight or w.upright_faces:
        horizon = horizon_row(gt_next if gt_next is not None else motion.cam1_from_cam0(cfg.pivot_mode), intr, h)
        if contact_held or w.upright_faces:
            held_line = ground_line_through(disp0, ground_rows(h), horizon)
    if w.contact_prior:  # 0 while there are no regions (before auto-masking starts)
        terms["contact_prior"] = (contact_prior(disp0, regions, one_sided=cfg.contact_one_sided,
                                                min_lift=cfg.contact_min_lift, per_column=cfg.contact_per_column,
                                                fitted_rows_only=cfg.contact_fitted_rows_only,
                                                line=held_line if contact_held else None)
                                  if regions is not None else depths[0].sum() * 0.0)
    if w.ground_straight:
        terms["ground_straight"] = ground_straightness(disp0, horizon)
    if w.upright_faces:
        terms["upright_faces"] = upright_faces(disp0, held_line, horizon, cfg.upright_min_lift, cfg.upright_max_step)
    if w.fb_consistency and depths_t1 is not None:
        terms["fb_consistency"] = fb_depth_consistency(depths[0], full.w_z, depths_t1[0], full.coords, full.valid)
    if w.depth_sup and batch.get("depth_t") is not None:
        terms["depth_sup"] = depth_supervision(depths[0], batch["depth_t"], cfg.depth_sup_log)
    if w.egomotion_sup and motion is not None and batch.get("cam1_from_cam0") is not None:
        pred = motion.cam1_from_cam0(cfg.pivot_mode)
        terms["egomotion_sup"] = egomotion_supervision(pred, batch["cam1_from_cam0"], batch.get("cam_valid"))
    if w.flow_sup and batch.get("flow") is not None:
        terms["flow_sup"] = flow_supervision(full.flow, batch["flow"])
    total = sum(getattr(w, name) * value for name, value in terms.items())
    return total, {k: float(v.detach()) for k, v in terms.items()}, full
