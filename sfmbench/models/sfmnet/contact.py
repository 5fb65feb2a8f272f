"""A ground-contact prior on depth (the ``contact_prior`` loss term, off in the presets).

Geometry. An object standing on flat ground (a vehicle, a pole, a facade) touches it at its
lowest visible image row v_c, where its depth is the ground's: 1 / g(v_c), with g the ground's
disparity line of :mod:`.ground` (linear in the row for a camera without roll; fitted to the
prediction's own lower rows, no gradient). A face of the object that looks at the camera is
vertical, so it keeps that depth up to the object's top. Nothing else in the images fixes the
depth of an object that moves by itself: its own motion and its distance trade off in the
warp (a vehicle ahead driving at the camera's speed does not move in the image at any
distance), so monocular training sets it by what lowers the photometric error, too far on the
built-in streets. The contact fixes it up to the scene's scale, which the ground line carries.

The term. ``regions`` labels pixels of frame t (0 = none; 1, 2, ... one object each, per
image). For each region r with at least ``min_pixels`` pixels, lowest row v_r (the largest row
index among its pixels) and g(v_r) > 0 (its contact lies below the horizon):

    contact_prior = sum_r n_r |mean_{p in r} log disp_p - log g(v_r)| / sum_r n_r

the pixel-weighted mean over those regions of the L1 distance between the region's mean log
disparity and the ground's log disparity at its contact row; 0 when no region qualifies. The
mean, not each pixel, is pulled, so the object keeps its own shape (a side face that recedes, a
roof). It is scale-free (a common factor on every disparity leaves it unchanged) and uses no
label: a geometric prior, which a table row still names.

Regions (``contact_regions`` in the configuration): ``"unexplained"`` - 8-connected components
of the pixels that the warp explains no better than standing still (monodepth2's auto-mask
drops them: the photometric error under the predicted motion is at least the unwarped one's),
the photometric term's own evidence of independent motion or of no texture; ``"unexplained_far"``
- the same pixels where, moreover, a static point more than e times farther than predicted
explains frame t+1 better (:func:`~.losses.farther_static_pixels`: a moving object that two
frames see as a far static point); ``"under_ground"`` - components of the pixels whose farther
static explanation would moreover lie under the ground of their own row
(:func:`~.losses.under_ground_static_pixels`; no auto-mask test);
``"object_masks"`` - seq_masks' masks above 0.5 (with ``object_masks_gt`` the true moving
objects: a diagnostic).

It assumes what :mod:`.ground` does (a forward-looking camera without roll over flat ground in
its lower rows) and that the regions stand on that ground; it is wrong for indoor or hand-held
recordings.

Measured (docs/sfmnet_learning.md; benchmarks/sfmnet_contact_probe.py and the ``*_contact*`` runs
of benchmarks/sfmnet_learning.py): the true moving objects of the test frames set to the
contact depth of a trained ``seq_nomasks``' own line halve their error (0.40 -> 0.20). In
training, the term on the true objects taught the depth network their depth (moving pixels
0.275 against 0.370), but every run also met it by bending the line the term reads (its
horizon rose from row 22 to rows 1-20 of 64), and the static scene got worse; on the
unexplained regions (a third of them on moving objects) the static scene collapsed. With the
line held at the camera motion's horizon (``contact_horizon="camera_motion"``) the term on the
true objects no longer costs the static scene on average (seeds 0-2: 0.272 / 0.237 / 0.240 in
all, moving pixels 0.255 / 0.280 / 0.243), but on the unexplained regions, or on those that a
farther static point explains (``"unexplained_far"``), the static scene still collapsed (0.413,
0.351; ``seq_nomasks`` 0.262); on the ``"under_ground"`` regions (with those pixels also out of
the photometric term) it lost on every seed: 0.288 / 0.329 / 0.318 (static 0.273 / 0.311 / 0.301,
moving 0.335 / 0.418 / 0.374; seq_nomasks 0.262 / 0.271 / 0.276).
"""
from __future__ import annotations

import numpy as np
import torch

from .ground import GROUND_QUANTILE, GROUND_ROWS_FRAC, check_positive_disparity, ground_line, ground_rows

#: a region counts only with at least this many pixels (at the networks' resolution)
CONTACT_MIN_PIXELS = 20
CONTACT_REGIONS = ("unexplained", "unexplained_far", "under_ground", "object_masks")
#: where the ground line crosses the horizon (``SfMNetConfig.contact_horizon``)
CONTACT_HORIZONS = ("fitted", "camera_motion")


def _check_regions(disp: torch.Tensor, regions: torch.Tensor) -> None:
    if disp.dim() != 4 or disp.shape[1] != 1:
        raise ValueError(f"disparity must be (B, 1, H, W), got shape {tuple(disp.shape)}")
    if tuple(regions.shape) != (disp.shape[0], *disp.shape[2:]):
        raise ValueError(f"regions must be (B, H, W) = {(disp.shape[0], *disp.shape[2:])}, got {tuple(regions.shape)}")
    if regions.dtype.is_floating_point or regions.dtype == torch.bool:
        raise ValueError(f"regions must be integer labels, got {regions.dtype}")
    if bool((regions < 0).any()):
        raise ValueError("region labels must be >= 0 (0 = no region)")


def contact_prior(disp: torch.Tensor, regions: torch.Tensor, rows_frac: float = GROUND_ROWS_FRAC,
                  quantile: float = GROUND_QUANTILE, min_pixels: int = CONTACT_MIN_PIXELS,
                  one_sided: bool = False, min_lift: float | None = None, per_column: bool = False,
                  fitted_rows_only: bool = False, line: torch.Tensor | None = None) -> torch.Tensor:
    """Scalar: the ground-contact prior (module docstring) of ``disp`` over ``regions``.

    ``one_sided``: only a region farther than its contact counts, relu(log g - mean log disp)
    in place of the absolute difference (a region in front of its contact is left alone).
    ``min_lift``: only a region that stands up from the ground counts: the mean over its
    pixels of min(log(disp / g(row)), 1) (1 where g(row) <= 0, above the horizon), each
    pixel against the ground of its own row, must exceed it (no gradient). A patch of the
    road itself lies on the line (lift 0), a vehicle or a facade in front of the ground behind
    it (lift > 0); None: every region counts. ``per_column``: each column of a region is a
    region of its own (its lowest pixel the contact, its mean log disparity pulled; the size
    and lift tests stay the whole region's): a vertical surface standing on the ground, seen
    by a camera without pitch or roll, has one depth per image column (a side facade that
    recedes along the street, a vehicle's side), where the whole region's mean would pull its
    far part to the contact of its nearest. ``fitted_rows_only``: only groups whose contact
    lies among the rows the line was fitted on count (the line interpolated, not extrapolated
    towards the horizon, where a small error in its slope is a large one in depth). ``line``:
    (B, 2) the ground line (a, b) to use in place of the fitted one (e.g.
    :func:`~.ground.ground_line_through` a horizon the camera motion gives), for the contacts and
    ``min_lift``.

    ``disp``: (B, 1, H, W) positive finite disparity (1 / depth, any unit); ``regions``: (B, H,
    W) integer labels >= 0, per image (0 = no region). The ground line is
    :func:`~.ground.ground_line` over the lowest :func:`~.ground.ground_rows` rows (no
    gradient), so the gradient reaches only the regions' pixels.
    """
    _check_regions(disp, regions)
    check_positive_disparity(disp)
    if min_pixels < 1:
        raise ValueError(f"need min_pixels >= 1, got {min_pixels}")
    b, _, h, w = disp.shape
    lab = regions.to(device=disp.device, dtype=torch.long)
    per_image = int(lab.max()) + 1
    n_ids = b * per_image
    inside = lab.flatten() > 0
    ids = (lab + per_image * torch.arange(b, device=disp.device).view(b, 1, 1)).flatten()[inside]
    log_disp = torch.log(disp[:, 0]).flatten()[inside]
    rows = torch.arange(h, device=disp.device).view(1, h, 1).expand(b, h, w).flatten()[inside]
    fit_rows = ground_rows(h, rows_frac)
    if line is None:
        line = ground_line(disp, fit_rows, quantile)  # (B, 2)
    elif tuple(line.shape) != (b, 2) or not bool(torch.isfinite(line).all()):
        raise ValueError(f"line must be (B, 2) = ({b}, 2) and finite, got {tuple(line.shape)}")
    line = line.detach().to(disp.dtype)
    count = torch.bincount(ids, minlength=n_ids)
    keep = count >= min_pixels  # (n_ids,): the regions that count
    if min_lift is not None:
        lift = pixel_lift(disp, line).flatten()[inside]
        mean_lift = torch.zeros(n_ids, dtype=disp.dtype, device=disp.device).index_add(0, ids, lift) \
            / count.clamp_min(1).to(disp.dtype)
        keep = keep & (mean_lift > min_lift)
    groups, n_groups, image = ids, n_ids, torch.arange(n_ids, device=disp.device) // per_image
    if per_column:
        cols = torch.arange(w, device=disp.device).view(1, 1, w).expand(b, h, w).flatten()[inside]
        groups, n_groups = ids * w + cols, n_ids * w
        image = torch.arange(n_groups, device=disp.device) // (per_image * w)
        keep = keep.repeat_interleave(w)
    n = torch.bincount(groups, minlength=n_groups)
    sum_log = torch.zeros(n_groups, dtype=disp.dtype, device=disp.device).index_add(0, groups, log_disp)
    lowest = torch.full((n_groups,), -1, dtype=torch.long, device=disp.device).scatter_reduce(0, groups, rows, "amax")
    g = line[image, 0] * lowest.to(disp.dtype) + line[image, 1]
    ok = keep & (n > 0) & (g > 0)
    if fitted_rows_only:
        ok = ok & (lowest >= h - fit_rows)
    if not bool(ok.any()):
        return disp.sum() * 0.0
    n_ok = n[ok].to(disp.dtype)
    residual = torch.log(g[ok]) - sum_log[ok] / n_ok  # > 0: the group lies beyond its contact
    residual = torch.relu(residual) if one_sided else residual.abs()
    return (residual * n_ok).sum() / n_ok.sum()


def pixel_lift(disp: torch.Tensor, line: torch.Tensor) -> torch.Tensor:
    """How far each pixel stands up from the ground of its own row, no gradient.

    ``disp``: (B, 1, H, W) positive disparity; ``line``: (B, 2) the ground line (a, b) of
    :func:`~.ground.ground_line`. Returns (B, H, W): min(log(disp / g(v)), 1) with g(v) = a v + b
    the ground of row v, and 1 where g(v) <= 0 (above the horizon).
    """
    if disp.dim() != 4 or disp.shape[1] != 1 or tuple(line.shape) != (disp.shape[0], 2):
        raise ValueError(f"need disparity (B, 1, H, W) and line (B, 2), got {tuple(disp.shape)} and {tuple(line.shape)}")
    with torch.no_grad():
        h = disp.shape[2]
        g_row = line[:, :1, None] * torch.arange(h, dtype=disp.dtype, device=disp.device).view(1, h, 1) \
            + line[:, 1:, None]  # (B, h, 1)
        return torch.where(g_row > 0, torch.log(disp[:, 0] / g_row.clamp_min(1e-12)).clamp(max=1.0),
                           torch.ones_like(disp[:, 0]))


def connected_regions(pixels: torch.Tensor, min_pixels: int = CONTACT_MIN_PIXELS) -> torch.Tensor:
    """(B, H, W) bool -> (B, H, W) int64 labels of its 8-connected components per image (1, 2,
    ...), 0 elsewhere and on components of fewer than ``min_pixels`` pixels. No gradient (OpenCV
    on the CPU)."""
    import cv2

    if pixels.dim() != 3 or pixels.dtype != torch.bool:
        raise ValueError(f"pixels must be (B, H, W) bool, got {tuple(pixels.shape)} {pixels.dtype}")
    out = np.zeros(tuple(pixels.shape), np.int64)
    for i, img in enumerate(pixels.detach().cpu().numpy().astype(np.uint8)):
        n, lab, stats, _ = cv2.connectedComponentsWithStats(img, connectivity=8)
        keep = np.zeros(n, np.int64)
        big = [j for j in range(1, n) if stats[j, cv2.CC_STAT_AREA] >= min_pixels]
        keep[big] = np.arange(1, len(big) + 1)
        out[i] = keep[lab]
    return torch.from_numpy(out).to(pixels.device)


def unexplained_pixels(err: torch.Tensor, ident: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) photometric error under the predicted motion, unwarped error, validity (0/1)
    -> (B, H, W) bool: valid pixels whose warped error is at least the unwarped one (those
    auto-masking drops). No gradient."""
    if err.shape != ident.shape or err.shape != valid.shape or err.dim() != 4 or err.shape[1] != 1:
        raise ValueError(f"err, ident and valid must be the same (B, 1, H, W), got {tuple(err.shape)}, "
                         f"{tuple(ident.shape)}, {tuple(valid.shape)}")
    with torch.no_grad():
        return ((valid > 0) & (err >= ident))[:, 0]


def mask_regions(masks: torch.Tensor) -> torch.Tensor:
    """(B, K, H, W) masks in [0, 1] -> (B, H, W) int64 labels: k + 1 where mask k is above 0.5
    (the lowest such k), 0 where none is. No gradient."""
    if masks.dim() != 4:
        raise ValueError(f"masks must be (B, K, H, W), got {tuple(masks.shape)}")
    with torch.no_grad():
        on = masks > 0.5
        first = on.to(torch.int8).argmax(dim=1)
        return torch.where(on.any(dim=1), first + 1, torch.zeros_like(first)).to(torch.long)
