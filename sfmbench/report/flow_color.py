"""Optical flow as a colour image for figures: the Middlebury colour coding (Baker et al. 2007,
"A Database and Evaluation Methodology for Optical Flow"; its 55-colour wheel RY 15, YG 6,
GC 4, CB 11, BM 13, MR 6), through ``flow_vis`` (Tom Runia's port of the reference C++ / Matlab
code, MIT licence).

Hue is the flow's direction and saturation its length relative to ``max_flow``: zero flow is
white, +u (rightwards) red, -u cyan-blue, +v (downwards, image rows grow) yellow-orange, -v
violet; a flow longer than ``max_flow`` keeps its hue at 75 % brightness, as the reference code
draws out-of-range flow. Pixels without flow are black.
"""
from __future__ import annotations

from typing import Any

import numpy as np

#: The reference normalisation's guard against division by zero (flow_vis's epsilon), px.
NORMALISATION_EPS_PX = 1e-5
FLOW_CHANNELS = 2


def flow_to_color(flow: Any, valid: Any | None = None, max_flow: float | None = None) -> np.ndarray:
    """HxWx2 flow (u, v, px) -> HxWx3 uint8 RGB Middlebury colour coding (see the module doc).

    valid: HxW bool, the pixels that have flow (default: finite in both components; a pixel not
    finite is never valid); the others are black. max_flow: the length (px, >= 0) drawn fully
    saturated; default the longest valid flow of the image; 1e-5 px is added when it is 0 or
    left to the default (the reference normalisation), so an all-zero field is white. Images are
    comparable only where they share a ``max_flow``.
    """
    import flow_vis

    f = np.asarray(flow)
    if f.ndim != 3 or f.shape[2] != FLOW_CHANNELS or not np.issubdtype(f.dtype, np.number):
        raise ValueError(f"flow must be an HxWx2 numeric array, got {f.dtype} {f.shape}")
    f = f.astype(np.float64)
    ok = np.isfinite(f).all(axis=2)
    if valid is not None:
        v = np.asarray(valid)
        if v.shape != f.shape[:2]:
            raise ValueError(f"valid must be HxW {f.shape[:2]}, got {v.shape}")
        ok &= v.astype(bool)
    # + 0.0 turns -0.0 into 0.0: the wheel's angle atan2(-v, -u) would otherwise jump by 2 pi
    u = np.where(ok, f[..., 0], 0.0) + 0.0
    w = np.where(ok, f[..., 1], 0.0) + 0.0
    if max_flow is None:
        radius = np.sqrt(u ** 2 + w ** 2)
        scale = (float(radius[ok].max()) if ok.any() else 0.0) + NORMALISATION_EPS_PX
    else:
        scale = float(max_flow)
        if not (np.isfinite(scale) and scale >= 0):
            raise ValueError(f"max_flow must be a non-negative number of pixels, got {max_flow!r}")
        scale = scale or NORMALISATION_EPS_PX
    image = flow_vis.flow_uv_to_colors(u / scale, w / scale, convert_to_bgr=False)
    image[~ok] = 0
    return image
