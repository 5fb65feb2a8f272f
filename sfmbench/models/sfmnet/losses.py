"""SfM-Net losses: each term a pure function, and :func:`sfmnet_losses` that weights them.

Shapes: images (B, 3, H, W) in [0, 1]; depth (B, 1, H, W) metres (gt: 0 or NaN = invalid);
flow (B, 2, H, W) pixels (gt: NaN = invalid); transforms (B, 4, 4).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from . import geometry as G
from .config import SfMNetConfig, Variant

SSIM_C1 = 0.01 ** 2
SSIM_C2 = 0.03 ** 2
#: Tiny noise on the identity error so auto-masking breaks ties in favour of the warp (monodepth2).
AUTO_MASK_TIE_BREAK = 1e-5
EPS = 1e-7
#: weight of DSSIM in the SSIM photometric error (monodepth's)
SSIM_ALPHA = 0.85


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


def photometric_error(target: torch.Tensor, warped: torch.Tensor, use_ssim: bool) -> torch.Tensor:
    """Per-pixel error (B, 1, H, W) of images (B, 3, H, W) in [0, 1]: L1 (paper) or
    ``SSIM_ALPHA`` DSSIM + (1 - ``SSIM_ALPHA``) L1 (monodepth), channel means."""
    _check_img("target", target)
    l1 = (target - warped).abs().mean(1, keepdim=True)
    if not use_ssim:
        return l1
    return SSIM_ALPHA * dssim(target, warped).mean(1, keepdim=True) + (1 - SSIM_ALPHA) * l1


def _mean_normalised(disp: torch.Tensor) -> torch.Tensor:
    """Each (B, 1, H, W) disparity map divided by its own mean (scale-free smoothness)."""
    return disp / (disp.mean(dim=(2, 3), keepdim=True) + EPS)


def smoothness_edge_aware(disp: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """First-order smoothness of mean-normalised disparity (B, 1, H, W), down-weighted at image
    edges by exp(-|dI|) (Godard et al.; |dI| the channel mean of the image's (B, C, H, W)
    difference, intensities in [0, 1]); scalar."""
    _check_img("disp", disp)
    d = _mean_normalised(disp)
    dx = (d[..., :, 1:] - d[..., :, :-1]).abs()
    dy = (d[..., 1:, :] - d[..., :-1, :]).abs()
    ix = (image[..., :, 1:] - image[..., :, :-1]).abs().mean(1, keepdim=True)
    iy = (image[..., 1:, :] - image[..., :-1, :]).abs().mean(1, keepdim=True)
    return (dx * torch.exp(-ix)).mean() + (dy * torch.exp(-iy)).mean()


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


@dataclass
class ScaleResult:
    """Geometry of one scale: flow (B, 2, h, w) pixels, coords (B, 2, h, w) pixels of the
    source, w_z (B, 1, h, w) metres, valid (B, 1, h, w), warped (B, 3, h, w) source image."""

    flow: torch.Tensor
    coords: torch.Tensor
    w_z: torch.Tensor
    valid: torch.Tensor
    warped: torch.Tensor


def _to_resolution(maps: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
    """(B, C, H, W) full-resolution masks at a depth map's resolution ``hw``: average-pooled to a
    coarser one, bilinear to a finer one."""
    if tuple(maps.shape[-2:]) == tuple(hw):
        return maps
    if maps.shape[-1] > hw[-1]:
        return F.adaptive_avg_pool2d(maps, hw)
    return F.interpolate(maps, size=hw, mode="bilinear", align_corners=False)


def pair_geometry(depth: torch.Tensor, source: torch.Tensor, intr_n: torch.Tensor, cfg: SfMNetConfig, motion=None,
                  known_cam1_from_cam0: torch.Tensor | None = None) -> ScaleResult:
    """Move frame t's points by the predicted (or known) motion and warp ``source`` back.

    depth (B, 1, h, w) metres at this scale; source (B, 3, h, w) image of frame t+1 (or the
    right camera, or frame t-1) at this scale; intr_n (B, 4) for this scale; ``motion`` a
    :class:`~.networks.MotionOutput` (object motions, eq. 2, then the camera motion, eq. 3);
    ``known_cam1_from_cam0`` (B, 4, 4) replaces the whole motion (no object motions). A pixel
    is valid where its moved point lies in front of the camera and projects inside the source.
    """
    pts = G.backproject(depth, intr_n)
    if known_cam1_from_cam0 is not None:
        moved = G.transform_points(known_cam1_from_cam0, pts)
    else:
        if motion.masks.shape[1]:
            masks = _to_resolution(motion.masks, depth.shape[-2:])
            pts_obj = G.apply_object_motions(pts, masks, motion.obj_rot, motion.obj_trans, motion.obj_pivot)
        else:
            pts_obj = pts
        moved = G.rigid_transform(pts_obj, motion.cam_rot, motion.cam_trans, motion.cam_pivot)
    flow, coords, w_z, in_front = G.flow_from_points(moved, pts, intr_n)
    warped, inside = G.warp_backward(source, coords)
    valid = inside * in_front.to(inside.dtype)
    return ScaleResult(flow=flow, coords=coords, w_z=w_z, valid=valid, warped=warped)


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


def identity_error(target: torch.Tensor, source: torch.Tensor, cfg: SfMNetConfig, prev: torch.Tensor | None = None,
                   prev_ok: torch.Tensor | None = None) -> torch.Tensor:
    """Auto-masking's unwarped error (B, 1, h, w): the photometric error of ``target`` against
    ``source`` (B, 3, h, w) as they are, and with ``prev`` (frame t-1) the minimum of both where
    ``prev_ok`` (B, 1, 1, 1) is set; no gradient."""
    with torch.no_grad():
        ident = photometric_error(target, source, cfg.ssim)
        if prev is not None:
            ident = torch.where(prev_ok > 0, torch.minimum(ident, photometric_error(target, prev, cfg.ssim)), ident)
    return ident




def _check_batch(cfg: SfMNetConfig, batch: dict, motion_prev) -> None:
    """The batch entries that ``cfg``'s terms need (see :func:`sfmnet_losses`)."""
    if cfg.weights.photometric_stereo and "image_r" not in batch:
        raise ValueError("the photometric_stereo term needs image_r, right_from_left and stereo_valid in the batch "
                         "(a dataset built with with_right=True)")
    if cfg.min_reprojection and ("image_tm1" not in batch or motion_prev is None):
        raise ValueError("min_reprojection needs image_tm1 and prev_valid in the batch (a dataset built with "
                         "with_prev=True) and the motion of the pair (t-1, t)")


def _photometric_scale(cfg: SfMNetConfig, batch: dict, images: dict[str, torch.Tensor], depth: torch.Tensor,
                       intr: torch.Tensor, motion, tm1_from_t: torch.Tensor | None, use_auto_mask: bool
                       ) -> tuple[torch.Tensor, torch.Tensor | None, ScaleResult]:
    """One scale's ``photometric`` and ``photometric_stereo`` terms (scalars; the latter None when
    off) and its geometry of frame t+1. ``images``: this scale's image_t, image_t1 and, where the
    batch has them, image_tm1 and image_r (B, 3, h, w); depth (B, 1, h, w) metres; intr (B, 4)."""
    t, t1 = images["image_t"], images["image_t1"]
    known = batch["cam1_from_cam0"] if cfg.variant is Variant.STEREO else None
    geo = pair_geometry(depth, t1, intr, cfg, motion, known)
    err = photometric_error(t, geo.warped, cfg.ssim)
    mask = geo.valid
    prev_ok = None
    if cfg.min_reprojection:
        prev_ok = batch["prev_valid"].view(-1, 1, 1, 1).to(err.dtype)
        geo_p = pair_geometry(depth, images["image_tm1"], intr, cfg, known_cam1_from_cam0=tm1_from_t)
        err_p = photometric_error(t, geo_p.warped, cfg.ssim)
        err, mask = min_reprojection_error([err, err_p], [mask, geo_p.valid * prev_ok])
    if use_auto_mask:
        with torch.no_grad():
            ident = identity_error(t, t1, cfg, images["image_tm1"] if cfg.min_reprojection else None, prev_ok)
            mask = mask * (err.detach() < ident + AUTO_MASK_TIE_BREAK).to(mask.dtype)
    photo = masked_mean(err, mask)
    photo_r = None
    if cfg.weights.photometric_stereo:
        geo_r = pair_geometry(depth, images["image_r"], intr, cfg, known_cam1_from_cam0=batch["right_from_left"])
        err_r = photometric_error(t, geo_r.warped, cfg.ssim)
        photo_r = masked_mean(err_r, geo_r.valid * batch["stereo_valid"].view(-1, 1, 1, 1).to(err_r.dtype))
    return photo, photo_r, geo


def sfmnet_losses(cfg: SfMNetConfig, batch: dict, depths: list[torch.Tensor], motion, depths_t1=None, motion_prev=None,
                  auto_mask: bool | None = None) -> tuple[torch.Tensor, dict[str, float], ScaleResult]:
    """Weighted total loss, its terms (floats, unweighted) and the full-resolution geometry.

    ``batch``: image_t, image_t1 (B, 3, H, W); intr_n (B, 4); cam1_from_cam0 (B, 4, 4) (stereo:
    the known baseline; sequences: ground truth for egomotion supervision, with ``cam_valid``
    (B,)); depth_t (B, 1, H, W) gt; for ``photometric_stereo`` (sequence variants) image_r
    (B, 3, H, W), right_from_left (B, 4, 4) and stereo_valid (B,); for ``min_reprojection``
    image_tm1 (B, 3, H, W) and prev_valid (B,). ``depths``: the structure net's depth per scale,
    scale s (B, 1, H / 2^s, W / 2^s) metres; ``motion``: the pair's MotionOutput (None for
    stereo); ``depths_t1``: frame t+1's depths (``fb_consistency``); ``motion_prev``: the
    MotionOutput of the pair (t-1, t), whose inverted camera motion warps frame t-1.

    Every scale s warps the images average-pooled by 2^s with that scale's depth. The
    ``photometric`` term takes, with ``min_reprojection``, the per-pixel minimum of the t+1 and
    t-1 errors (:func:`min_reprojection_error`), and with auto-masking only the pixels the warp
    explains better than the unwarped neighbours (:func:`identity_error`). ``photometric_stereo``
    is the same error with the right frame warped by the known rig transform, without
    auto-masking; pairs without a right partner (``stereo_valid`` 0) do not count. ``auto_mask``
    switches auto-masking for this call; None takes ``cfg.auto_mask`` without the schedule
    ``cfg.auto_mask_from_step``, which a training loop applies by passing ``train.auto_mask_on``.
    """
    w = cfg.weights
    _check_batch(cfg, batch, motion_prev)
    img_t, intr = batch["image_t"], batch["intr_n"]
    h, wd = depths[0].shape[-2:]  # the networks' resolution, which intr_n is normalised for
    use_auto_mask = cfg.auto_mask if auto_mask is None else auto_mask
    tm1_from_t = G.invert_motion(motion_prev.cam1_from_cam0()) if cfg.min_reprojection else None
    keys = [k for k in ("image_t", "image_t1", "image_tm1", "image_r") if k in batch]
    photo, photo_r, smooth_e, smooth_2 = [], [], [], []
    full = None
    for s in range(cfg.scales):
        f = 2 ** s  # the depth map's down-sampling
        images = {k: F.avg_pool2d(batch[k], f) if f > 1 else batch[k] for k in keys}
        d = depths[s]
        if d.shape[-2:] != images["image_t"].shape[-2:]:
            raise ValueError(f"scale {s}: depth {tuple(d.shape)} does not match image {tuple(images['image_t'].shape)}")
        intr_s = G.rescale_normalized_intrinsics(intr, (h, wd), tuple(d.shape[-2:])) if s else intr
        p, p_r, geo = _photometric_scale(cfg, batch, images, d, intr_s, motion, tm1_from_t, use_auto_mask)
        photo.append(p)
        if p_r is not None:
            photo_r.append(p_r)
        # smoothness on the depth map of this scale, edges from the image pooled to it
        if w.smooth_disp_edge:
            smooth_e.append(smoothness_edge_aware(1.0 / d, images["image_t"]) / f)
        if w.smooth_depth2:
            smooth_2.append(smoothness_second_order(d) / f)
        if s == 0:
            full = geo
    terms: dict[str, torch.Tensor] = {"photometric": torch.stack(photo).mean()}
    if photo_r:
        terms["photometric_stereo"] = torch.stack(photo_r).mean()
    if smooth_e:
        terms["smooth_disp_edge"] = torch.stack(smooth_e).mean()
    if smooth_2:
        terms["smooth_depth2"] = torch.stack(smooth_2).mean()
    if w.smooth_flow:
        terms["smooth_flow"] = smoothness_first_order(full.flow)
    if w.smooth_mask and motion is not None and motion.masks.shape[1]:
        terms["smooth_mask"] = smoothness_first_order(motion.masks)
    if w.fb_consistency and depths_t1 is not None:
        terms["fb_consistency"] = fb_depth_consistency(depths[0], full.w_z, depths_t1[0], full.coords, full.valid)
    if w.depth_sup and batch.get("depth_t") is not None:
        terms["depth_sup"] = depth_supervision(depths[0], batch["depth_t"], cfg.depth_sup_log)
    if w.egomotion_sup and motion is not None and batch.get("cam1_from_cam0") is not None:
        terms["egomotion_sup"] = egomotion_supervision(motion.cam1_from_cam0(), batch["cam1_from_cam0"],
                                                       batch.get("cam_valid"))
    total = sum(getattr(w, name) * value for name, value in terms.items())
    return total, {k: float(v.detach()) for k, v in terms.items()}, full
