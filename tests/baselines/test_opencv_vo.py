"""OpenCV essential-matrix VO: accuracy on the real KITTI sample and the analytic box room, failure paths."""
from __future__ import annotations

import numpy as np
import pytest
from sfmbench_test_pose_checks import angle_deg, direction_deg, gt_pairs, pair_errors, without_distortion

from sfmbench.baselines.features import detect, to_gray_u8
from sfmbench.baselines.opencv_vo import (OpenCVVO, rotation_compensated_parallax, sparse_depth_map,
                                          triangulate)
from sfmbench.geometry.transforms import axis_angle_to_rotmat, make_se3
from sfmbench.models.base import FitContext
from sfmbench.types import Sequence

CTX = FitContext(seed=0)

# Stated tolerances (measured values in the comments, seed 0).
KITTI_ROT_VS_OXTS_DEG = 0.1        # measured <= 0.02 deg on the 6 pairs
KITTI_TDIR_VS_OXTS_DEG = 2.5       # measured 0.46-1.32 deg
# poses.txt in the sample disagrees with the OXTS packets of the same frames by 0.84-1.17 deg
# per pair (and gives 0.46-0.54 m steps where OXTS gives 0.89-0.99 m at 8.7 m/s), so the VO
# can only agree with it to about that: measured 0.84-1.17 deg.
KITTI_ROT_VS_POSES_TXT_DEG = 1.5
# Over the 6 pairs against OXTS, at the default working width: the bounds are the full-resolution
# detector's rotation RMSE and mean direction error + 10 % (both widths' figures in
# docs/baselines.md, "Speed of the classical baselines").
KITTI_ROT_RMSE_VS_OXTS_DEG = 0.0167
KITTI_TDIR_MEAN_VS_OXTS_DEG = 0.868
KITTI_SILOG_MEAN = 0.25            # per-frame si-log after median scaling, mean over 7 frames (docs/baselines.md)
KITTI_DELTA1_FRACTION = 0.85       # pooled shared pixels within 1.25x of LiDAR: measured 0.92
# Triangulated pixels that land on a LiDAR pixel: measured 10-22 a frame, 108 in all (full
# resolution: 22-30, 186), so every frame is scored against some LiDAR depth.
KITTI_MIN_SHARED_PX_PER_FRAME = 8
KITTI_MIN_SHARED_PX_TOTAL = 90
BOX_ROT_DEG = 0.1                  # measured 0.004-0.02 deg (essential matrix, MAGSAC++)
BOX_TDIR_DEG = 1.5                 # measured 0.14-0.56 deg
BOX_PNP_TRANS_M = 0.01             # metric translation error with depth: measured 0.7-1.8 mm of 0.26 m steps
BOX_DEPTH_MEDREL = 0.05            # median relative depth error after median scaling
# The distorted box room (freiburg1 coefficients): with the keypoints undistorted the pose is as
# good as on a pinhole camera; with the coefficients ignored it is measurably worse (at least
# this factor on the mean rotation error, and on the depth_pnp translation error).
DISTORTED_ROT_DEG = 0.1
DISTORTED_PNP_TRANS_M = 0.003
#: the median relative error of the metric sparse depth at the stored pixels against the true depth
DISTORTED_PNP_DEPTH_MEDREL = 0.025
IGNORED_WORSE_FACTOR = 3.0


@pytest.fixture(scope="module")
def kitti_preds(kitti_sequence):
    return OpenCVVO().predict(kitti_sequence, CTX)


def test_kitti_rotation_and_direction_agree_with_oxts(kitti_preds, kitti_oxts_world_from_cam2):
    gts = gt_pairs(kitti_oxts_world_from_cam2)
    assert len(kitti_preds) == 7 and kitti_preds[-1].cam1_from_cam0 is None
    for pred, gt in zip(kitti_preds[:-1], gts):
        assert pred.info["degenerate"] is False
        est = pred.cam1_from_cam0
        assert angle_deg(est[:3, :3].T @ gt[:3, :3]) < KITTI_ROT_VS_OXTS_DEG
        assert direction_deg(est[:3, 3], gt[:3, 3]) < KITTI_TDIR_VS_OXTS_DEG
        assert np.linalg.norm(est[:3, 3]) == pytest.approx(1.0)  # scale protocol "none": unit norm


def test_kitti_pose_accuracy_is_pinned(kitti_preds, kitti_oxts_world_from_cam2):
    """Rotation RMSE and mean translation-direction error over the 6 real pairs (issue 37: a speed
    change may not cost more than 10 % of either)."""
    errs = np.array([(angle_deg(p.cam1_from_cam0[:3, :3].T @ g[:3, :3]), direction_deg(p.cam1_from_cam0[:3, 3], g[:3, 3]))
                     for p, g in zip(kitti_preds[:-1], gt_pairs(kitti_oxts_world_from_cam2))])
    assert np.sqrt(np.mean(errs[:, 0] ** 2)) < KITTI_ROT_RMSE_VS_OXTS_DEG
    assert errs[:, 1].mean() < KITTI_TDIR_MEAN_VS_OXTS_DEG


def test_kitti_rotation_agrees_with_poses_txt(kitti_preds, kitti_sequence):
    gts = gt_pairs([f.world_from_cam for f in kitti_sequence.frames])
    for pred, gt in zip(kitti_preds[:-1], gts):
        assert angle_deg(pred.cam1_from_cam0[:3, :3].T @ gt[:3, :3]) < KITTI_ROT_VS_POSES_TXT_DEG
        # forward driving: the camera moves along +z, so points move to -z in the next camera
        assert pred.cam1_from_cam0[2, 3] < -0.99


def test_kitti_sparse_depth_agrees_with_lidar(kitti_preds, kitti_sequence):
    silogs, ratios, n_shared = [], [], 0
    for pred, frame in zip(kitti_preds, kitti_sequence.frames):
        shared = (pred.depth > 0) & (frame.depth > 0)
        assert shared.sum() >= KITTI_MIN_SHARED_PX_PER_FRAME
        n_shared += int(shared.sum())
        d = np.log(pred.depth[shared]) - np.log(frame.depth[shared])
        silogs.append(np.sqrt(np.mean(d**2) - np.mean(d) ** 2))
        d -= np.median(d)  # median scaling
        ratios.append(np.exp(np.abs(d)))
    assert n_shared >= KITTI_MIN_SHARED_PX_TOTAL
    assert np.mean(silogs) < KITTI_SILOG_MEAN
    assert np.mean(np.concatenate(ratios) < 1.25) > KITTI_DELTA1_FRACTION


def test_images_narrower_than_the_working_width_are_detected_at_their_own_size(box_room):
    seq = Sequence(name="b", intrinsics=box_room.intrinsics, frames=box_room.frames[:3])
    assert box_room.intrinsics.width < OpenCVVO().cfg.max_image_width
    for a, b in zip(OpenCVVO().predict(seq, CTX), OpenCVVO(max_image_width=None).predict(seq, CTX)):
        assert a.info == b.info and np.array_equal(a.depth, b.depth)
        assert (a.cam1_from_cam0 is None and b.cam1_from_cam0 is None) or np.array_equal(a.cam1_from_cam0, b.cam1_from_cam0)
    shrunk = OpenCVVO(max_image_width=box_room.intrinsics.width // 2).predict(seq, CTX)
    assert all(p.info["degenerate"] is False for p in shrunk[:-1])


@pytest.mark.parametrize("scale", ["none", "gt_norm", "depth_pnp"])
def test_box_room_pose_and_depth(box_room, scale):
    preds = OpenCVVO(scale=scale).predict(box_room, CTX)
    gts = gt_pairs([f.world_from_cam for f in box_room.frames])
    for i, (pred, gt) in enumerate(zip(preds[:-1], gts)):
        est = pred.cam1_from_cam0
        assert pred.info["degenerate"] is False and pred.info["scale_protocol"] == scale
        assert angle_deg(est[:3, :3].T @ gt[:3, :3]) < BOX_ROT_DEG
        assert direction_deg(est[:3, 3], gt[:3, 3]) < BOX_TDIR_DEG
        true_norm = np.linalg.norm(gt[:3, 3])
        if scale == "none":
            assert np.linalg.norm(est[:3, 3]) == pytest.approx(1.0)
        elif scale == "gt_norm":
            assert np.linalg.norm(est[:3, 3]) == pytest.approx(true_norm)
        else:
            assert np.linalg.norm(est[:3, 3] - gt[:3, 3]) < BOX_PNP_TRANS_M
        depth, true = pred.depth, box_room.frames[i].depth
        ok = depth > 0
        assert ok.sum() > 100
        s = 1.0 if scale == "depth_pnp" else np.median(true[ok] / depth[ok])
        assert np.median(np.abs(depth[ok] * s - true[ok]) / true[ok]) < BOX_DEPTH_MEDREL
        if scale != "none":   # metric already: the median ratio is close to 1
            assert np.median(true[ok] / depth[ok]) == pytest.approx(1.0, abs=0.1 if scale == "gt_norm" else 0.02)
    assert preds[-1].cam1_from_cam0 is None and (preds[-1].depth > 0).sum() > 100  # last frame: from the last pair


@pytest.mark.parametrize("scale", ["none", "depth_pnp"])
def test_distorted_keypoints_are_undistorted_before_the_solvers(box_room_distorted, scale):
    seq = box_room_distorted
    preds = OpenCVVO(scale=scale).predict(seq, CTX)
    ignored = OpenCVVO(scale=scale).predict(without_distortion(seq), CTX)
    err, err_ignored = pair_errors(seq, preds), pair_errors(seq, ignored)
    assert all(p.info["degenerate"] is False and p.info["keypoints_undistorted"] for p in preds[:-1])
    assert all("keypoints_undistorted" not in p.info for p in ignored[:-1])
    assert err[:, 0].max() < DISTORTED_ROT_DEG
    assert err_ignored[:, 0].mean() > IGNORED_WORSE_FACTOR * err[:, 0].mean()
    # the sparse depth sits at the keypoints' stored (distorted) pixels, as the image's own depth does
    f0 = detect(to_gray_u8(seq.frames[0].image))
    keypoint_pixels = set(map(tuple, np.rint(f0.xy).astype(int)))
    v, u = np.nonzero(preds[0].depth)
    assert len(u) > 0 and set(zip(u.tolist(), v.tolist())) <= keypoint_pixels
    if scale == "depth_pnp":   # metric: translation and the sparse depth at the stored pixels
        assert err[:, 2].max() < DISTORTED_PNP_TRANS_M
        assert err_ignored[:, 2].mean() > IGNORED_WORSE_FACTOR * err[:, 2].mean()
        for pred, frame in zip(preds, seq.frames):
            ok = (pred.depth > 0) & (frame.depth > 0)
            assert np.median(np.abs(pred.depth[ok] / frame.depth[ok] - 1)) < DISTORTED_PNP_DEPTH_MEDREL


@pytest.mark.parametrize("scale", ["none", "depth_pnp"])
def test_zero_distortion_coefficients_change_nothing(box_room, scale):
    from dataclasses import replace

    seq = Sequence(name="b", intrinsics=box_room.intrinsics, frames=box_room.frames[:3])
    zeros = replace(seq, intrinsics=replace(seq.intrinsics, distortion=(0.0,) * 5))
    for a, b in zip(OpenCVVO(scale=scale).predict(seq, CTX), OpenCVVO(scale=scale).predict(zeros, CTX)):
        assert a.info == b.info and np.array_equal(a.depth, b.depth)
        assert (a.cam1_from_cam0 is None and b.cam1_from_cam0 is None) or np.array_equal(a.cam1_from_cam0, b.cam1_from_cam0)


def test_motion_masks_keep_features_off_the_moving_object(box_room_moving):
    seq = box_room_moving
    gts = gt_pairs([f.world_from_cam for f in seq.frames])
    masks = [(f.instance_mask > 0).astype(np.float32) for f in seq.frames]
    plain = OpenCVVO().predict(seq, CTX)
    masked = OpenCVVO().predict(seq, CTX, motion_masks=masks)
    via_ctx = OpenCVVO().predict(seq, FitContext(seed=0, options={"motion_masks": masks}))
    for a, b in zip(masked, via_ctx):
        assert np.array_equal(a.depth, b.depth)
    err_plain = [direction_deg(p.cam1_from_cam0[:3, 3], g[:3, 3]) for p, g in zip(plain[:-1], gts)]
    err_masked = [direction_deg(p.cam1_from_cam0[:3, 3], g[:3, 3]) for p, g in zip(masked[:-1], gts)]
    assert max(err_masked) < 2.0             # measured 1.15 and 0.35 deg (unmasked: 7.1 and 1.4)
    assert sum(err_masked) < sum(err_plain)
    for pred, frame in zip(masked, seq.frames):
        assert not np.any((pred.depth > 0) & (frame.instance_mask > 0))


def test_orb_option_runs(box_room):
    preds = OpenCVVO(feature="orb").predict(box_room, CTX)
    gts = gt_pairs([f.world_from_cam for f in box_room.frames])
    for pred, gt in zip(preds[:-1], gts):
        assert angle_deg(pred.cam1_from_cam0[:3, :3].T @ gt[:3, :3]) < 1.0


def test_deterministic_for_a_seed(box_room):
    a = OpenCVVO().predict(box_room, CTX)
    b = OpenCVVO().predict(box_room, CTX)
    for pa, pb in zip(a, b):
        assert np.array_equal(pa.depth, pb.depth)
        if pa.cam1_from_cam0 is not None:
            assert np.array_equal(pa.cam1_from_cam0, pb.cam1_from_cam0)


# ---------------------------------------------------------------- failure paths

def _seq_of(frames, like: Sequence) -> Sequence:
    return Sequence(name="t", intrinsics=like.intrinsics, frames=frames)


def test_identical_frames_are_degenerate_identity(box_room):
    f = box_room.frames[0]
    preds = OpenCVVO().predict(_seq_of([f, f, f], box_room), CTX)
    for p in preds[:-1]:
        assert p.info["degenerate"] is True and p.info["reason"] == "near_zero_translation"
        assert np.array_equal(p.cam1_from_cam0, np.eye(4))
        assert p.info["n_degenerate_pairs"] == 2
    assert all(np.all(p.depth == 0) for p in preds)


def test_identical_frames_with_depth_give_metric_identity(box_room):
    f = box_room.frames[0]
    preds = OpenCVVO(scale="depth_pnp").predict(_seq_of([f, f], box_room), CTX)
    assert preds[0].info["degenerate"] is False
    np.testing.assert_allclose(preds[0].cam1_from_cam0, np.eye(4), atol=1e-6)


def test_black_frame_and_two_frame_sequence(box_room):
    black = box_room.frames[1].with_(image=np.zeros_like(box_room.frames[1].image))
    preds = OpenCVVO().predict(_seq_of([box_room.frames[0], black], box_room), CTX)
    assert len(preds) == 2
    assert preds[0].info["degenerate"] is True and preds[0].info["reason"] == "too_few_matches"
    assert np.array_equal(preds[0].cam1_from_cam0, np.eye(4))
    assert preds[1].cam1_from_cam0 is None
    good = OpenCVVO().predict(_seq_of(list(box_room.frames[:2]), box_room), CTX)
    assert len(good) == 2 and good[0].info["degenerate"] is False and good[1].cam1_from_cam0 is None
    single = OpenCVVO().predict(_seq_of([box_room.frames[0]], box_room), CTX)
    assert len(single) == 1 and single[0].cam1_from_cam0 is None and np.all(single[0].depth == 0)


def test_gt_norm_without_ground_truth_scores_missing(box_room):
    frames = [f.with_(world_from_cam=None) for f in box_room.frames[:2]]
    pred = OpenCVVO(scale="gt_norm").predict(_seq_of(frames, box_room), CTX)[0]
    assert pred.cam1_from_cam0 is None and pred.info["reason"] == "no_ground_truth_pose"


def test_pnp_without_depth_is_flagged(box_room):
    frames = [f.with_(depth=None) for f in box_room.frames[:2]]
    pred = OpenCVVO(scale="depth_pnp").predict(_seq_of(frames, box_room), CTX)[0]
    assert pred.info["degenerate"] is True and pred.info["reason"] == "no_depth"


def test_working_width_defaults():
    from sfmbench.baselines.opencv_vo import DEFAULT_MAX_IMAGE_WIDTH

    assert OpenCVVO().cfg.max_image_width == DEFAULT_MAX_IMAGE_WIDTH
    assert OpenCVVO(scale="gt_norm").config()["max_image_width"] == DEFAULT_MAX_IMAGE_WIDTH
    # ORB and depth_pnp lose accuracy on the real frames at the smaller width: full resolution
    assert OpenCVVO(feature="orb").cfg.max_image_width is None
    assert OpenCVVO(scale="depth_pnp").cfg.max_image_width is None
    assert OpenCVVO(feature="orb", max_image_width=640).cfg.max_image_width == 640
    cfg = OpenCVVO().config()
    assert OpenCVVO(**{k: v for k, v in cfg.items() if k != "name"}).config() == cfg


def test_bad_config_is_rejected():
    for bad in ({"feature": "surf"}, {"scale": "gt_sequence"}, {"ratio": 1.5}, {"essential_method": "x"},
                {"max_image_width": 0}, {"max_image_width": 640.5}, {"max_image_width": "full"}):
        with pytest.raises(ValueError):
            OpenCVVO(**bad)


# ---------------------------------------------------------------- helpers with known answers

def test_rotation_compensated_parallax_is_zero_for_pure_rotation():
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    R = axis_angle_to_rotmat(np.radians([1.0, 3.0, -2.0]))
    pts = np.random.default_rng(0).uniform([-2, -2, 2], [2, 2, 10], (50, 3))
    xy0 = pts @ K.T
    xy0 = xy0[:, :2] / xy0[:, 2:]
    xy1 = (pts @ R.T) @ K.T
    xy1 = xy1[:, :2] / xy1[:, 2:]
    np.testing.assert_allclose(rotation_compensated_parallax(xy0, xy1, K, R), 0.0, atol=1e-9)


def test_triangulate_recovers_points_and_rejects_behind():
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    cam1_from_cam0 = make_se3(axis_angle_to_rotmat(np.radians([0, 2.0, 0])), np.array([-0.5, 0, 0]))
    pts = np.array([[0.1, 0.2, 4.0], [-1.0, 0.5, 6.0], [0.0, 0.0, -3.0]])
    def proj(p):
        q = p @ K.T
        return q[:, :2] / q[:, 2:]
    xy0 = proj(pts)
    xy1 = proj(pts @ cam1_from_cam0[:3, :3].T + cam1_from_cam0[:3, 3])
    out, keep = triangulate(xy0, xy1, K, cam1_from_cam0, min_angle_deg=0.5, max_reprojection_px=1.0)
    assert keep.tolist() == [True, True, False]
    np.testing.assert_allclose(out[:2], pts[:2], rtol=1e-8)


def test_sparse_depth_map_nearest_wins():
    m = sparse_depth_map(np.array([[1.2, 0.6], [0.8, 1.4], [5.0, 5.0], [-3, 0]]), np.array([3.0, 2.0, 1.0, 1.0]), 3, 4)
    assert m[1, 1] == 2.0 and m.sum() == 2.0


def test_kitti_through_the_loader(kitti_raw_tiny, kitti_sequence, kitti_oxts_world_from_cam2, kitti_preds):
    """The loader's frames and OXTS poses are what the fixture reads by hand, so the VO results carry over."""
    from sfmbench.data import load_dataset

    (seq,) = load_dataset("kitti_raw", kitti_raw_tiny)
    assert seq.intrinsics == kitti_sequence.intrinsics and len(seq) == len(kitti_sequence)
    ours = gt_pairs(kitti_oxts_world_from_cam2)
    theirs = gt_pairs([f.world_from_cam for f in seq.frames])
    for a, b, pred in zip(ours, theirs, kitti_preds):
        np.testing.assert_allclose(a, b, atol=1e-4)   # measured 7e-6
        assert angle_deg(pred.cam1_from_cam0[:3, :3].T @ b[:3, :3]) < KITTI_ROT_VS_OXTS_DEG
    for mine, loaded in zip(kitti_sequence.frames, seq.frames):
        assert np.array_equal(mine.image, loaded.image)
        np.testing.assert_allclose(np.nan_to_num(loaded.depth), mine.depth, atol=1e-3)
