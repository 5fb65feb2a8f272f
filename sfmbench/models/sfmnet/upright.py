"""An upright-faces prior on depth (the ``upright_faces`` loss term, off in the presets).

Geometry. In a street scene over flat ground nearly everything that stands up from the ground
(a vehicle's back or side, a facade, a pole) has vertical faces. For a camera without roll or
pitch, a point of a vertical face keeps its depth (camera z) along the image column: a face
seen from behind is at one distance from its bottom to its top, and a facade along the street
(x = const) has Z = f x / (u - c_x), constant in the row. The ground instead gets farther
upward, at the rate of its disparity line (:mod:`.ground`). A camera pitched by theta sees a
vertical face's depth change up the column by d log Z / d row = sin(theta) / f_y (f_y in
pixels): for the built-in streets' pitch of up to 2.5 degrees and f_y = 121 px at the networks'
64 rows, 0.0004 a row, far below what the term looks at.

The term. With g(v) the ground's disparity line (:func:`~.ground.ground_line_through`, held at
the pair's camera-motion horizon, no gradient) and D the finest disparity map, a pixel is
*lifted* where it lies at least ``UPRIGHT_MIN_ROWS`` rows below the horizon, g(v) > 0 and
log(D / g(v)) >= ``min_lift`` (nearer than the ground of its own row by that log factor: it
stands up from the ground; the ground itself has lift 0). For each pair of vertically adjacent
pixels (v, v + 1) of one column, both lifted, whose log disparities differ by less than
``max_step`` (larger steps are occlusion edges, e.g. a vehicle's top against the facade behind
it: left alone), the term is

    upright_faces = mean over those pairs of |log D(v) - sg(log D(v + 1))|

(sg: no gradient), so each lifted pixel takes the depth of the pixel under it: the depth of an
upright face is carried up from its lowest visible row, which lies on or next to its contact
with the ground. 0 when no pair qualifies. The selection (lift, step) has no gradient. The term
is scale-free (a common factor on D leaves it and the selection unchanged) and uses no label: a
geometric prior, which a table row still names.

Why. The fully self-supervised sequence rows put the vehicles that ride along with the camera
too far, and their off-ground objects lean back. benchmarks/sfmnet_upright_probe.py (the 42
test frames, the line held at the drives' true horizon): under the preset's seq_nomasks seeds
0 / 1 the term is 0.024 / 0.024 on 21-22 % of the pixels lifted, on the true depth 0.002 (21 %
lifted): the prior holds on the data, and carrying the true depth up changes its SI log RMSE
by +0.002. Carrying the predictions up (the term's fixed point) would take them from 0.262 /
0.271 to 0.254 / 0.267 (moving pixels 0.402 / 0.400 -> 0.372 / 0.369, log bias +0.26 / +0.25
-> +0.23 / +0.21): a small gain at most, as the vehicles' lowest rows are too far already.

Measured (the ``seq_nomasks_upright*`` runs of benchmarks/sfmnet_learning.py, fully
self-supervised, 1500 steps, against the preset's 0.262 / 0.271 / 0.276 on seeds 0 / 1 / 2): it
lost on the mean at every weight tried. Weight 0.3 scored 0.398 (seed 0; depth range slope
0.58 against 0.75: the network met the term by flattening the depth of whatever it counts as
lifted). Weight 0.03 (about the photometric term's gradient on those pixels) scored 0.303 /
0.294 on seeds 0 / 1, the static scene worse on both. Weight 0.003 scored 0.258 / 0.329 / 0.253
(mean 0.280 against 0.270; seed 1 lost its heading).

It assumes what :mod:`.ground` does (a forward-looking camera without roll over flat ground in
its lower rows); it is wrong for indoor or hand-held recordings.
"""
from __future__ import annotations

import torch

from .ground import check_positive_disparity, ground_by_row

#: a pixel counts as lifted only this many rows below the horizon, where the ground's disparity
#: is not yet near 0 (near the horizon any depth is "on the ground")
UPRIGHT_MIN_ROWS = 2
#: lifted: nearer than the ground of its own row by at least this log factor
UPRIGHT_MIN_LIFT = 0.2
#: a vertical step of log disparity at least this large is an occlusion edge, not a leaning face
UPRIGHT_MAX_STEP = 0.1


def lifted_pixels(disp: torch.Tensor, line: torch.Tensor, horizon: torch.Tensor,
                  min_lift: float = UPRIGHT_MIN_LIFT, min_rows: float = UPRIGHT_MIN_ROWS) -> torch.Tensor:
    """The pixels that stand up from the ground of their own row, without gradient.

    ``disp``: (B, 1, H, W) positive disparity (any unit); ``line``: (B, 2) the ground line
    g(v) = a v + b of :func:`~.ground.ground_line_through` in the unit of ``disp``; ``horizon``:
    (B,) rows (NaN: the line's own zero row, -b / a). Returns (B, H, W) bool: rows more than
    ``min_rows`` below the horizon, g(v) > 0 and log(disp / g(v)) >= ``min_lift``.
    """
    if disp.dim() != 4 or disp.shape[1] != 1:
        raise ValueError(f"disparity must be (B, 1, H, W), got shape {tuple(disp.shape)}")
    b, _, h, _ = disp.shape
    if tuple(line.shape) != (b, 2) or tuple(horizon.shape) != (b,):
        raise ValueError(f"need line (B, 2) and horizon (B,) for B = {b}, got {tuple(line.shape)} and "
                         f"{tuple(horizon.shape)}")
    if not min_lift > 0.0:
        raise ValueError(f"need min_lift > 0 (the ground itself has lift 0), got {min_lift!r}")
    check_positive_disparity(disp)
    with torch.no_grad():
        d = disp.detach()[:, 0]
        v, hz, g = ground_by_row(line, horizon, h, d)
        return (v > hz + min_rows) & (g > 0) & (torch.log(d / g.clamp_min(1e-30)) >= min_lift)


def upright_faces(disp: torch.Tensor, line: torch.Tensor, horizon: torch.Tensor,
                  min_lift: float = UPRIGHT_MIN_LIFT, max_step: float = UPRIGHT_MAX_STEP,
                  min_rows: float = UPRIGHT_MIN_ROWS) -> torch.Tensor:
    """Scalar: the module docstring's term, mean over the qualifying vertical pixel pairs of
    |log disp(v) - sg(log disp(v + 1))|; 0 (with a graph) when none qualifies.

    ``disp``: (B, 1, H, W) positive finite disparity (1 / depth, any unit); ``line``, ``horizon``
    as for :func:`lifted_pixels`. The gradient reaches only the upper pixel of each pair.
    """
    if not max_step > 0.0:
        raise ValueError(f"need max_step > 0, got {max_step!r}")
    lifted = lifted_pixels(disp, line, horizon, min_lift, min_rows)
    logd = torch.log(disp[:, 0])
    upper, lower = logd[:, :-1], logd[:, 1:].detach()
    pairs = lifted[:, :-1] & lifted[:, 1:] & ((upper.detach() - lower).abs() < max_step)
    n = int(pairs.sum())
    if n == 0:
        return disp.sum() * 0.0
    return ((upper - lower).abs() * pairs.to(logd.dtype)).sum() / n
