"""The classical baselines on the built-in scenes (generator preset "tiny", seed 0), read by the loaders.

Measured values (seed 0) are in the comments; the asserted bounds leave margin for them.
"""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench_test_pose_checks import pair_errors

from sfmbench.baselines.colmap import Colmap
from sfmbench.baselines.floors import FullMask
from sfmbench.baselines.motion_seg import ClassicalMotionSeg
from sfmbench.baselines.opencv_rgbd import OpenCVRGBD
from sfmbench.baselines.opencv_vo import OpenCVVO
from sfmbench.models.base import FitContext

CTX = FitContext(seed=0)
FORMATS = ["kitti_raw", "tum_rgbd", "moseg"]


@pytest.fixture(scope="module")
def builtin(tmp_path_factory):
    from sfmbench.data import load_dataset
    from sfmbench.data.synth import write_all

    roots = write_all(tmp_path_factory.mktemp("builtin"), preset="tiny", seed=0, formats=FORMATS)
    return {fmt: (roots[fmt], load_dataset(fmt, roots[fmt])) for fmt in FORMATS}


def _silog(pred_depth, true_depth):
    ok = (pred_depth > 0) & (true_depth > 0)
    d = np.log(pred_depth[ok]) - np.log(true_depth[ok])
    return float(np.sqrt(np.mean(d**2) - np.mean(d) ** 2))


def _room(builtin, suffix):
    return next(s for s in builtin["tum_rgbd"][1] if s.name.endswith(suffix))


def test_vo_on_street_drives(builtin):
    errs = np.concatenate([pair_errors(seq, OpenCVVO().predict(seq, CTX)) for seq in builtin["kitti_raw"][1]])
    assert len(errs) == 9
    # median over the 9 pairs: measured 0.16 deg rotation, 3.4 deg direction; the worst pair
    # (drive 1, moving trucks over 23 % of the frame) is 4.8 / 74 deg, see the masked test.
    assert np.median(errs[:, 0]) < 0.4 and np.median(errs[:, 1]) < 6.0


def test_vo_with_true_motion_masks_fixes_the_moving_truck_pair(builtin):
    root, seqs = builtin["kitti_raw"]
    seq = seqs[0]
    gt_dir = root / "sfmbench_gt" / seq.name
    masks = []
    for f in seq.frames:
        with np.load(gt_dir / f"{f.name}.npz") as z:
            masks.append(np.isin(z["body_id"], np.flatnonzero(z["moving"])).astype(np.float32))
    plain = pair_errors(seq, OpenCVVO().predict(seq, CTX))
    masked = pair_errors(seq, OpenCVVO().predict(seq, CTX, motion_masks=masks))
    assert plain[0, 1] > 30.0            # measured 74 deg
    assert masked[0, 0] < 0.5 and masked[0, 1] < 6.0   # measured 0.09 / 2.7 deg


def test_vo_metric_with_depth_on_rooms(builtin):
    for seq in builtin["tum_rgbd"][1]:
        errs = pair_errors(seq, OpenCVVO(scale="depth_pnp").predict(seq, CTX))
        assert errs[:, 0].max() < 0.1      # measured <= 0.054 deg
        assert errs[:, 2].max() < 0.003    # measured <= 1.6 mm (steps of 2-37 mm)


def test_vo_rotation_only_option_on_the_rotating_room(builtin):
    seq = _room(builtin, "_360")
    ident = OpenCVVO().predict(seq, CTX)
    rot_only = OpenCVVO(degenerate_pose="rotation_only").predict(seq, CTX)
    for a, b in zip(ident[:-1], rot_only[:-1]):
        assert a.info["degenerate"] and a.info["reason"] == "near_zero_translation"
        assert np.array_equal(a.cam1_from_cam0, np.eye(4))
        assert b.info["rotation_only"] is True and np.all(b.cam1_from_cam0[:3, 3] == 0)
    assert pair_errors(seq, rot_only)[:, 0].max() < 0.15   # measured <= 0.083 (identity: 1.8-1.9)


def test_vo_sparse_depth_on_a_room(builtin):
    seq = _room(builtin, "_teddy")
    preds = OpenCVVO().predict(seq, CTX)
    assert max(_silog(p.depth, f.depth) for p, f in zip(preds, seq.frames)) < 0.15   # measured 0.03-0.095


def test_rgbd_odometry_on_rooms(builtin):
    for seq in builtin["tum_rgbd"][1]:
        errs = pair_errors(seq, OpenCVRGBD().predict(seq, CTX))
        assert errs[:, 0].max() < 0.01 and errs[:, 2].max() < 0.001   # measured <= 0.002 deg, 0.2 mm


def test_colmap_registers_a_textured_room_and_matches_truth(builtin):
    seq = _room(builtin, "_teddy")
    preds = Colmap(scale="gt_sequence").predict(seq, CTX)
    assert preds[0].info["n_registered"] == len(seq) and preds[0].info["unregistered"] == []
    errs = pair_errors(seq, preds)
    assert errs[:, 0].max() < 0.3 and errs[:, 1].max() < 8.0   # measured <= 0.13 deg, <= 5.3 deg
    assert errs[:, 2].max() < 0.005                            # measured <= 2.3 mm after gt_sequence
    assert max(_silog(p.depth, f.depth) for p, f in zip(preds, seq.frames)) < 0.08   # measured 0.029-0.049


def test_classical_segmentation_beats_the_full_mask_floor(builtin):
    def best_ious(method):
        out = []
        for seq in builtin["moseg"][1]:
            for pred, frame in zip(method.predict(seq, CTX)[:-1], seq.frames):
                if frame.instance_mask is None:
                    continue
                for k in np.unique(frame.instance_mask):
                    if k <= 0:
                        continue
                    gt = frame.instance_mask == k
                    props = [m > 0.5 for m in pred.masks] + [m <= 0.5 for m in pred.masks]
                    out.append(max((p & gt).sum() / max((p | gt).sum(), 1) for p in props))
        return np.array(out)

    classical, floor = best_ious(ClassicalMotionSeg()), best_ious(FullMask())
    assert len(classical) > 0 and len(classical) == len(floor)
    assert classical.max() > 0.6                     # measured 0.81
    assert classical.mean() > 3 * floor.mean()       # measured 0.29 vs 0.05
