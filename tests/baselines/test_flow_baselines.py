"""The flow rows' baselines: OpenCV dense flow (DIS, Farneback) on the analytic box room against the
rigid flow of its exact depth and motion, the zero-flow floor, and the static-world ``rigid_flow``
on the built-in KITTI 2015 pairs (right on the background, wrong on the moving objects)."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.baselines.dense_flow import OpenCVFlow, dense_flow
from sfmbench.baselines.floors import ZeroFlow
from sfmbench.baselines.rigid_flow import RigidFlow
from sfmbench.geometry.rigid_flow import rigid_flow
from sfmbench.geometry.transforms import se3_inverse
from sfmbench.metrics import flow as MF
from sfmbench.models.base import FitContext

CTX = FitContext(seed=0)


def _true_flows(seq):
    """The exact flow of each pair of a static scene: its depth moved by the true camera motion."""
    out = []
    for f0, f1 in zip(seq.frames[:-1], seq.frames[1:]):
        cam1_from_cam0 = se3_inverse(f1.world_from_cam) @ f0.world_from_cam
        out.append(rigid_flow(f0.depth, seq.intrinsics.matrix, cam1_from_cam0))
    return out


@pytest.mark.parametrize("algorithm, median_epe_px", [("dis", 0.2), ("farneback", 0.35)])
def test_dense_flow_recovers_the_box_rooms_rigid_flow(box_room, algorithm, median_epe_px):
    preds = OpenCVFlow(algorithm=algorithm).predict(box_room, CTX)
    assert len(preds) == len(box_room.frames) and preds[-1].flow is None
    for pred, truth in zip(preds, _true_flows(box_room)):
        assert pred.flow.shape == truth.shape and pred.flow.dtype == np.float32 and np.isfinite(pred.flow).all()
        inside = np.isfinite(truth).all(-1)
        epe = MF.end_point_error(pred.flow, np.nan_to_num(truth))[inside]
        assert np.median(epe) < median_epe_px
        # against a zero flow the motion is several pixels: the test can fail
        assert np.median(np.linalg.norm(truth[inside], axis=-1)) > 5 * median_epe_px


def test_dense_flow_input_checks():
    g = np.zeros((8, 8), np.uint8)
    with pytest.raises(ValueError, match="uint8"):
        dense_flow(g.astype(np.float32), g)
    with pytest.raises(ValueError, match="differ in size"):
        dense_flow(g, np.zeros((8, 9), np.uint8))
    with pytest.raises(ValueError, match="algorithm"):
        OpenCVFlow(algorithm="raft")


def test_zero_flow_floor(box_room):
    preds = ZeroFlow().predict(box_room, CTX)
    h, w = box_room.intrinsics.height, box_room.intrinsics.width
    assert all(p.flow.shape == (h, w, 2) and not p.flow.any() for p in preds[:-1]) and preds[-1].flow is None


@pytest.fixture(scope="module")
def kitti_2015(tmp_path_factory):
    from sfmbench.data import load_dataset
    from sfmbench.data.synth import write_all

    roots = write_all(tmp_path_factory.mktemp("builtin"), preset="tiny", seed=0, formats=["kitti_stereo_2015"])
    return load_dataset("kitti_stereo_2015", roots["kitti_stereo_2015"])


def test_rigid_flow_is_right_on_the_background_and_wrong_on_moving_objects(kitti_2015):
    bg_epe, fg_epe = [], []
    for seq in kitti_2015:
        preds = RigidFlow().predict(seq, CTX)
        assert preds[-1].flow is None and 0.5 < preds[0].info["density"] <= 1.0
        frame = seq.frames[0]
        res = MF.flow_image_errors(preds[0].flow, frame.flow, obj_map=frame.instance_mask)
        bg_epe.append(res["bg"].epe)
        if res["fg"].n_valid:
            fg_epe.append(res["fg"].epe)
    zero = [MF.flow_image_errors(np.zeros_like(s.frames[0].flow), s.frames[0].flow)["all"].epe for s in kitti_2015]
    assert fg_epe, "the built-in pairs have moving objects"
    assert np.median(bg_epe) < 0.25 * np.median(zero)
    assert np.median(fg_epe) > 3 * np.median(bg_epe)


def test_rigid_flow_needs_the_stereo_pair_and_a_metric_odometry(kitti_2015):
    from dataclasses import replace

    from sfmbench.errors import PluginError

    with pytest.raises(PluginError, match="right image"):
        RigidFlow().predict(replace(kitti_2015[0], right_frames=None, baseline_m=None), CTX)
    with pytest.raises(ValueError, match="depth_pnp"):
        RigidFlow(vo={"scale": "gt_norm"})
