"""OpenCV 5 RGB-D odometry: metric poses on the analytic box room, masks, failure paths, the API check."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench_test_pose_checks import pair_errors, without_distortion

from sfmbench.baselines.opencv_rgbd import OpenCVRGBD, check_opencv_odometry, remap_depth, undistortion_maps
from sfmbench.geometry.distortion import distort_points
from sfmbench.errors import PluginError
from sfmbench.models.base import FitContext
from sfmbench.types import Frame, Intrinsics, Sequence

CTX = FitContext(seed=0)
BOX_ROT_DEG = 0.01      # measured <= 0.0003 deg
BOX_TRANS_M = 0.005     # measured <= 0.7 mm on 0.26 m steps
MOVING_MASKED_TRANS_M = 0.002   # measured 0.6 mm with the sphere masked (6-7 mm without)
# Distorted box room (freiburg1 coefficients): undistorted frames give a pose as good as a pinhole
# camera's; ignoring the coefficients, or remapping depth by nearest neighbour only, is worse by
# at least these factors on the mean rotation (and translation) error.
DISTORTED_ROT_DEG = 0.005
DISTORTED_TRANS_M = 0.003
IGNORED_ROT_FACTOR = 3.0
IGNORED_TRANS_FACTOR = 2.0
NEAREST_ROT_FACTOR = 3.0
MAP_AGREEMENT_PX = 1e-3         # cv2's float32 undistortion maps vs distort_points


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


def test_distorted_frames_are_undistorted_before_odometry(box_room_distorted_slow):
    seq = box_room_distorted_slow
    preds = OpenCVRGBD().predict(seq, CTX)
    err = np.array(_errors(seq, preds))
    ignored = np.array(_errors(seq, OpenCVRGBD().predict(without_distortion(seq), CTX)))
    nearest = np.array(_errors(seq, OpenCVRGBD(depth_remap="nearest").predict(seq, CTX)))
    assert all(p.info["degenerate"] is False and p.info["undistorted"] for p in preds[:-1])
    assert err[:, 0].max() < DISTORTED_ROT_DEG and err[:, 1].max() < DISTORTED_TRANS_M
    assert ignored[:, 0].mean() > IGNORED_ROT_FACTOR * err[:, 0].mean()
    assert ignored[:, 1].mean() > IGNORED_TRANS_FACTOR * err[:, 1].mean()
    assert nearest[:, 0].mean() > NEAREST_ROT_FACTOR * err[:, 0].mean()


def test_zero_distortion_coefficients_change_nothing(box_room):
    from dataclasses import replace

    seq = Sequence(name="b", intrinsics=box_room.intrinsics, frames=box_room.frames[:3])
    zeros = replace(seq, intrinsics=replace(seq.intrinsics, distortion=(0.0,) * 5))
    for a, b in zip(OpenCVRGBD().predict(seq, CTX), OpenCVRGBD().predict(zeros, CTX)):
        assert a.info == b.info
        assert (a.cam1_from_cam0 is None and b.cam1_from_cam0 is None) or np.array_equal(a.cam1_from_cam0, b.cam1_from_cam0)


def test_undistortion_maps_sample_where_the_lens_puts_each_pinhole_pixel(box_room_distorted_slow):
    import cv2

    intr = box_room_distorted_slow.intrinsics
    map_u, map_v = undistortion_maps(cv2, intr)
    assert map_u.shape == (intr.height, intr.width) and map_u.dtype == np.float32
    v, u = np.mgrid[0:intr.height, 0:intr.width]
    expected = distort_points(np.c_[u.ravel(), v.ravel()].astype(float), intr)
    got = np.c_[map_u.ravel(), map_v.ravel()]
    assert np.max(np.abs(got - expected)) < MAP_AGREEMENT_PX


def test_remap_depth_never_blends_across_an_edge_or_a_hole():
    import cv2

    depth = np.full((6, 8), 2.0)
    depth[:, 4:] = 5.0              # a depth edge between columns 3 and 4
    depth[0, 0] = 0.0               # a hole
    rng = np.random.default_rng(0)
    mu, mv = rng.uniform(-1.0, 8.0, (20, 30)), rng.uniform(-1.0, 6.0, (20, 30))
    out = remap_depth(depth, mu, mv)
    inside = (np.rint(mu) >= 0) & (np.rint(mu) < 8) & (np.rint(mv) >= 0) & (np.rint(mv) < 6)
    assert set(np.unique(out[inside])) <= {0.0, 2.0, 5.0}   # only values the map holds
    assert np.all(out[~inside] == 0.0)
    near = remap_depth(depth, mu, mv, mode="nearest")
    ref = cv2.remap(depth.astype(np.float32), mu.astype(np.float32), mv.astype(np.float32), cv2.INTER_NEAREST,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    away_from_ties = (np.abs(mu % 1.0 - 0.5) > 1e-3) & (np.abs(mv % 1.0 - 0.5) > 1e-3)   # rounding of x.5 differs
    np.testing.assert_array_equal(near[away_from_ties], ref[away_from_ties])


def test_remap_depth_interpolates_within_one_surface():
    u = np.arange(10, dtype=float)
    depth = np.tile(3.0 + 0.01 * u, (5, 1))          # a slanted plane, 0.3 % per pixel
    out = remap_depth(depth, np.array([[2.25, 6.5]]), np.array([[1.5, 3.0]]))
    np.testing.assert_allclose(out, [[3.0225, 3.065]], rtol=1e-6)
    with pytest.raises(ValueError, match="mode"):
        remap_depth(depth, np.zeros((2, 2)), np.zeros((2, 2)), mode="cubic")
    with pytest.raises(ValueError, match="HxW"):
        remap_depth(depth[0], np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="map_u"):
        remap_depth(depth, np.zeros((2, 2)), np.zeros((2, 3)))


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
