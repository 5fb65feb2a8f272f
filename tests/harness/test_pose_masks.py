"""Pose and mask suites on hand-made sequences with known answers, and the trajectory exports."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from dataclasses import replace

import numpy as np

from sfmbench.geometry.transforms import axis_angle_to_rotmat, make_se3
from sfmbench.report import write_suite_outputs
from sfmbench.runner import run_suite
from sfmbench.suites import PROFILES, SUITES, MethodSpec, ScaleProtocol
from sfmbench.types import Frame, Intrinsics, Sequence

H, W = 10, 14
STEP_T = np.array([0.03, -0.01, 0.05])   # metres per frame, camera frame
STEP_ANGLE_DEG = 2.0                     # about the y axis


def room(name: str, n: int = 5, seed: int = 0) -> Sequence:
    """A camera moving by a fixed step: world_from_cam[i+1] = world_from_cam[i] @ step."""
    rng = np.random.default_rng(seed)
    step = make_se3(axis_angle_to_rotmat(np.array([0.0, np.radians(STEP_ANGLE_DEG), 0.0])), STEP_T)
    pose = np.eye(4)
    frames = []
    for i in range(n):
        depth = np.full((H, W), 2.0, np.float32)
        frames.append(Frame(image=rng.integers(0, 255, (H, W, 3), dtype=np.uint8), name=f"{1000 + i}",
                            timestamp=10.0 + 0.05 * i, depth=depth, world_from_cam=pose))
        pose = pose @ step
    return Sequence(name, Intrinsics(12.0, 12.0, 6.5, 4.5, W, H), frames, dataset="tum_rgbd")


def test_identity_pose_scores_the_ground_truth_step_and_trajectories_are_written(tmp_path):
    suite = replace(SUITES["tum_pose"], methods=(MethodSpec("identity_pose", scale=ScaleProtocol.METRIC),))
    data = {"tum_rgbd": [room("rgbd_dataset_freiburg3_a", seed=1), room("rgbd_dataset_freiburg3_b", seed=2)]}
    run = run_suite(suite, PROFILES["default"], out=tmp_path, datasets=data, progress=False, log=lambda m: None)
    write_suite_outputs(run, figures=False)
    rec = {(r.sequence, r.metric): r.value for r in run.records if r.method == "identity_pose" and not r.frame}
    for seq in ("rgbd_dataset_freiburg3_a", "rgbd_dataset_freiburg3_b"):
        # No motion against a constant step: every pair's error is the step itself.
        assert np.isclose(rec[(seq, "rpe_trans_m_rmse")], np.linalg.norm(STEP_T))
        assert np.isclose(rec[(seq, "rpe_rot_deg_rmse")], STEP_ANGLE_DEG)
        assert rec[(seq, "rpe_pairs")] == 4 and rec[(seq, "rpe_pairs_missing")] == 0
    table = (tmp_path / "tum_pose" / "table.md").read_text()
    assert "rgbd_dataset_freiburg3_a trans. (m)" in table
    assert f"{np.linalg.norm(STEP_T):.3f}" in table
    assert "each pair's error E = A^-1 B, as evo computes it" in table  # the legend names the RPE form
    # The trajectory starts at the ground-truth first pose and never moves (identity steps).
    traj = np.loadtxt(tmp_path / "tum_pose" / "trajectories" / "identity_pose" / "rgbd_dataset_freiburg3_a.tum")
    assert traj.shape == (5, 8)
    assert np.allclose(traj[:, 0], 10.0 + 0.05 * np.arange(5))
    assert np.allclose(traj[:, 1:4], 0.0) and np.allclose(traj[:, 7], 1.0)
    # evo's own CLI reads the files and agrees with our frame-to-frame RPE.
    gt = tmp_path / "tum_pose" / "trajectories" / "groundtruth" / "rgbd_dataset_freiburg3_a.tum"
    evo_rpe = shutil.which("evo_rpe", path=str(Path(sys.executable).parent)) or "evo_rpe"
    res = subprocess.run([evo_rpe, "tum", str(gt), str(gt.parent.parent / "identity_pose" / gt.name),
                          "--delta", "1", "--delta_unit", "f", "--pose_relation", "trans_part", "--no_warnings"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    rmse = float(next(ln for ln in res.stdout.splitlines() if ln.strip().startswith("rmse")).split()[1])
    assert np.isclose(rmse, np.linalg.norm(STEP_T), rtol=1e-5)


def test_full_mask_best_match_iou_is_the_object_area_fraction(tmp_path):
    rng = np.random.default_rng(3)
    frames = []
    for i in range(3):
        mask = np.zeros((H, W), np.int32)
        mask[2:6, 3:10] = 1          # 28 px
        mask[7:9, 0:4] = 2           # 8 px
        frames.append(Frame(image=rng.integers(0, 255, (H, W, 3), dtype=np.uint8), name=f"seq_{i:02d}",
                            instance_mask=mask if i < 2 else None))
    seq = Sequence("cars", Intrinsics.from_normalized(width=W, height=H), frames, dataset="moseg")
    suite = replace(SUITES["moseg_iou"], methods=(MethodSpec("full_mask", scale=ScaleProtocol.NOT_APPLICABLE),))
    run = run_suite(suite, PROFILES["default"], out=tmp_path, datasets={"moseg": [seq]}, progress=False,
                    log=lambda m: None)
    write_suite_outputs(run, figures=False)
    ious = {r.frame: r.value for r in run.records if r.metric == "best_match_iou"}
    # Proposals: the full mask (IoU = |O| / HW) and its empty complement (IoU 0).
    assert ious == {"seq_00:1": 28 / (H * W), "seq_00:2": 8 / (H * W), "seq_01:1": 28 / (H * W), "seq_01:2": 8 / (H * W)}
    table = (tmp_path / "moseg_iou" / "table.md").read_text()
    assert f"{np.mean(list(ious.values())):.3f}" in table
    assert "MoSeg best-match IoU (paper)" in table  # the paper's column, blank for a row the paper has not


def test_rpe_error_form_follows_the_suites_association():
    # a turning, wobbling estimate on a turning trajectory, where the two error forms differ:
    # TUM's evaluate_rpe.py takes E = B A^-1, evo (and Sturm et al.'s eq. 2) E = A^-1 B
    from evo.core import metrics as evo_metrics
    from evo.core.trajectory import PosePath3D

    from sfmbench.runner.scoring import score_pose
    from sfmbench.suites import Association
    from sfmbench.types import Prediction

    rng = np.random.default_rng(5)
    seq = room("rgbd_dataset_freiburg1_x", n=8, seed=3)
    gt = [f.world_from_cam for f in seq.frames]
    preds = []
    for i in range(len(gt) - 1):
        A = np.linalg.inv(gt[i]) @ gt[i + 1]
        noise = make_se3(axis_angle_to_rotmat(rng.normal(scale=0.1, size=3)), rng.normal(scale=0.05, size=3))
        preds.append(Prediction(cam1_from_cam0=np.linalg.inv(A @ noise)))  # B = A noise
    preds.append(Prediction())
    trans_of = {}
    for assoc in (Association.TUM, Association.EVO):
        suite = replace(SUITES["tum_pose"], pose=replace(SUITES["tum_pose"].pose, association=assoc))
        recs = score_pose(suite, MethodSpec("m", scale=ScaleProtocol.METRIC), "tum_rgbd", seq, preds)
        trans = np.array([r.value for r in recs if r.metric == "rpe_trans_m"])
        rot = np.array([r.value for r in recs if r.metric == "rpe_rot_deg"])
        A = [np.linalg.inv(gt[i]) @ gt[i + 1] for i in range(len(gt) - 1)]
        B = [np.linalg.inv(p.cam1_from_cam0) for p in preds[:-1]]
        if assoc is Association.TUM:  # the script's ominus(ominus(est1, est0), ominus(gt1, gt0))
            E = [b @ np.linalg.inv(a) for a, b in zip(A, B)]
            np.testing.assert_allclose(trans, [np.linalg.norm(e[:3, 3]) for e in E], rtol=1e-10)
        else:  # evo's RPE over the chained estimate, consecutive pairs
            est = [gt[0]]
            for b in B:
                est.append(est[-1] @ b)
            out = {}
            for rel in (evo_metrics.PoseRelation.translation_part, evo_metrics.PoseRelation.rotation_angle_deg):
                rpe = evo_metrics.RPE(rel, delta=1, delta_unit=evo_metrics.Unit.frames, all_pairs=False)
                rpe.process_data((PosePath3D(poses_se3=list(gt)), PosePath3D(poses_se3=est)))
                out[rel] = np.array(rpe.error)
            np.testing.assert_allclose(trans, out[evo_metrics.PoseRelation.translation_part], rtol=1e-8)
            np.testing.assert_allclose(rot, out[evo_metrics.PoseRelation.rotation_angle_deg], rtol=1e-6, atol=1e-8)
        trans_of[assoc] = trans
    # the forms differ here by millimetres, so the test tells them apart
    assert np.abs(trans_of[Association.TUM] - trans_of[Association.EVO]).max() > 1e-3
