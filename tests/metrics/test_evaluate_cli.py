"""`sfmbench evaluate pose|depth|masks` end to end through sfmbench.cli.main.main([...])."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sfmbench.cli.main import main
from sfmbench.metrics import depth as D
from sfmbench.metrics import pose as P

HERE = Path(__file__).resolve().parent


def _run(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def _json(capsys, argv):
    rc, out, err = _run(capsys, argv)
    assert rc == 0, err
    return json.loads(out)


def _reference_module():
    """The independent evaluate_rpe.py transcription lives in test_pose.py; load it by path."""
    spec = importlib.util.spec_from_file_location("sfmbench_test_pose_reference", HERE / "test_pose.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---- pose -----------------------------------------------------------------------------------

def test_freiburg1_xyz_tum_mode_equals_transcribed_script(capsys, tum_trajectories):
    gt = tum_trajectories / "freiburg1_xyz-groundtruth.txt"
    est = tum_trajectories / "freiburg1_xyz-rgbdslam.txt"
    out = _json(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(est), "--association", "tum", "--json"])
    ref = _reference_module()
    n, ts, rs, _ = ref._ref_evaluate(ref._ref_read(gt), ref._ref_read(est))
    assert out["pairs"] == n
    assert set(out) >= {"pairs", "translation_m", "rotation_deg"}
    assert set(out["translation_m"]) == {"rmse", "mean", "median", "std", "min", "max"}
    for k in ts:
        assert out["translation_m"][k] == pytest.approx(ts[k], rel=1e-9)
        assert out["rotation_deg"][k] == pytest.approx(rs[k], rel=1e-6)
    assert out["association"] == "tum" and out["scale_protocol"] == "metric"


def test_freiburg1_xyz_evo_mode_equals_evo(capsys, tum_trajectories):
    from evo.core import metrics, sync
    from evo.tools import file_interface

    gt = tum_trajectories / "freiburg1_xyz-groundtruth.txt"
    est = tum_trajectories / "freiburg1_xyz-rgbdslam.txt"
    out = _json(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(est), "--association", "evo", "--json"])
    ref = file_interface.read_tum_trajectory_file(str(gt))
    e = file_interface.read_tum_trajectory_file(str(est))
    ref, e = sync.associate_trajectories(ref, e, max_diff=0.01)
    for key, rel in (("translation_m", metrics.PoseRelation.translation_part),
                     ("rotation_deg", metrics.PoseRelation.rotation_angle_deg)):
        rpe = metrics.RPE(rel, delta=1, delta_unit=metrics.Unit.frames, all_pairs=False)
        rpe.process_data((ref, e))
        stats = rpe.get_all_statistics()
        assert out["pairs"] == len(rpe.error)
        for k in ("rmse", "mean", "median", "std", "min", "max"):
            assert out[key][k] == pytest.approx(stats[k], rel=1e-9), (key, k)


def test_freiburg1_xyz_seconds_delta_and_human_output(capsys, tum_trajectories):
    gt = tum_trajectories / "freiburg1_xyz-groundtruth.txt"
    est = tum_trajectories / "freiburg1_xyz-rgbdslam.txt"
    ref = _reference_module()
    n, ts, _, _ = ref._ref_evaluate(ref._ref_read(gt), ref._ref_read(est), 1.0, "s")
    out = _json(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(est), "--delta", "1",
                         "--delta-unit", "s", "--json"])
    assert out["pairs"] == n and out["translation_m"]["rmse"] == pytest.approx(ts["rmse"], rel=1e-9)
    rc, text, _ = _run(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(est)])
    assert rc == 0 and "pairs" in text and "rmse" in text
    rc, _, err = _run(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(est), "--association", "evo",
                               "--delta-unit", "s"])
    assert rc == 2 and "frames" in err


def _write_kitti(path, poses):
    path.write_text("".join(" ".join(f"{v:.9e}" for v in T[:3].ravel()) + "\n" for T in poses))


def test_kitti_pose_files_with_times(capsys, tmp_path):
    n = 12
    gt = np.array([np.eye(4)] * n)
    gt[:, 0, 3] = np.arange(n) * 1.0
    gt[:, 1, 3] = np.arange(n) % 2 * 0.5  # zig-zag: not collinear, so Sim(3) is defined
    est = gt.copy()
    est[:, :3, 3] *= 1.5
    _write_kitti(tmp_path / "gt.txt", gt)
    _write_kitti(tmp_path / "est.txt", est)
    (tmp_path / "times.txt").write_text("".join(f"{0.1 * k:.6e}\n" for k in range(n)))
    base = ["evaluate", "pose", "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt"),
            "--format", "kitti", "--times", str(tmp_path / "times.txt"), "--json"]
    out = _json(capsys, base)
    steps = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)[: n - 2]
    assert out["pairs"] == n - 2 and out["translation_m"]["mean"] == pytest.approx(0.5 * steps.mean())
    out = _json(capsys, base + ["--scale", "per_pair_gt_norm"])
    assert out["translation_m"]["max"] == pytest.approx(0.0, abs=1e-9) and out["scale_protocol"] == "per_pair_gt_norm"
    out = _json(capsys, base + ["--scale", "sim3", "--association", "evo"])
    assert out["translation_m"]["max"] == pytest.approx(0.0, abs=1e-9) and out["sim3_scale"] == pytest.approx(1 / 1.5)
    (tmp_path / "short_times.txt").write_text("0\n1\n")
    rc, _, err = _run(capsys, base[:-3] + ["--times", str(tmp_path / "short_times.txt")])
    assert rc == 2 and "2 timestamps for 12 poses" in err


def test_kitti_odometry_option(capsys, tmp_path):
    n = 300
    gt = np.array([np.eye(4)] * n)
    gt[:, 2, 3] = np.arange(n) * 1.0
    est = gt.copy()
    est[:, :3, 3] *= 1.02
    _write_kitti(tmp_path / "gt.txt", gt)
    _write_kitti(tmp_path / "est.txt", est)
    out = _json(capsys, ["evaluate", "pose", "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt"),
                         "--format", "kitti", "--kitti-odometry", "--json"])
    lib = P.kitti_odometry_errors(gt, est)
    k = out["kitti_odometry"]
    assert k["segments"] == lib.n_segments > 0
    assert k["translation_pct"] == pytest.approx(lib.translation_pct) and k["translation_pct"] > 2.0
    assert k["rotation_deg_per_100m"] == pytest.approx(0.0, abs=1e-6)


def test_pose_errors_are_clear(capsys, tmp_path):
    (tmp_path / "a.txt").write_text("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n3.0 0 0 0 0 0 0 1\n")
    (tmp_path / "far.txt").write_text("100.0 0 0 0 0 0 0 1\n101.0 0 0 0 0 0 0 1\n102.0 0 0 0 0 0 0 1\n")
    (tmp_path / "bad.txt").write_text("1.0 0 0 0 0 0 1\n")
    rc, _, err = _run(capsys, ["evaluate", "pose", "--gt", str(tmp_path / "a.txt"), "--est", str(tmp_path / "far.txt")])
    assert rc == 2 and "too few overlapping" in err
    rc, _, err = _run(capsys, ["evaluate", "pose", "--gt", str(tmp_path / "a.txt"), "--est", str(tmp_path / "far.txt"),
                               "--association", "evo"])
    assert rc == 2 and "too few overlapping" in err   # refused before evo is asked
    (tmp_path / "offset.txt").write_text("1.5 0 0 0 0 0 0 1\n2.5 0 0 0 0 0 0 1\n3.5 0 0 0 0 0 0 1\n")
    rc, _, err = _run(capsys, ["evaluate", "pose", "--gt", str(tmp_path / "a.txt"), "--est", str(tmp_path / "offset.txt"),
                               "--association", "evo"])
    assert rc == 2 and "evo association failed" in err  # 75 % covered, no stamp within 0.01 s
    rc, _, err = _run(capsys, ["evaluate", "pose", "--gt", str(tmp_path / "a.txt"), "--est", str(tmp_path / "bad.txt")])
    assert rc == 2 and "bad.txt:1" in err
    rc, _, err = _run(capsys, ["evaluate", "pose", "--gt", str(tmp_path / "nope.txt"), "--est", str(tmp_path / "a.txt")])
    assert rc == 2 and "not found" in err


# ---- depth ----------------------------------------------------------------------------------

def _png16(path, depth_m):
    Image.fromarray(np.round(depth_m * 256).astype(np.uint16)).save(path)


def _depth_case(tmp_path, n=3, shape=(30, 40)):
    rng = np.random.default_rng(0)
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    gts, preds = [], []
    for i in range(n):
        gt = rng.uniform(2, 70, shape)
        gt[rng.random(shape) < 0.5] = 0.0
        _png16(tmp_path / "gt" / f"{i:04d}.png", gt)
        gts.append(np.round(gt * 256) / 256)
        preds.append(rng.uniform(0.5, 5.0, shape).astype(np.float32))
    np.save(tmp_path / "pred" / "0000.npy", preds[0])
    np.savez(tmp_path / "pred" / "0001.npz", depth=preds[1])
    _png16(tmp_path / "pred" / "0002.png", preds[2])
    preds[2] = np.round(preds[2].astype(np.float64) * 256) / 256
    return gts, preds


@pytest.mark.parametrize("protocol", ["kitti", "kitti_metric", "none"])
def test_depth_folder_json_equals_library(capsys, tmp_path, protocol):
    gts, preds = _depth_case(tmp_path)
    out = _json(capsys, ["evaluate", "depth", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred"),
                         "--protocol", protocol, "--json"])
    ref = D.evaluate_depth(preds, gts, D.PROTOCOLS[protocol])
    for k in D.METRIC_NAMES:
        assert out[k] == pytest.approx(ref.summary[k], rel=1e-6), k
    assert out["n_images"] == 3 and out["n_valid_pixels"] == ref.n_valid_pixels > 0
    assert out["gt_format"] == "folder" and out["protocol"]["name"] == protocol
    assert out["n_invalid_pred"] == 0


def test_depth_errors_and_invalid_predictions(capsys, tmp_path):
    gts, preds = _depth_case(tmp_path)
    gt_dir, pred_dir = str(tmp_path / "gt"), str(tmp_path / "pred")
    # NaN / negative predictions: counted, excluded, warned; --strict fails
    bad = preds[0].copy()
    bad[:, :5] = np.nan
    bad[:, 5:7] = -1.0
    np.save(tmp_path / "pred" / "0000.npy", bad)
    rc, text, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir, "--protocol", "none", "--json"])
    assert rc == 0 and "warning" in err
    expected = int(((gts[0] > 0)[:, :7]).sum())
    assert json.loads(text)["n_invalid_pred"] == expected
    rc, _, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir, "--protocol", "none", "--strict"])
    assert rc == 2 and "NaN, infinite or non-positive" in err
    # a prediction without ground truth, and a missing prediction
    np.save(tmp_path / "pred" / "9999.npy", preds[0])
    rc, _, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir])
    assert rc == 2 and "9999" in err and "no ground-truth frame" in err
    (tmp_path / "pred" / "9999.npy").unlink()
    (tmp_path / "pred" / "0001.npz").unlink()
    rc, _, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir])
    assert rc == 2 and "0001" in err and "--subset" in err
    out = _json(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir, "--subset", "--json"])
    assert out["n_images"] == 2
    # wrong shape (not HxW) and duplicate frame files
    np.save(tmp_path / "pred" / "0001.npy", np.ones((2, 30, 40)))
    rc, _, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir])
    assert rc == 2 and "HxW" in err
    np.save(tmp_path / "pred" / "0001.npy", preds[1])
    np.save(tmp_path / "pred" / "0002.npy", preds[2])
    rc, _, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir])
    assert rc == 2 and "two files for frame '0002'" in err
    # an 8-bit PNG has no known scale
    (tmp_path / "pred" / "0002.npy").unlink()
    Image.fromarray(np.zeros((30, 40), np.uint8)).save(tmp_path / "pred" / "0002.png")
    rc, _, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir])
    assert rc == 2 and "16-bit" in err


def test_depth_against_kitti_raw_dataset_root(capsys, tmp_path, kitti_raw_tiny):
    from sfmbench.data import load_dataset

    seq = load_dataset("kitti_raw", kitti_raw_tiny)[0]
    rng = np.random.default_rng(1)
    gts, preds = [], []
    for frame in seq.frames:
        gt = np.asarray(frame.depth, dtype=np.float32)
        pred = (np.where(gt > 0, gt, 10.0) * 0.2 * np.exp(rng.normal(0, 0.1, gt.shape))).astype(np.float32)
        np.save(tmp_path / f"{frame.name}.npy", pred[::2, ::2])  # half resolution: resized by the protocol
        gts.append(gt)
        preds.append(pred[::2, ::2])
    out = _json(capsys, ["evaluate", "depth", "--gt", str(kitti_raw_tiny), "--pred", str(tmp_path), "--json"])
    ref = D.evaluate_depth(preds, gts, D.KITTI_PROTOCOL)
    assert out["gt_format"] == "kitti_raw" and out["n_images"] == len(seq.frames) == 7
    assert out["n_valid_pixels"] == ref.n_valid_pixels
    for k in D.METRIC_NAMES:
        assert out[k] == pytest.approx(ref.summary[k], rel=1e-9), k


# ---- masks ----------------------------------------------------------------------------------

def _moseg_sequence(root: Path, h=6, w=8, name="toy"):
    seq = root / name
    (seq / "GroundTruth").mkdir(parents=True)
    for k in range(3):
        Image.fromarray(np.full((h, w, 3), 40 * k, np.uint8)).save(seq / f"{name}_{k + 1:02d}.png")
    gt0 = np.zeros((h, w), np.uint8)
    gt0[:3, :4] = 255  # region 1
    gt2 = np.zeros((h, w), np.uint8)
    gt2[3:, 4:] = 255
    Image.fromarray(gt0).save(seq / "GroundTruth" / f"{name}_01_gt.pgm")
    Image.fromarray(gt2).save(seq / "GroundTruth" / f"{name}_03_gt.pgm")
    (seq / "GroundTruth" / f"{name}Def.dat").write_text(
        "Ground truth definition file; do not change!\n\nTotal number of regions:\n2\n"
        "Scale of region 0:\n0\nScale of region 1:\n255\n\nConfusion penality matrix\n0 1\n1 0\n\n"
        "Total number of frames in this shot:\n3\nTotal number of labeled frames for this shot:\n2\n"
        f"Frame number:\n0\nFile name:\n{name}_01_gt.pgm\nInput file name:\n{name}_01.png\n"
        f"Frame number:\n2\nFile name:\n{name}_03_gt.pgm\nInput file name:\n{name}_03.png\n")
    return seq, gt0 > 0, gt2 > 0


def test_masks_npy_and_png_predictions(capsys, tmp_path):
    seq, obj0, obj2 = _moseg_sequence(tmp_path)
    pred = tmp_path / "pred"
    pred.mkdir()
    m0 = np.zeros((2,) + obj0.shape)
    m0[0] = obj0  # exact -> IoU 1
    m0[1, :, :2] = 0.9
    np.save(pred / "toy_01.npy", m0)
    half = np.zeros(obj2.shape, np.uint8)
    half[3:, 4:6] = 255  # half of the object: IoU 6/12 = 0.5
    Image.fromarray(half).save(pred / "toy_03_0.png")
    Image.fromarray(np.zeros(obj2.shape, np.uint8)).save(pred / "toy_03_1.png")
    out = _json(capsys, ["evaluate", "masks", "--gt", str(seq), "--pred", str(pred), "--json"])
    # frame 3: proposals half (6/12), empty (0), complements: ~half (|obj & ~half| = 6 / union 42) and full (12/48)
    assert out["n_objects"] == 2 and out["n_frames"] == 2 and out["n_proposals"] == 4
    assert out["mean_iou"] == pytest.approx((1.0 + 0.5) / 2)
    rc, text, _ = _run(capsys, ["evaluate", "masks", "--gt", str(seq), "--pred", str(pred)])
    assert rc == 0 and "0.7500" in text
    (pred / "toy_01.npy").unlink()
    rc, _, err = _run(capsys, ["evaluate", "masks", "--gt", str(seq), "--pred", str(pred)])
    assert rc == 2 and "toy_01" in err
    np.save(pred / "toy_01.npy", np.zeros((2, 5, 8)))
    rc, _, err = _run(capsys, ["evaluate", "masks", "--gt", str(seq), "--pred", str(pred)])
    assert rc == 2 and "the frame is 8x6" in err


def test_masks_root_with_several_sequences(capsys, tmp_path):
    root = tmp_path / "moseg"
    _, a0, a2 = _moseg_sequence(root, name="alpha")
    _, b0, b2 = _moseg_sequence(root, name="beta")
    for name, o0, o2, good in (("alpha", a0, a2, True), ("beta", b0, b2, False)):
        sub = tmp_path / "pred" / name
        sub.mkdir(parents=True)
        for frame, obj in ((f"{name}_01", o0), (f"{name}_03", o2)):
            np.save(sub / f"{frame}.npy", (obj if good else np.zeros_like(obj)).astype(float)[None])
    out = _json(capsys, ["evaluate", "masks", "--gt", str(root), "--pred", str(tmp_path / "pred"), "--json"])
    assert out["per_sequence"]["alpha"]["mean_iou"] == 1.0
    assert out["per_sequence"]["beta"]["mean_iou"] == pytest.approx(12 / 48)  # empty mask: full complement
    assert out["mean_iou"] == pytest.approx((1.0 + 12 / 48) / 2) and out["n_objects"] == 4


def test_d1_of_depth_files_pools_and_refuses_a_resized_prediction(tmp_path):
    from sfmbench.evaluate.depth_files import d1_of_files

    fb = 50.0
    disp = np.array([[10.0, 10.0, 0.0]], np.float32)             # 2 ground-truth pixels
    np.save(tmp_path / "a.npy", np.array([[fb / 10.0, fb / 20.0, 0.0]], np.float32))   # 1 bad (10 px off)
    np.save(tmp_path / "b.npy", np.array([[fb / 10.0, 0.0, 7.0]], np.float32))   # hole: min(10, 7.1 px), 2.9 px off: good
    np.save(tmp_path / "c.npy", np.ones((2, 3), np.float32))
    gts = {"a": lambda: (disp, fb), "b": lambda: (disp, fb), "none": lambda: (None, fb), "c": lambda: (disp, fb)}
    files = {k: tmp_path / f"{k}.npy" for k in ("a", "b", "c")}
    out = d1_of_files(gts, files, ["a", "b", "none"])
    assert (out["d1_bad_px"], out["d1_gt_px"], out["d1_images"]) == (1, 4, 2)
    assert out["d1_all"] == pytest.approx(25.0) and out["d1_density"] == pytest.approx(3 / 4)
    assert "is not the ground truth's 3x1" in d1_of_files(gts, files, ["a", "c"])["d1_skipped"]


def test_pose_stamp_repair_and_partial_coverage_are_opt_in_and_reported(capsys, tmp_path, tum_trajectories):
    gt = tum_trajectories / "freiburg1_xyz-groundtruth.txt"
    lines = (tum_trajectories / "freiburg1_xyz-rgbdslam.txt").read_text().splitlines()
    est = tmp_path / "est.txt"
    est.write_text("\n".join([*lines, lines[100]]) + "\n")          # a stamp written twice: the last line
    rc, _, err = _run(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(est)])
    assert rc == 2 and f"{est}:{len(lines) + 1}: timestamp" in err and "repeats line 101" in err
    assert "--as-evaluate-rpe sorts them" in err and "Traceback" not in err
    out = _json(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(est), "--as-evaluate-rpe", "--json"])
    assert out["stamps"] == "as_evaluate_rpe"
    said = "read as evaluate_rpe.py does (stamps sorted, a repeated stamp keeps its last line)"
    assert out["notes"] == [f"{gt} {said}: 0 repeated-stamp line(s) dropped, 0 line(s) out of order",
                            f"{est} {said}: 1 repeated-stamp line(s) dropped, 1 line(s) out of order"]
    ref = _reference_module()
    n, ts, _, _ = ref._ref_evaluate(ref._ref_read(gt), ref._ref_read(est))
    assert out["pairs"] == n and out["translation_m"]["rmse"] == pytest.approx(ts["rmse"], rel=1e-9)
    third = tmp_path / "third.txt"
    third.write_text("\n".join(lines[: len(lines) // 3]) + "\n")
    g_stamps = [float(ln.split()[0]) for ln in gt.read_text().splitlines() if ln[0] != "#"]
    e_stamps = [float(ln.split()[0]) for ln in lines[: len(lines) // 3] if ln[0] != "#"]
    pct = f"{100 * (e_stamps[-1] - e_stamps[0]) / (g_stamps[-1] - g_stamps[0]):.1f} %"   # inside the GT's span
    rc, _, err = _run(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(third)])
    assert rc == 2 and f"the estimate covers {pct} of the ground truth's time span" in err
    rc, text, err = _run(capsys, ["evaluate", "pose", "--gt", str(gt), "--est", str(third), "--allow-partial"])
    assert rc == 0 and f"covers {pct} of the ground truth's time span (partial)" in text
    assert "partial: the estimate" in text and "--allow-partial" in err


def test_depth_prediction_shapes_must_have_an_integer_factor(capsys, tmp_path):
    gts, preds = _depth_case(tmp_path)
    gt_dir, pred_dir = str(tmp_path / "gt"), str(tmp_path / "pred")
    np.save(tmp_path / "pred" / "0000.npy", preds[0].T.copy())                       # transposed: 40x30
    rc, _, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir])
    assert rc == 2 and "Traceback" not in err
    assert f"{tmp_path / 'pred' / '0000.npy'}: prediction is 40x30 (HxW) (a transposed map), the ground truth of " \
           "0000 is 30x40" in err
    out = _json(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir, "--any-size", "--json"])
    assert out["resized_any_size"] == ["0000"]
    rc, _, err = _run(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir, "--any-size"])
    assert rc == 0 and "sfmbench: note: --any-size: 1 prediction(s)" in err
    np.save(tmp_path / "pred" / "0000.npy", preds[0][::2, ::2].copy())               # half size: resized, scored
    half = _json(capsys, ["evaluate", "depth", "--gt", gt_dir, "--pred", pred_dir, "--protocol", "none", "--json"])
    ref = D.evaluate_depth([preds[0][::2, ::2], *preds[1:]], gts, D.NO_PROTOCOL)
    assert half["si_log"] == pytest.approx(ref.summary["si_log"], rel=1e-6) and "resized_any_size" not in half


# ---- flow -----------------------------------------------------------------------------------

def _flow_tree(root: Path, gts, occ, noc, objs, names):
    """A KITTI flow training folder: flow_occ / flow_noc (16-bit flow PNGs), obj_map (8-bit)."""
    from sfmbench.io.flow_files import write_flow

    for sub in ("flow_occ", "flow_noc", "obj_map"):
        (root / "training" / sub).mkdir(parents=True, exist_ok=True)
    for g, vo, vn, obj, name in zip(gts, occ, noc, objs, names):
        write_flow(root / "training" / "flow_occ" / f"{name}.png", g, vo)
        write_flow(root / "training" / "flow_noc" / f"{name}.png", g, vn & vo)
        Image.fromarray(obj.astype(np.uint8)).save(root / "training" / "obj_map" / f"{name}.png")


def test_flow_hand_computed_regions_and_devkit_fill(capsys, tmp_path):
    """Two 1x4 images; every number below is worked out by hand.

    A: gt (10, 0) at px 0..2 (px 3 no ground truth), noc = px 0, 1, px 1 an object;
       pred (10, 0), (14, 0), (11, 0): EPE 0, 4 (> 3 px and > 5 % of 10: an outlier), 1.
    B: gt (0, 0) everywhere, all noc, background; pred (0, 2), missing, (0, 1), (0, 2): the hole
       takes the smaller neighbour per component, (0, 1): EPE 2, 1, 1, 2 (no outlier).
    """
    from sfmbench.io.flow_files import write_flow

    gt_a = np.zeros((1, 4, 2), np.float32)
    gt_a[0, :3, 0] = 10.0
    gt_b = np.zeros((1, 4, 2), np.float32)
    occ = [np.array([[1, 1, 1, 0]], bool), np.ones((1, 4), bool)]
    noc = [np.array([[1, 1, 0, 0]], bool), np.ones((1, 4), bool)]
    objs = [np.array([[0, 3, 0, 0]]), np.zeros((1, 4))]
    _flow_tree(tmp_path / "kitti", [gt_a, gt_b], occ, noc, objs, ["000000_10", "000001_10"])
    pred = tmp_path / "pred"
    pred_a = np.array([[[10, 0], [14, 0], [11, 0], [99, 99]]], np.float32)
    pred_b = np.array([[[0, 2], [np.nan, np.nan], [0, 1], [0, 2]]], np.float32)
    write_flow(pred / "000000_10.flo", pred_a)
    write_flow(pred / "000001_10.npy", pred_b)
    out = _json(capsys, ["evaluate", "flow", "--gt", str(tmp_path / "kitti"), "--pred", str(pred), "--json"])
    expected = {  # region: (EPE mean of per-image means, Fl % pooled, pixels, images)
        "all": ((5 / 3 + 1.5) / 2, 100 / 7, 7, 2), "bg": ((0.5 + 1.5) / 2, 0.0, 6, 2), "fg": (4.0, 100.0, 1, 1),
        "noc": ((2.0 + 1.5) / 2, 100 / 6, 6, 2), "noc_bg": ((0.0 + 1.5) / 2, 0.0, 5, 2),
        "noc_fg": (4.0, 100.0, 1, 1), "occ": (1.0, 0.0, 1, 1)}
    for region, (epe, fl, pixels, images) in expected.items():
        r = out[region]
        assert (r["epe"], r["fl"], r["n_valid"], r["n_images"]) == (pytest.approx(epe), pytest.approx(fl),
                                                                   pixels, images), region
    assert out["n_images"] == 2 and out["layout"] == "kitti" and out["gt"] == str(tmp_path / "kitti" / "training")
    assert out["n_gt_pixels"] == 7 and out["n_predicted_pixels"] == 6 and out["density"] == pytest.approx(6 / 7)
    assert out["filled_images"] == ["000001_10"] and out["ignored_predictions"] == []
    rc, text, _ = _run(capsys, ["evaluate", "flow", "--gt", str(tmp_path / "kitti" / "training"), "--pred", str(pred)])
    assert rc == 0 and "density 85.71 % of 7 ground-truth pixels (1 images with missing pixels" in text
    row = next(line for line in text.splitlines() if line.strip().startswith("all"))
    assert row.split()[-4:] == [f"{19 / 12:.4f}", f"{100 / 7:.4f}", "7", "2"]
    assert [line.split()[0] for line in text.splitlines()[2:9]] == ["all", "bg", "fg", "noc", "noc_bg", "noc_fg", "occ"]


def _random_flow_case(tmp_path: Path, n=3, h=12, w=16):
    rng = np.random.default_rng(7)
    names = [f"{i:06d}_10" for i in range(n)]
    gts = [np.round(rng.uniform(-30, 30, (h, w, 2)) * 64).astype(np.float32) / 64 for _ in names]
    occ = [rng.random((h, w)) < 0.8 for _ in names]
    noc = [o & (rng.random((h, w)) < 0.7) for o in occ]
    objs = [np.where(rng.random((h, w)) < 0.3, rng.integers(1, 4, (h, w)), 0) for _ in names]
    _flow_tree(tmp_path / "kitti", gts, occ, noc, objs, names)
    preds = [g + rng.normal(0, 4, g.shape).astype(np.float32) for g in gts]
    preds[0] = np.round(preds[0] * 64) / 64                     # a PNG holds 1/64 px steps
    valid = [np.ones((h, w), bool) for _ in names]
    if n >= 3:
        valid[1][3, 5:9] = valid[1][0, :4] = False              # .flo unknown pixels
        valid[2][:, 0] = False                                  # .npy NaN
    return names, gts, occ, noc, objs, preds, valid


def test_flow_json_equals_the_metric_on_each_format(capsys, tmp_path):
    from sfmbench.io.flow_files import write_flow
    from sfmbench.metrics import flow as F

    names, gts, occ, noc, objs, preds, valid = _random_flow_case(tmp_path)
    pred = tmp_path / "sub" / "flow"                            # a KITTI submission's layout
    for name, p, v, suffix in zip(names, preds, valid, (".png", ".flo", ".npy")):
        write_flow(pred / f"{name}{suffix}", p, v)
    write_flow(pred / "000009_10.npy", preds[0])                # no ground truth: ignored with a note
    filled = [F.fill_missing(p, v) for p, v in zip(preds, valid)]
    ref = F.evaluate_flow(filled, gts, occ, noc, objs, names=names)
    for workers in ("1", "3"):
        out = _json(capsys, ["evaluate", "flow", "--gt", str(tmp_path / "kitti"), "--pred", str(tmp_path / "sub"),
                             "--workers", workers, "--json"])
        assert out["pred"] == str(pred) and out["ignored_predictions"] == ["000009_10"]
        for region in F.REGIONS:
            assert out[region]["epe"] == pytest.approx(ref.epe(region), rel=1e-6), region
            assert out[region]["fl"] == pytest.approx(ref.fl(region), rel=1e-12), region
            assert out[region]["n_valid"] == ref.pooled(region).n_valid
        n_gt = sum(int(o.sum()) for o in occ)
        assert out["n_gt_pixels"] == n_gt
        assert out["n_predicted_pixels"] == sum(int((o & v).sum()) for o, v in zip(occ, valid))
        assert out["filled_images"] == names[1:]
    rc, _, err = _run(capsys, ["evaluate", "flow", "--gt", str(tmp_path / "kitti"), "--pred", str(tmp_path / "sub")])
    assert rc == 0 and "1 prediction file(s) without ground truth ignored: 000009_10" in err
    # a flat folder of flow PNGs: only the 'all' region
    out = _json(capsys, ["evaluate", "flow", "--gt", str(tmp_path / "kitti" / "training" / "flow_occ"),
                         "--pred", str(pred), "--json"])
    assert out["layout"] == "folder" and "noc" not in out and "bg" not in out
    assert out["all"]["epe"] == pytest.approx(ref.epe("all"), rel=1e-6)


def test_flow_errors_are_clear(capsys, tmp_path):
    from sfmbench.io.flow_files import write_flow

    names, gts, occ, noc, objs, preds, valid = _random_flow_case(tmp_path)
    gt, pred = str(tmp_path / "kitti"), tmp_path / "pred"
    for name, p in zip(names, preds):
        write_flow(pred / f"{name}.npy", p)
    (pred / "000001_10.npy").unlink()
    rc, _, err = _run(capsys, ["evaluate", "flow", "--gt", gt, "--pred", str(pred)])
    assert rc == 2 and "no prediction for 1 of the 3 ground-truth images: 000001_10" in err
    write_flow(pred / "000001_10.flo", preds[1][:, :-2])                    # 14 wide instead of 16
    rc, _, err = _run(capsys, ["evaluate", "flow", "--gt", gt, "--pred", str(pred)])
    assert rc == 2 and "000001_10.flo is 14x12 (WxH) but the ground truth" in err
    assert "flow_occ/000001_10.png is 16x12" in err and "Traceback" not in err
    write_flow(pred / "000001_10.npy", preds[1])
    rc, _, err = _run(capsys, ["evaluate", "flow", "--gt", gt, "--pred", str(pred)])
    assert rc == 2 and "two prediction files for '000001_10'" in err
    (pred / "000001_10.flo").unlink()
    (pred / "000002_10.npy").write_bytes(b"garbage")
    rc, _, err = _run(capsys, ["evaluate", "flow", "--gt", gt, "--pred", str(pred)])
    assert rc == 2 and "000002_10.npy: cannot read the .npy file" in err
    write_flow(pred / "000002_10.npy", preds[2])
    (tmp_path / "kitti" / "training" / "obj_map" / "000002_10.png").unlink()
    rc, _, err = _run(capsys, ["evaluate", "flow", "--gt", gt, "--pred", str(pred)])
    assert rc == 2 and "obj_map: no file for 1 of the 3 images of flow_occ/: 000002_10.png" in err
    (tmp_path / "empty").mkdir()
    rc, _, err = _run(capsys, ["evaluate", "flow", "--gt", str(tmp_path / "empty"), "--pred", str(pred)])
    assert rc == 2 and "no ground-truth flow" in err


def test_flow_crop_to_the_ground_truth_box_changes_no_bit(tmp_path):
    """score_image scores only the ground truth's bounding box: the counts and EPE sums must equal
    the metric's on the whole image exactly, the density and hole fill use the whole image."""
    from sfmbench.evaluate.flow_folders import FlowGroundTruth, score_image
    from sfmbench.io.flow_files import read_flow, write_flow
    from sfmbench.metrics import flow as F

    names, gts, occ, noc, objs, preds, valid = _random_flow_case(tmp_path, n=1, h=20, w=24)
    occ[0][:7] = False
    occ[0][:, :3] = occ[0][:, 21:] = False               # the box: rows 7.., columns 3..20
    _flow_tree(tmp_path / "kitti", gts, occ, noc, objs, names)
    holes = valid[0].copy()
    holes[:9, :] = False                                  # whole rows without prediction above the box
    write_flow(tmp_path / "p.flo", preds[0], holes)
    base = tmp_path / "kitti" / "training"
    got = score_image(FlowGroundTruth(names[0], base / "flow_occ" / f"{names[0]}.png",
                                      base / "flow_noc" / f"{names[0]}.png", base / "obj_map" / f"{names[0]}.png"),
                      tmp_path / "p.flo")
    pred, pred_valid = read_flow(tmp_path / "p.flo")
    ref = F.flow_image_errors(F.fill_missing(pred, pred_valid), gts[0], occ[0], noc[0], objs[0])
    assert got.regions == ref
    assert got.n_gt_pixels == int(occ[0].sum()) and got.n_predicted_pixels == int((occ[0] & holes).sum())
