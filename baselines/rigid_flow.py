"""``rigid_flow``: the flow a static world would give, from classical stereo depth and visual odometry.

A purely geometric row: nothing learned, and no model of anything that moves on its own, so it is
right on the static background and wrong exactly on the moving objects. Per pair i -> i+1:

1. depth of frame i from ``opencv_sgbm`` (the rectified pair of frame i; the row must be granted
   the right images at test time, ``MethodSpec(inputs={"stereo"})``), metric through the known
   baseline;
2. the camera motion ``cam1_from_cam0`` from ``opencv_vo`` with ``scale="depth_pnp"``: PnP-RANSAC
   on frame i's keypoints back-projected with that depth, so the translation is metric too;
3. :func:`sfmbench.geometry.rigid_flow.rigid_flow` of that depth and motion at every pixel with a
   stereo estimate; the pixels without one (occlusions, textureless sky) are filled as the KITTI
   devkit fills a sparse submission (:func:`sfmbench.metrics.flow.fill_missing`), and
   ``info["density"]`` says how many had an estimate.

A pair whose motion the odometry could not estimate (too few matches with depth, PnP failed) gets
no flow (the table counts it as a failed frame), its reason in ``info``; a pair the odometry
found to have no translation keeps its rotation-only motion. ``sgbm`` and ``vo`` options pass through to those baselines.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..metrics.flow import fill_missing
from ..models.base import FitContext, Method
from ..scale import Scale
from ..types import Capability, Prediction, Sequence, Supervision
from .opencv_sgbm import OpenCVSGBM
from .opencv_vo import OpenCVVO


class RigidFlow(Method):
    """Static-scene flow of ``opencv_sgbm`` depth moved by ``opencv_vo`` (PnP on that depth) motion."""

    name = "rigid_flow"
    capabilities = frozenset({Capability.FLOW})
    supervision = frozenset({Supervision.NONE})
    pose_scale = Scale.NONE
    depth_scale = Scale.NONE

    def __init__(self, sgbm: Mapping[str, Any] | None = None, vo: Mapping[str, Any] | None = None):
        vo = dict(vo or {})
        if vo.setdefault("scale", "depth_pnp") != "depth_pnp":
            raise ValueError(f"rigid_flow: the odometry's scale must be depth_pnp (metric from the stereo depth), "
                             f"got {vo['scale']!r}")
        self.sgbm = OpenCVSGBM(**dict(sgbm or {}))
        self.vo = OpenCVVO(**vo)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "sgbm": self.sgbm.config(), "vo": self.vo.config()}

    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        from ..geometry.rigid_flow import rigid_flow

        depths = [p.depth for p in self.sgbm.predict(sequence, ctx)]
        # the frames once, each with its stereo depth, for the odometry's PnP (a pair per sequence
        # on KITTI flow; a long drive is held in memory here)
        frames = [frame.with_(depth=d) for frame, d in zip(sequence.frames, depths)]
        poses = self.vo.predict(Sequence(sequence.name, sequence.intrinsics, frames, sequence.dataset,
                                         meta=sequence.meta), ctx)
        K = sequence.intrinsics.matrix
        out = []
        for i, pose in enumerate(poses):
            if i + 1 >= len(frames):
                out.append(Prediction())
                continue
            # a near-zero translation keeps its rotation (a valid motion); any other degenerate
            # estimate is the odometry's placeholder identity, not a motion
            if pose.cam1_from_cam0 is None or (pose.info.get("degenerate") and not pose.info.get("rotation_only")):
                out.append(Prediction(info={"no_flow": pose.info.get("reason", "no camera motion")}))
                continue
            flow = rigid_flow(depths[i], K, pose.cam1_from_cam0)
            have = np.isfinite(flow).all(axis=-1)
            out.append(Prediction(flow=fill_missing(flow, have),
                                  info={"density": float(have.mean()), "n_pnp_inliers": pose.info.get("n_pnp_inliers")}))
        return out
