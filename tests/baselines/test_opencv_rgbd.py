"""OpenCV 5 RGB-D odometry: metric poses on the analytic box room, masks, failure paths, the API check."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench_test_pose_checks import pair_errors

from sfmbench.baselines.opencv_rgbd import OpenCVRGBD, check_opencv_odometry
from sfmbench.errors import PluginError
from sfmbench.models.base import FitContext
from sfmbench.types import Frame, Intrinsics, Sequence

CTX = FitContext(seed=0)
BOX_ROT_DEG = 0.01      # measured <= 0.0003 deg
BOX_TRANS_M = 0.005     # measured <= 0.7 mm on 0.26 m steps
MOVING_MASKED_TRANS_M = 0.002   # measured 0.6 mm with the sphere masked (6-7 mm without)


def _errors(seq, preds):
    """Per pair: (rotation error deg, translation error m)."""
    return [(float(rot), float(trans)) for rot, _, trans in pair_errors(seq, preds)]


def test_metric_pose_on_box_room(box_room):
    preds = OpenCVRGBD().predict(box_room, CTX)
    assert len(preds) == len(box_room) and preds[-1].cam1_from_cam0 is None
    for p, (rot, trans) in zip(preds, _errors(box_room, preds)):
        assert p.info["degenerate"] is False
        assert rot < BOX_ROT_DEG and trans < BOX_TRANS_M


def test_motion_masks_remove_the_moving_object(box_room_moving):
    seq = box_room_moving
    masks = [(f.instance_mask > 0).astype(np.float32) for f in seq.frames]
    plain = _errors(seq, OpenCVRGBD().predict(seq, CTX))
    masked = _errors(seq, OpenCVRGBD().predict(seq, CTX, motion_masks=masks))
    assert max(t for _, t in masked) < MOVING_MASKED_TRANS_M
    assert sum(t for _, t in masked) < sum(t for _, t in plain)


def test_real_tum_frame_against_itself_is_identity(tum_frame):
    from sfmbench.io.images import read_png_u16, read_rgb

    img = read_rgb(tum_frame / "TUM_color.png")
    depth = read_png_u16(tum_frame / "TUM_depth.png").astype(np.float32) / 5000.0
    f = Frame(image=img, name="tum", depth=depth)
    intr = Intrinsics(517.3, 516.5, 318.6, 255.3, img.shape[1], img.shape[0])
    preds = OpenCVRGBD().predict(Sequence(name="tum", intrinsics=intr, frames=[f, f]), CTX)
    assert preds[0].info["degenerate"] is False
    np.testing.assert_allclose(preds[0].cam1_from_cam0, np.eye(4), atol=1e-4)


def test_failure_paths(box_room):
    f0, f1 = box_room.frames[:2]
    no_depth = OpenCVRGBD().predict(Sequence(name="t", intrinsics=box_room.intrinsics, frames=[f0, f1.with_(depth=None)]), CTX)
    assert no_depth[0].info == {"degenerate": True, "reason": "no_depth", "n_degenerate_pairs": 1,
                                "scale_protocol": "metric_depth_input"}
    assert np.array_equal(no_depth[0].cam1_from_cam0, np.eye(4))
    zero = f1.with_(depth=np.zeros_like(f1.depth))
    assert OpenCVRGBD().predict(Sequence(name="z", intrinsics=box_room.intrinsics, frames=[f0, zero]), CTX)[0].info["reason"] \
        == "no_valid_depth"
    black = f1.with_(image=np.zeros_like(f1.image))
    preds = OpenCVRGBD().predict(Sequence(name="b", intrinsics=box_room.intrinsics, frames=[f0, black]), CTX)
    assert len(preds) == 2 and np.all(np.isfinite(preds[0].cam1_from_cam0)) and preds[1].cam1_from_cam0 is None
    single = OpenCVRGBD().predict(Sequence(name="s", intrinsics=box_room.intrinsics, frames=[f0]), CTX)
    assert len(single) == 1 and single[0].cam1_from_cam0 is None


def test_identical_frames_give_identity(box_room):
    f = box_room.frames[0]
    preds = OpenCVRGBD().predict(Sequence(name="same", intrinsics=box_room.intrinsics, frames=[f, f, f]), CTX)
    for p in preds[:-1]:
        np.testing.assert_allclose(p.cam1_from_cam0, np.eye(4), atol=1e-6)


def test_missing_opencv5_api_is_a_clear_plugin_error(monkeypatch):
    import cv2

    monkeypatch.delattr(cv2, "Odometry")
    with pytest.raises(PluginError, match="needs the OpenCV 5 odometry API"):
        check_opencv_odometry()
    with pytest.raises(PluginError):
        OpenCVRGBD()


def test_bad_config():
    for bad in ({"odometry": "icp"}, {"algorithm": "slow"}, {"min_depth": 5.0, "max_depth": 4.0}):
        with pytest.raises(ValueError):
            OpenCVRGBD(**bad)
