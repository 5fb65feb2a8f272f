"""A flat-ground bound on depth (the ``ground_bound`` loss term, off in the presets).

Geometry. A pinhole camera without roll over a flat ground plane, at height h and pitch theta:
the ray through image row v (normalised row coordinate r = (v / H - c_y) / f_y) meets the
ground at depth (camera z) Z_g = h / (r cos theta + sin theta), the same for every column of
the row. So the ground's disparity 1 / Z_g is *linear in the row* (a r + b), and anything
seen in that row in front of the ground (a vehicle, a facade, a pole standing on it) is
nearer along its ray, with a larger disparity: below the horizon the ground is the
smallest disparity of its row. A depth network that pushes a vehicle too far (the street
scenes' failure for objects that move with the camera) puts its lower part under the ground
once it is farther than the ground of those rows.

The bound. :func:`ground_disparity_fit` estimates the ground line from the prediction itself,
without gradient: in each of the image's lowest ``GROUND_ROWS_FRAC`` rows the
``GROUND_QUANTILE`` quantile of the row's disparities (the road covers most of a street
scene's lower rows; a low quantile sits on it while a minority of the row is too far), then a
least-squares line in the row index over those rows. :func:`ground_bound` is the mean over
those rows' pixels of relu(1 - disp / ((1 - GROUND_MARGIN) g(v))): zero wherever a pixel is
at most 1 / (1 - margin) times farther than the ground of its row, and pulling the
disparity of a pixel that lies farther up to the line. It is scale-free (a common factor
on every disparity leaves it unchanged), so it does not fix the metric scale, and it uses
no label: a geometric prior like the smoothness terms, which a table row still names.

A straight-ground prior (the ``ground_straight`` loss term, off in the presets).
:func:`ground_straightness` takes the same row quantiles, with their gradient, and the line held
at the horizon of the pair's camera motion (:func:`ground_line_through`, no gradient): the mean
over the rows below that horizon of |log q(v) - log g(v)|. A flat ground's disparity is linear
in the row and vanishes at the horizon, which a vehicle's camera, travelling parallel to the
ground, sees at its focus of expansion; a depth range compressed in log (disparity ~ truth^k,
k < 1) bends the road's disparity (concave in the row) and lifts the free line's zero above the
horizon. The term pulls the road straight towards the held line: scale-free, no label.
On the 42 built-in test frames (benchmarks/sfmnet_upright_probe.py: the line held at each
drive's true-motion horizon) it is 0.023 on the true depth and 0.064 under fully
self-supervised seq_nomasks (seed 0), whose free line crosses zero a median 4.7 rows above
the focus of expansion (0.7 on the true depth). Trained
(the ``seq_nomasks_straight*`` runs of benchmarks/sfmnet_learning.py, 1500 steps, seed 0) it
lost: weight 0.1 scored 0.365 against 0.262, the depth range more compressed (slope 0.57
against 0.75; the term fell to 0.040), and 0.01 scored 0.275 with the term where the preset
leaves it (0.063).

It assumes a forward-looking camera without roll whose lower rows see mostly flat ground
(KITTI, the built-in streets); it is wrong for indoor or hand-held recordings.

Measured (the ``seq_nomasks_ground`` runs of benchmarks/sfmnet_learning.py): it did not help.
The vehicles that fully self-supervised training puts too far stay in front of the ground
(5 % of their lower-row pixels under the fitted line), so the bound barely touches them.
"""
from __future__ import annotations

import torch

#: the bound and the fit take the image's lowest 40 % of rows (below the horizon in street scenes)
GROUND_ROWS_FRAC = 0.4
#: each row's ground disparity is estimated as this quantile of its disparities
GROUND_QUANTILE = 0.3
#: a pixel counts as under the ground only when it is more than 1 / (1 - margin) times farther
GROUND_MARGIN = 0.1


def _check_disp(disp: torch.Tensor) -> None:
    if disp.dim() != 4 or disp.shape[1] != 1:
        raise ValueError(f"disparity must be (B, 1, H, W), got shape {tuple(disp.shape)}")
    if disp.shape[2] < 2:
        raise ValueError(f"the ground fit needs at least 2 image rows, got {disp.shape[2]}")


def check_positive_disparity(disp: torch.Tensor) -> None:
    """Refuse a disparity map with a value that is not positive and finite (the log of every
    pixel is taken by the ground priors)."""
    with torch.no_grad():
        if not bool(torch.isfinite(disp).all()) or not bool((disp > 0).all()):
            raise ValueError("disparity must be positive and finite everywhere")


def ground_rows(height: int, frac: float = GROUND_ROWS_FRAC) -> int:
    """How many of an image's lowest rows the ground fit and bound use: round(frac H), at least 2."""
    if not 0.0 < frac <= 1.0:
        raise ValueError(f"need 0 < frac <= 1, got {frac!r}")
    return min(height, max(2, round(frac * height)))


def _row_quantiles(disp: torch.Tensor, rows: int, quantile: float, grad: bool = False
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """The points every ground fit goes through: the ``quantile`` of each of the lowest ``rows``
    rows of ``disp`` (B, 1, H, W) over its W pixels (B, rows), without gradient unless ``grad``,
    and those rows' indices (rows,), checked."""
    _check_disp(disp)
    h = disp.shape[2]
    if not 2 <= rows <= h:
        raise ValueError(f"need 2 <= rows <= {h} (the image's height), got {rows}")
    if not 0.0 <= quantile <= 1.0:
        raise ValueError(f"need 0 <= quantile <= 1, got {quantile!r}")
    v = torch.arange(h - rows, h, dtype=disp.dtype, device=disp.device)
    if grad:
        return torch.quantile(disp[:, 0, h - rows:, :], quantile, dim=-1), v
    with torch.no_grad():
        return torch.quantile(disp.detach()[:, 0, h - rows:, :], quantile, dim=-1), v


def _least_squares_line(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """(B, 2): the least-squares line (a, b) through the points (v, q) of each image."""
    vc = v - v.mean()
    slope = (q * vc).sum(dim=1) / (vc * vc).sum()
    return torch.stack([slope, q.mean(dim=1) - slope * v.mean()], dim=1)


def ground_line(disp: torch.Tensor, rows: int, quantile: float = GROUND_QUANTILE) -> torch.Tensor:
    """The ground's disparity line fitted to the image's lowest ``rows`` rows, without gradient.

    ``disp``: (B, 1, H, W) disparity (1 / depth, any unit). Per image, the ``quantile`` of each
    of the lowest ``rows`` rows over its W pixels, then the least-squares line g(v) = a v + b
    through those (row index v, pixel centres 0..H-1, quantile) points. Returns (B, 2): (a, b)
    per image, in the unit of ``disp`` per row and in that unit; g(v) <= 0 above the horizon.
    """
    return _least_squares_line(*_row_quantiles(disp, rows, quantile))


#: a camera motion counts as moving along the ground (its focus of expansion on the horizon) only
#: where the forward part of its centre's displacement is at least this share of the whole
MIN_FORWARD_SHARE = 0.5


def horizon_row(cam1_from_cam0: torch.Tensor, intr_n: torch.Tensor, height: int) -> torch.Tensor:
    """The image row of the horizon of a camera that moves along flat ground, from its motion; no gradient.

    A vehicle's camera travels parallel to the ground, so the direction of travel c (camera 1's
    centre in camera 0's frame, c = -R^T t for cam1_from_cam0 = [R | t]) has the ground's
    vanishing line through its image, the focus of expansion: the horizon lies at the row
    coordinate r = c_y / c_z, image row v = height (c_y_n + f_y_n r) (the normalised
    intrinsics' convention, r = (v / height - c_y_n) / f_y_n, as in :func:`ground_line`), for a
    camera without roll. ``cam1_from_cam0``: (B, 4, 4) in metres; ``intr_n``: (B, 4) normalised
    (cx, cy, fx, fy) for an image of ``height`` rows. Returns (B,): the row (fractional, 0 = the
    top row's centre; it may lie outside the image), NaN where the camera barely moves forward or
    backward (|c_z| below :data:`MIN_FORWARD_SHARE` of |c|, or no motion): no horizon there.
    """
    if cam1_from_cam0.dim() != 3 or tuple(cam1_from_cam0.shape[1:]) != (4, 4):
        raise ValueError(f"cam1_from_cam0 must be (B, 4, 4), got {tuple(cam1_from_cam0.shape)}")
    if tuple(intr_n.shape) != (cam1_from_cam0.shape[0], 4):
        raise ValueError(f"intr_n must be (B, 4) = ({cam1_from_cam0.shape[0]}, 4), got {tuple(intr_n.shape)}")
    if height < 1:
        raise ValueError(f"need height >= 1, got {height}")
    with torch.no_grad():
        rot, t = cam1_from_cam0[:, :3, :3].detach(), cam1_from_cam0[:, :3, 3].detach()
        c = -(rot.transpose(1, 2) @ t.unsqueeze(-1)).squeeze(-1)  # (B, 3) camera 1's centre in camera 0
        forward = c[:, 2].abs() >= MIN_FORWARD_SHARE * c.norm(dim=1)
        forward &= c.norm(dim=1) > 0
        r = c[:, 1] / torch.where(forward, c[:, 2], torch.ones_like(c[:, 2]))
        row = height * (intr_n[:, 1].detach().to(c.dtype) + intr_n[:, 3].detach().to(c.dtype) * r)
        return torch.where(forward, row, torch.full_like(row, float("nan")))


def ground_line_through(disp: torch.Tensor, rows: int, horizon: torch.Tensor,
                        quantile: float = GROUND_QUANTILE) -> torch.Tensor:
    """:func:`ground_line` held at a known horizon row: the line g(v) = a (v - horizon), without gradient.

    ``disp``: (B, 1, H, W) disparity (any unit); ``horizon``: (B,) rows where the ground's
    disparity is 0 (:func:`horizon_row`). Per image, the slope a is the least-squares fit, through
    the horizon, of the ``quantile`` of each of the lowest ``rows`` rows (the points
    :func:`ground_line` fits): a = sum q (v - v_h) / sum (v - v_h)^2. Only the scale is taken
    from the prediction, so a depth network cannot move the horizon by bending its road. Where
    ``horizon`` is NaN the free fit of :func:`ground_line` stands. Returns (B, 2): (a, b) with
    b = -a v_h, as :func:`ground_line` does.
    """
    if tuple(horizon.shape) != (disp.shape[0],):
        raise ValueError(f"horizon must be (B,) = ({disp.shape[0]},), got {tuple(horizon.shape)}")
    return _line_through(*_row_quantiles(disp, rows, quantile), horizon)


def _line_through(q: torch.Tensor, v: torch.Tensor, horizon: torch.Tensor) -> torch.Tensor:
    """(B, 2), no gradient: the least-squares line through the points (v, q) of each image held
    at its ``horizon`` row (the free line where that is NaN), as :func:`ground_line_through`."""
    with torch.no_grad():
        q = q.detach()
        free = _least_squares_line(q, v)
        vh = horizon.detach().to(q.dtype).view(-1, 1)
        dv = v.view(1, -1) - torch.nan_to_num(vh)
        slope = (q * dv).sum(dim=1) / (dv * dv).sum(dim=1).clamp_min(1e-12)
        held = torch.stack([slope, -slope * torch.nan_to_num(vh[:, 0])], dim=1)
        return torch.where(torch.isfinite(vh), held, free)


#: :func:`under_ground` looks only at rows at least this many below the horizon, where the
#: ground's disparity is not yet near 0 (a ray near the horizon meets the ground at any depth)
UNDER_GROUND_MIN_ROWS = 2


def ground_by_row(line: torch.Tensor, horizon: torch.Tensor, height: int, like: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The ground line row by row, without gradient, in the dtype and device of ``like``.

    ``line``: (B, 2) the ground line g(v) = a v + b (:func:`ground_line` or
    :func:`ground_line_through`); ``horizon``: (B,) rows, NaN where the line's own zero row
    -b / a stands instead. Returns the row indices v (1, height, 1), the horizon rows (B, 1, 1)
    and g(v) (B, height, 1).
    """
    b = line.shape[0]
    with torch.no_grad():
        line = line.detach().to(like.dtype)
        own = -line[:, 1] / torch.where(line[:, 0] != 0, line[:, 0], torch.ones_like(line[:, 0]))
        hz = torch.where(torch.isfinite(horizon), horizon.detach().to(like.dtype), own).view(b, 1, 1)
        v = torch.arange(height, dtype=like.dtype, device=like.device).view(1, height, 1)
        return v, hz, line[:, :1, None] * v + line[:, 1:, None]


def under_ground(disp: torch.Tensor, line: torch.Tensor, horizon: torch.Tensor,
                 min_rows: float = UNDER_GROUND_MIN_ROWS, margin: float = GROUND_MARGIN) -> torch.Tensor:
    """The pixels that lie under the ground of their own row, without gradient.

    ``disp``: (B, 1, H, W) disparity (any unit, > 0 or +0 for a point at infinity); ``line``:
    (B, 2) the ground line g(v) = a v + b of :func:`ground_line` or :func:`ground_line_through`,
    in the unit of ``disp``; ``horizon``: (B,) its horizon row (NaN: the line's own zero row,
    -b / a). Returns (B, H, W) bool: rows v more than ``min_rows`` below the horizon with g(v) > 0
    and disp < (1 - margin) g(v), i.e. a point more than 1 / (1 - margin) times farther along its
    ray than the ground it would have to stand on, which no static surface of a scene over flat
    ground is (a static object seen in row v occludes the ground there, so it is nearer).
    """
    _check_disp(disp)
    b, _, h, _ = disp.shape
    if tuple(line.shape) != (b, 2) or tuple(horizon.shape) != (b,):
        raise ValueError(f"need line (B, 2) and horizon (B,) for B = {b}, got {tuple(line.shape)} and "
                         f"{tuple(horizon.shape)}")
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"need 0 <= margin < 1, got {margin!r}")
    with torch.no_grad():
        v, hz, g = ground_by_row(line, horizon, h, disp)
        return (v > hz + min_rows) & (g > 0) & (disp[:, 0] < (1.0 - margin) * g)


def ground_disparity_fit(disp: torch.Tensor, rows: int, quantile: float = GROUND_QUANTILE) -> torch.Tensor:
    """The ground's disparity in the image's lowest ``rows`` rows, fitted, without gradient.

    ``disp``: (B, 1, H, W) disparity (1 / depth, any unit); the line of :func:`ground_line`.
    Returns (B, rows): the line at those rows, top to bottom (row H - rows first), in the unit
    of ``disp``; it may be <= 0 where the line crosses the horizon.
    """
    line = ground_line(disp, rows, quantile)
    h = disp.shape[2]
    v = torch.arange(h - rows, h, dtype=disp.dtype, device=disp.device)
    return line[:, :1] * v + line[:, 1:]


def ground_bound(disp: torch.Tensor, rows_frac: float = GROUND_ROWS_FRAC, quantile: float = GROUND_QUANTILE,
                 margin: float = GROUND_MARGIN) -> torch.Tensor:
    """Scalar: mean over the lowest :func:`ground_rows` rows' pixels (of rows whose fitted
    ground disparity g is positive: the line's value at the rows' centre is their mean
    quantile, > 0, so half of them at least) of relu(1 - disp / ((1 - margin) g)).

    ``disp``: (B, 1, H, W) positive finite disparity (1 / depth, any unit); the fit
    (:func:`ground_disparity_fit`) has no gradient, so the gradient reaches only the pixels
    under the ground, raising their disparity.
    """
    _check_disp(disp)
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"need 0 <= margin < 1, got {margin!r}")
    check_positive_disparity(disp)
    h = disp.shape[2]
    rows = ground_rows(h, rows_frac)
    g = ground_disparity_fit(disp, rows, quantile)[:, None, :, None]  # (B, 1, rows, 1)
    above = (g > 0).to(disp.dtype).expand(-1, 1, -1, disp.shape[3])
    shortfall = torch.relu(1.0 - disp[:, :, h - rows:, :] / ((1.0 - margin) * g.clamp_min(1e-12)))
    return (shortfall * above).sum() / above.sum()


def ground_straightness(disp: torch.Tensor, horizon: torch.Tensor, rows_frac: float = GROUND_ROWS_FRAC,
                        quantile: float = GROUND_QUANTILE, min_rows: float = UNDER_GROUND_MIN_ROWS) -> torch.Tensor:
    """Scalar: how far the ground's row quantiles bend away from the line held at the horizon.

    ``disp``: (B, 1, H, W) positive finite disparity (1 / depth, any unit); ``horizon``: (B,) image
    rows of the horizon (:func:`horizon_row` of the pair's camera motion; NaN: no horizon, the
    image does not count). Over the lowest :func:`ground_rows` rows, q(v) is the ``quantile`` of
    row v's W disparities (with its gradient, which reaches the one or two pixels that the
    quantile interpolates) and g(v) = a (v - v_h) the line of :func:`ground_line_through` held at
    the horizon (no gradient). The term is the mean of |log q(v) - log g(v)| over the rows more
    than ``min_rows`` below the horizon (where g > 0) of the images with a horizon; 0 (with a
    graph) when no row counts. Scale-free: a common factor on ``disp`` leaves it unchanged.
    """
    _check_disp(disp)
    check_positive_disparity(disp)
    b, _, h, _ = disp.shape
    if tuple(horizon.shape) != (b,):
        raise ValueError(f"horizon must be (B,) = ({b},), got {tuple(horizon.shape)}")
    q, v = _row_quantiles(disp, ground_rows(h, rows_frac), quantile, grad=True)  # (B, rows), with gradient
    line = _line_through(q, v, horizon)  # the held line of ground_line_through, from the same points
    with torch.no_grad():
        v = v.view(1, -1)
        g = line[:, :1] * v + line[:, 1:]
        hz = horizon.detach().to(disp.dtype).view(-1, 1)
        counted = torch.isfinite(hz) & (v > torch.nan_to_num(hz) + min_rows) & (g > 0)
    n = int(counted.sum())
    if n == 0:
        return disp.sum() * 0.0
    resid = (torch.log(q) - torch.log(g.clamp_min(1e-30))).abs()
    return (resid * counted.to(disp.dtype)).sum() / n
