"""COLMAP through pycolmap on a few small frames: registration, poses, sparse depth, failure paths."""
from __future__ import annotations

import numpy as np
import pytest
from sfmbench_test_pose_checks import angle_deg, direction_deg, gt_pairs, pair_errors, without_distortion

from sfmbench.baselines.colmap import Colmap, check_pycolmap_version, colmap_camera, import_pycolmap
from sfmbench.geometry.distortion import project_points
from sfmbench.errors import InputError, PluginError
from sfmbench.models.base import FitContext
from sfmbench.types import Intrinsics, Sequence

# Stated tolerances (measured, seed 0, single thread, in the comments).
BOX_ROT_DEG = 0.15          # measured 0.017-0.078 deg on the 4 pairs
BOX_TDIR_DEG = 3.0          # measured 0.18-1.94 deg
BOX_GT_SEQ_NORM_REL = 0.02  # |t| vs truth after the gt_sequence protocol: measured <= 0.2 %
BOX_DEPTH_MEDREL = 0.03     # median relative error after median scaling: measured 0.009-0.010
KITTI_ROT_VS_OXTS_DEG = 0.1   # 7-frame run measured <= 0.026 deg; this test uses 3 frames
KITTI_DEPTH_MEDREL = 0.05     # vs LiDAR after median scaling: 7-frame run measured 0.006-0.014
# All 7 real frames against OXTS, SIFT at most 720 px (max_image_size): the bounds are the rotation
# RMSE and mean direction error measured at COLMAP's own size, before the working size, + 10 %
# (both sizes' figures in docs/baselines.md, "Speed of the classical baselines"); 7 registered.
KITTI7_ROT_RMSE_DEG = 0.0184
KITTI3_MIN_SHARED_PX = 15
KITTI7_TDIR_MEAN_DEG = 0.858
# The distorted box room (freiburg1 coefficients): with COLMAP's FULL_OPENCV camera the poses and
# depth are as good as on a pinhole camera; ignoring the coefficients is worse by these factors.
DISTORTED_ROT_DEG = 0.1
DISTORTED_DEPTH_MEDREL = 0.02
IGNORED_ROT_FACTOR = 3.0
IGNORED_DEPTH_FACTOR = 2.0
FR1 = Intrinsics(517.3, 516.5, 318.6, 255.3, 640, 480, (0.2624, -0.9531, -0.0054, 0.0026, 1.1633))


def _gt_pairs(seq):
    return gt_pairs([f.world_from_cam for f in seq.frames])


@pytest.fixture(scope="module")
def box_run(box_room, tmp_path_factory):
    work = tmp_path_factory.mktemp("colmap_work")
    preds = Colmap(scale="gt_sequence").predict(box_room, FitContext(seed=0, work_dir=str(work)))
    return preds, work


def test_registers_every_frame_and_matches_truth(box_room, box_run):
    preds, _ = box_run
    assert len(preds) == len(box_room)
    info = preds[0].info
    assert info["failed"] is False and info["n_registered"] == 5 and info["unregistered"] == []
    assert info["model_sizes"] == [5] and info["matching"] == "exhaustive"
    for pred, gt in zip(preds[:-1], _gt_pairs(box_room)):
        est = pred.cam1_from_cam0
        assert angle_deg(est[:3, :3].T @ gt[:3, :3]) < BOX_ROT_DEG
        assert direction_deg(est[:3, 3], gt[:3, 3]) < BOX_TDIR_DEG
        assert np.linalg.norm(est[:3, 3]) == pytest.approx(np.linalg.norm(gt[:3, 3]), rel=BOX_GT_SEQ_NORM_REL)
    assert preds[-1].cam1_from_cam0 is None


def test_sparse_depth_agrees_with_true_depth(box_room, box_run):
    preds, _ = box_run
    for pred, frame in zip(preds, box_room.frames):
        ok = pred.depth > 0
        assert ok.sum() > 200
        ratio = frame.depth[ok] / pred.depth[ok]
        assert np.median(np.abs(ratio / np.median(ratio) - 1.0)) < BOX_DEPTH_MEDREL
        assert np.median(ratio) == pytest.approx(1.0, abs=0.03)  # gt_sequence scale makes it metric


def test_log_is_captured_not_printed(box_room, tmp_path, capfd):
    capfd.readouterr()
    preds = Colmap().predict(box_room.__class__(name="cap", intrinsics=box_room.intrinsics, frames=box_room.frames[:3]),
                             FitContext(seed=0, work_dir=str(tmp_path)))
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    log = tmp_path / "colmap" / "cap" / "colmap.log"
    assert preds[0].info["log"] == str(log)
    assert "incremental_pipeline" in log.read_text()


def test_deterministic_for_a_seed(box_room, box_run):
    again = Colmap(scale="gt_sequence").predict(box_room, FitContext(seed=0))
    for a, b in zip(box_run[0], again):
        assert np.array_equal(a.depth, b.depth)
        if a.cam1_from_cam0 is not None:
            np.testing.assert_array_equal(a.cam1_from_cam0, b.cam1_from_cam0)


def test_moving_object_breaks_colmap_until_masked(box_room_moving):
    seq = box_room_moving
    gts = _gt_pairs(seq)
    masks = [(f.instance_mask > 0).astype(np.float32) for f in seq.frames]
    plain = Colmap().predict(seq, FitContext(seed=0))
    masked = Colmap().predict(seq, FitContext(seed=0), motion_masks=masks)
    err_plain = max(direction_deg(p.cam1_from_cam0[:3, 3], g[:3, 3]) for p, g in zip(plain[:-1], gts))
    err_masked = max(direction_deg(p.cam1_from_cam0[:3, 3], g[:3, 3]) for p, g in zip(masked[:-1], gts))
    assert err_plain > 20.0      # measured 59 deg: the textured sphere dominates the matches
    assert err_masked < 8.0      # measured 4.7 and 2.0 deg
    for pred, frame in zip(masked, seq.frames):
        assert not np.any((pred.depth > 0) & (frame.instance_mask > 0))


def test_kitti_three_frames_agree_with_oxts_and_lidar(kitti_sequence, kitti_oxts_world_from_cam2):
    # Every third frame (2.7 m apart): three consecutive frames (0.9 m steps, forward motion) are
    # too little parallax for COLMAP's initial pair even at the tuned 4 degrees.
    pick = [0, 3, 6]
    seq = Sequence(name="kitti3", intrinsics=kitti_sequence.intrinsics, frames=[kitti_sequence.frames[i] for i in pick])
    preds = Colmap().predict(seq, FitContext(seed=0))
    assert preds[0].info["n_registered"] == 3
    w = kitti_oxts_world_from_cam2[pick]
    for pred, gt in zip(preds[:-1], gt_pairs(w)):
        assert angle_deg(pred.cam1_from_cam0[:3, :3].T @ gt[:3, :3]) < KITTI_ROT_VS_OXTS_DEG
    ratios = []   # one reconstruction, one scale: pooled over the frames
    for pred, frame in zip(preds, seq.frames):
        shared = (pred.depth > 0) & (frame.depth > 0)
        ratios.append(frame.depth[shared] / pred.depth[shared])
    ratio = np.concatenate(ratios)
    # SIFT at 720 px gives fewer shared LiDAR pixels at the same accuracy (docs/baselines.md)
    assert ratio.size >= KITTI3_MIN_SHARED_PX
    assert np.median(np.abs(ratio / np.median(ratio) - 1.0)) < KITTI_DEPTH_MEDREL


def test_kitti_seven_frames_register_and_keep_their_accuracy(kitti_sequence, kitti_oxts_world_from_cam2):
    preds = Colmap().predict(kitti_sequence, FitContext(seed=0))
    assert preds[0].info["n_registered"] == 7 and preds[0].info["matching"] == "exhaustive"
    errs = np.array([(angle_deg(p.cam1_from_cam0[:3, :3].T @ g[:3, :3]), direction_deg(p.cam1_from_cam0[:3, 3], g[:3, 3]))
                     for p, g in zip(preds[:-1], gt_pairs(kitti_oxts_world_from_cam2))])
    assert np.sqrt(np.mean(errs[:, 0] ** 2)) < KITTI7_ROT_RMSE_DEG
    assert errs[:, 1].mean() < KITTI7_TDIR_MEAN_DEG


# ---------------------------------------------------------------- failure paths

def test_identical_frames_fail_clearly(box_room):
    f = box_room.frames[0]
    preds = Colmap().predict(Sequence(name="same", intrinsics=box_room.intrinsics, frames=[f, f, f]), FitContext(seed=0))
    assert len(preds) == 3
    for p in preds:
        assert p.info["failed"] is True and "no model" in p.info["reason"]
        assert p.cam1_from_cam0 is None and np.all(p.depth == 0)
    assert preds[0].info["missing"] is True


def test_black_frame_is_reported_unregistered_and_scored_missing(box_room):
    frames = list(box_room.frames[:4])
    frames[2] = frames[2].with_(image=np.zeros_like(frames[2].image))
    preds = Colmap().predict(Sequence(name="black", intrinsics=box_room.intrinsics, frames=frames), FitContext(seed=0))
    assert len(preds) == 4
    assert preds[0].info["unregistered"] == [frames[2].name] and preds[0].info["n_registered"] == 3
    assert preds[0].cam1_from_cam0 is not None
    assert preds[1].cam1_from_cam0 is None and preds[1].info["missing"] is True   # 1 -> black
    assert preds[2].cam1_from_cam0 is None and preds[2].info["registered"] is False
    assert np.all(preds[2].depth == 0)


def test_two_frame_sequence(box_room):
    seq = Sequence(name="two", intrinsics=box_room.intrinsics, frames=box_room.frames[:2])
    preds = Colmap(scale="gt_norm").predict(seq, FitContext(seed=0))
    gt = _gt_pairs(seq)[0]
    est = preds[0].cam1_from_cam0
    assert preds[0].info["n_registered"] == 2
    assert angle_deg(est[:3, :3].T @ gt[:3, :3]) < BOX_ROT_DEG        # measured 0.008 deg
    assert np.linalg.norm(est[:3, 3] - gt[:3, 3]) < 0.02                # gt_norm: measured 0.001 m
    assert preds[1].cam1_from_cam0 is None and (preds[0].depth > 0).sum() > 50


def test_size_mismatch_and_version_check(box_room):
    bad = Sequence(name="bad", intrinsics=Intrinsics(100.0, 100.0, 50.0, 40.0, 100, 80), frames=box_room.frames[:2])
    with pytest.raises(InputError, match="intrinsics are for 100x80"):
        Colmap().predict(bad, FitContext(seed=0))
    with pytest.raises(PluginError, match="needs pycolmap 4.2"):
        check_pycolmap_version("3.11.1")
    assert check_pycolmap_version().startswith("4.2.")
    with pytest.raises(ValueError):
        Colmap(scale="depth_pnp")
    for bad in (0, 720.5, True):
        with pytest.raises(ValueError, match="max_image_size"):
            Colmap(max_image_size=bad)


def test_colmap_camera_models_for_known_intrinsics():
    pinhole = Intrinsics(500.0, 501.0, 319.5, 239.5, 640, 480)
    assert colmap_camera(pinhole) == ("PINHOLE", (500.0, 501.0, 320.0, 240.0))
    assert colmap_camera(Intrinsics(500.0, 501.0, 319.5, 239.5, 640, 480, (0.0,) * 5))[0] == "PINHOLE"
    four = Intrinsics(500.0, 501.0, 319.5, 239.5, 640, 480, (0.1, -0.2, 0.001, 0.002))
    assert colmap_camera(four) == ("OPENCV", (500.0, 501.0, 320.0, 240.0, 0.1, -0.2, 0.001, 0.002))
    assert colmap_camera(FR1) == ("FULL_OPENCV", (517.3, 516.5, 319.1, 255.8, 0.2624, -0.9531, -0.0054, 0.0026,
                                                  1.1633, 0.0, 0.0, 0.0))


def test_colmap_full_opencv_projects_as_ours():
    pycolmap = import_pycolmap()
    model, params = colmap_camera(FR1)
    cam = pycolmap.Camera(model=model, width=FR1.width, height=FR1.height, params=list(params))
    rng = np.random.default_rng(0)
    z = rng.uniform(0.5, 4.0, 200)
    pts = np.c_[rng.uniform(-0.6, 0.6, (200, 2)) * z[:, None], z]
    np.testing.assert_allclose(cam.img_from_cam(pts) - 0.5, project_points(pts, FR1), atol=1e-9)   # COLMAP: +0.5


def _depth_medrel(preds, seq):
    out = []
    for pred, frame in zip(preds, seq.frames):
        ok = (pred.depth > 0) & (frame.depth > 0)
        ratio = pred.depth[ok] / frame.depth[ok]
        out.append(float(np.median(np.abs(ratio / np.median(ratio) - 1))))
    return np.array(out)


def test_distortion_is_given_to_colmap_and_kept_fixed(box_room_distorted, tmp_path):
    pycolmap = import_pycolmap()
    seq = box_room_distorted
    preds = Colmap(scale="gt_sequence").predict(seq, FitContext(seed=0, work_dir=str(tmp_path / "with")))
    ignored = Colmap(scale="gt_sequence").predict(without_distortion(seq), FitContext(seed=0, work_dir=str(tmp_path / "without")))
    assert preds[0].info["failed"] is False and preds[0].info["n_registered"] == len(seq)
    models = sorted((tmp_path / "with" / "colmap").glob("*/sparse/*"))
    assert models
    model, params = colmap_camera(seq.intrinsics)
    for folder in models:   # the known camera, distortion included, left as given
        for cam in pycolmap.Reconstruction(str(folder)).cameras.values():
            assert cam.model.name == model == "FULL_OPENCV"
            np.testing.assert_array_equal(np.asarray(cam.params), params)
    err, err_ignored = pair_errors(seq, preds), pair_errors(seq, ignored)
    assert err[:, 0].max() < DISTORTED_ROT_DEG
    assert err_ignored[:, 0].mean() > IGNORED_ROT_FACTOR * err[:, 0].mean()
    depth, depth_ignored = _depth_medrel(preds, seq), _depth_medrel(ignored, seq)
    assert depth.max() < DISTORTED_DEPTH_MEDREL
    assert depth_ignored.mean() > IGNORED_DEPTH_FACTOR * depth.mean()
