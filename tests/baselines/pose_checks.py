"""Pose-error helpers shared by the baseline tests (registered by tests/conftest.py as
``sfmbench_test_pose_checks``; not a test module).

Written with scipy's rotation magnitude, independently of ``sfmbench.metrics.pose``, so the
baselines are checked against a reference that does not share the metric code.
"""
from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from sfmbench.geometry.transforms import se3_inverse


def angle_deg(rot: np.ndarray) -> float:
    """Rotation angle of a 3x3 rotation matrix, degrees."""
    return float(np.degrees(Rotation.from_matrix(rot).magnitude()))


def direction_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two 3-vectors, degrees; 90 when either is zero (no direction to compare)."""
    n = float(np.linalg.norm(a) * np.linalg.norm(b))
    if n == 0.0:
        return 90.0
    return float(np.degrees(np.arccos(np.clip(float(a @ b) / n, -1.0, 1.0))))


def gt_pairs(world_from_cam: SequenceABC[np.ndarray]) -> list[np.ndarray]:
    """cam1_from_cam0 of each consecutive pair of 4x4 world_from_cam poses."""
    return [se3_inverse(world_from_cam[i + 1]) @ world_from_cam[i] for i in range(len(world_from_cam) - 1)]


def pair_errors(seq, preds) -> np.ndarray:
    """(pairs, 3): rotation error deg, translation direction error deg, translation error m of
    each prediction's cam1_from_cam0 against the sequence's ground-truth poses."""
    gts = gt_pairs([f.world_from_cam for f in seq.frames])
    out = []
    for p, gt in zip(preds[:-1], gts):
        e = p.cam1_from_cam0
        out.append((angle_deg(e[:3, :3].T @ gt[:3, :3]), direction_deg(e[:3, 3], gt[:3, 3]),
                    float(np.linalg.norm(e[:3, 3] - gt[:3, 3]))))
    return np.array(out)


def without_distortion(seq):
    """The same sequence with the distortion dropped from its intrinsics (what a method that
    ignores the coefficients sees)."""
    return replace(seq, intrinsics=replace(seq.intrinsics, distortion=()))
