"""The KITTI devkits' fill of missing estimates, once for disparity and flow.

``io_disp.h``'s ``DisparityImage::interpolateBackground`` and ``io_flow.h``'s
``FlowImage::interpolateBackground`` run the same passes (flow on each component alone):

1. each row, each maximal run of missing pixels with an estimate on both sides gets the
   *smaller* of those two neighbouring values;
2. each row, the missing pixels left of the row's first estimate get that estimate, those
   right of its last estimate get that one (after pass 1 a row is either complete or has
   no estimate at all);
3. each column, the missing pixels above the column's first value get that value, those
   below its last value get that one. A row without any estimate that has complete rows both
   above and below it stays empty (the devkits do not interpolate vertically), as does
   everything when the map has no estimate at all.
"""
from __future__ import annotations

from typing import Any

import numpy as np


def _fill_rows(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Passes 1 and 2 (HxW float32 in and out; NaN where a row has no estimate)."""
    h, w = values.shape
    cols = np.broadcast_to(np.arange(w), (h, w))
    # index of the nearest valid pixel at or left of / at or right of each pixel (-1 / w: none)
    left = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)
    right = np.minimum.accumulate(np.where(valid, cols, w)[:, ::-1], axis=1)[:, ::-1]
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    has_left, has_right = left >= 0, right < w
    v_left = values[rows, np.clip(left, 0, w - 1)]
    v_right = values[rows, np.clip(right, 0, w - 1)]
    out = np.where(valid, values, np.float32(np.nan))
    hole = ~valid
    inner = hole & has_left & has_right
    out[inner] = np.minimum(v_left, v_right)[inner]
    lead = hole & ~has_left & has_right
    out[lead] = v_right[lead]                                # extrapolate to the left
    trail = hole & has_left & ~has_right
    out[trail] = v_left[trail]                               # extrapolate to the right
    return out


def interpolate_background(values: Any, valid: Any) -> np.ndarray:
    """HxW ``values`` with HxW bool ``valid`` (the estimates) -> HxW float32, filled by the
    devkits' passes (module doc); NaN where they leave no value."""
    v = np.asarray(values, dtype=np.float32)
    ok = np.asarray(valid, dtype=bool)
    if v.ndim != 2 or ok.shape != v.shape:
        raise ValueError(f"values and valid must be HxW of one shape, got {v.shape} and {ok.shape}")
    if ok.all() or not ok.any():
        return np.where(ok, v, np.float32(np.nan))
    rows_filled = _fill_rows(v, ok)
    filled = ~np.isnan(rows_filled)
    h = v.shape[0]
    idx = np.broadcast_to(np.arange(h)[:, None], v.shape)
    above = np.maximum.accumulate(np.where(filled, idx, -1), axis=0)   # last value at or above
    below = np.minimum.accumulate(np.where(filled, idx, h)[::-1], axis=0)[::-1]  # first value at or below
    cols = np.broadcast_to(np.arange(v.shape[1]), v.shape)
    out = rows_filled.copy()
    top = ~filled & (above < 0) & (below < h)
    out[top] = rows_filled[below[top], cols[top]]
    bottom = ~filled & (below >= h) & (above >= 0)
    out[bottom] = rows_filled[above[bottom], cols[bottom]]
    return out
