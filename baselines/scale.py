"""Scale helpers for the monocular baselines (pure numpy).

A monocular method recovers translation only up to scale. A baseline's ``scale`` option is a
:class:`~sfmbench.scale.ScaleSource` (defined with the rest of the scale vocabulary in
:mod:`sfmbench.scale`), stated in every prediction's ``info["scale_protocol"]``:

* ``none``: as estimated (VO: unit-norm translation per pair; COLMAP: the reconstruction's
  arbitrary unit). Direction-only metrics are meaningful, metric ones are not.
* ``gt_norm``: each pair's translation rescaled to the ground-truth norm of that pair
  (uses ground truth at test time; the usual "GT-scaled per pair" protocol).
* ``gt_sequence``: one factor per sequence, sum of ground-truth pair norms over the sum of
  predicted pair norms (COLMAP; keeps the relative scale the reconstruction found).
* ``depth_pnp``: metric from a depth image of frame i (RGB-D VO: PnP-RANSAC on the
  back-projected matches); no ground-truth pose used.

The functions below are what ``gt_norm`` and ``gt_sequence`` compute.
"""
from __future__ import annotations

from collections.abc import Sequence as SequenceABC

import numpy as np

from ..geometry.transforms import se3_inverse


def gt_cam1_from_cam0(world_from_cam0: np.ndarray | None, world_from_cam1: np.ndarray | None) -> np.ndarray | None:
    """Ground-truth relative pose ``cam1_from_cam0 = inv(world_from_cam1) @ world_from_cam0`` (4x4), or None."""
    if world_from_cam0 is None or world_from_cam1 is None:
        return None
    return se3_inverse(np.asarray(world_from_cam1, dtype=np.float64)) @ np.asarray(world_from_cam0, dtype=np.float64)


def with_translation_scale(cam1_from_cam0: np.ndarray, scale: float) -> np.ndarray:
    """A copy of a 4x4 rigid transform with its translation multiplied by ``scale`` (>= 0)."""
    m = np.array(cam1_from_cam0, dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"cam1_from_cam0 must be 4x4, got {m.shape}")
    if not (np.isfinite(scale) and scale >= 0):
        raise ValueError(f"scale must be finite and >= 0, got {scale}")
    m[:3, 3] *= scale
    return m


def sequence_scale(pred_norms: SequenceABC[float], gt_norms: SequenceABC[float]) -> float | None:
    """One factor ``sum(gt) / sum(pred)`` over pairs where both norms are known; None if undefined."""
    p = np.asarray(pred_norms, dtype=np.float64)
    g = np.asarray(gt_norms, dtype=np.float64)
    if p.shape != g.shape:
        raise ValueError(f"pred_norms and gt_norms differ in length: {p.shape} vs {g.shape}")
    ok = np.isfinite(p) & np.isfinite(g)
    if not ok.any() or p[ok].sum() <= 0:
        return None
    return float(g[ok].sum() / p[ok].sum())
