"""`sfmbench run` on the real samples and on partial downloads: a suite needs only the data of
the rows it runs, `--datasets` restricts its test datasets, `--data-option` reaches the loaders,
and the tables and manifests say what was skipped, given or missing."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sfmbench.cli.main import main
from sfmbench.data.kitti_odometry import read_poses


def _real_depth_root(tmp_path: Path, kitti_raw_tiny: Path, kitti_stereo_2015_sample: Path, *,
                     partial_raw: bool = False) -> Path:
    """A --data-root with the real KITTI raw drive (split file: the sample's pair list) and the
    real KITTI 2015 frame; ``partial_raw`` leaves out oxts/ and timestamps (a partial download)."""
    root = tmp_path / "data"
    raw = root / "kitti_raw"
    ignore = shutil.ignore_patterns("oxts", "timestamps.txt") if partial_raw else None
    shutil.copytree(kitti_raw_tiny / "2011_09_26", raw / "2011_09_26", ignore=ignore)
    (raw / "splits").mkdir()
    shutil.copy(kitti_raw_tiny / "kitti_tiny.txt", raw / "splits" / "train.txt")
    (root / "kitti_stereo_2015").symlink_to(kitti_stereo_2015_sample, target_is_directory=True)
    return root


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    rc = main(["run", "--no-progress", "--no-figures", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.slow
@pytest.mark.parametrize("partial_raw", [False, True])
def test_kitti_depth_on_the_real_2015_frame_alone(tmp_path, capsys, kitti_raw_tiny, kitti_stereo_2015_sample,
                                                  partial_raw):
    root = _real_depth_root(tmp_path, kitti_raw_tiny, kitti_stereo_2015_sample, partial_raw=partial_raw)
    out = tmp_path / "out"
    base = ["--suite", "kitti_depth", "--data-root", str(root), "--models", "const_depth,layout_prior,opencv_sgbm",
            "--out", str(out)]
    rc, _, err = _run(base, capsys)
    assert rc == 2 and "no kitti_stereo_2012 dataset there" in err  # a missing test dataset stays an error
    base.extend(["--datasets", "kitti_stereo_2015"])
    rc, _, err = _run(base, capsys)
    assert rc == 2 and "data_scene_flow_calib.zip" in err  # a real 2015 folder without calibration: refused
    rc, _, err = _run([*base, "--data-option", "kitti_stereo_2015.calibration=monodepth"], capsys)
    assert rc == 0, err
    table = (out / "kitti_depth" / "table.md").read_text()
    assert "Real data: KITTI raw (--data-root), KITTI 2015 (--data-root)." in table
    assert "calibration: monodepth's width-to-focal table (fx 721.5377 px for width 1242), baseline 0.54 m" in table
    assert "**Datasets not run**, so their columns are absent: KITTI 2012 (not run: --datasets kitti_stereo_2015)" in table
    assert "KITTI 2012 SI log RMSE" not in table
    head = next(ln for ln in table.splitlines() if ln.startswith("| method |")).split(" | ")
    rows = {ln.split(" | ")[0][2:]: ln.split(" | ") for ln in table.splitlines()
            if ln.startswith(("| const_depth", "| layout_prior", "| opencv_sgbm"))}
    si, d1 = head.index("KITTI 2015 SI log RMSE"), head.index("KITTI 2015 D1-all (%)")
    for cells in rows.values():
        assert cells[-1].strip() == "ok |"
    # the classical stereo row through the loader's monodepth calibration: the bounds of
    # tests/baselines/test_opencv_sgbm.py on the same frame read directly
    assert 0.075 <= float(rows["opencv_sgbm"][si]) <= 0.10 and 2.7 <= float(rows["opencv_sgbm"][d1]) <= 3.3
    assert float(rows["layout_prior"][d1]) > 30 and float(rows["layout_prior"][si]) > float(rows["opencv_sgbm"][si])
    if partial_raw:
        assert "KITTI raw (kitti_raw): no camera poses (oxts/data or its calibration files absent)" in table
        assert "no frame timestamps (image_02/timestamps.txt absent)" in table
    # a rerun, every fit and prediction cached (no training data loaded for a fit), writes the same
    # table: the training data's notes included
    rc, _, err = _run([*base, "--data-option", "kitti_stereo_2015.calibration=monodepth"], capsys)
    assert rc == 0, err
    assert (out / "kitti_depth" / "table.md").read_text() == table
    manifest = json.loads((out / "kitti_depth" / "manifest.json").read_text())
    assert manifest["data"]["kitti_stereo_2015"]["options"] == {"calibration": "monodepth"}
    assert manifest["datasets_not_run"] == {"kitti_stereo_2012": "not run: --datasets kitti_stereo_2015"}
    assert "kitti_stereo_2012" not in manifest["data"]


def test_a_pose_only_user_runs_kitti_odometry_without_kitti_raw(tmp_path, capsys, synth_cache, monkeypatch):
    """Only KITTI odometry, grey archive only, plus a test sequence without poses: the rows
    that do not learn run; a learning row fails naming the training data; camera 0 is taken and
    said; the test sequence is written for the KITTI server and not scored."""
    monkeypatch.setenv("SFMBENCH_CACHE", str(synth_cache))
    assert main(["data", "synth", "--out", str(tmp_path / "data"), "--preset", "tiny",
                 "--formats", "kitti_odometry"]) == 0
    capsys.readouterr()
    odo = tmp_path / "data" / "kitti_odometry"
    for seq in (odo / "sequences").iterdir():
        shutil.rmtree(seq / "image_2")
    first = sorted((odo / "sequences").iterdir())[0]
    shutil.copytree(first, odo / "sequences" / "11")
    out = tmp_path / "out"
    rc, _, err = _run(["--suite", "kitti_odometry", "--data-root", str(tmp_path / "data"), "--profile", "smoke",
                       "--models", "opencv_vo,identity_pose,sfmnet_seq_nomasks:seq_nomasks", "--out", str(out)], capsys)
    assert rc == 3, err   # the tables are written, a row failed
    suite_dir = out / "kitti_odometry"
    table = (suite_dir / "table.md").read_text()
    assert "camera 0 (image_0; no image_2 frames)" in table
    assert "not scored, trajectories written for the KITTI server (sequence 11)" in table
    assert f"| {first.name} RPE trans. (m) |" in table and "| 11 RPE" not in table
    lines = {ln.split(" | ")[0][2:]: ln for ln in table.splitlines() if ln.startswith("| ")}
    assert lines["identity_pose"].rstrip().endswith("| ok |")
    assert lines["sfmnet_seq_nomasks:seq_nomasks"].rstrip().endswith("| failed [2] |")   # [1]: the row's note
    assert "\n2. DatasetError: the training data of the rows that learn (KITTI raw)" in table
    for name in (first.name, "11"):
        path = suite_dir / "kitti_results" / "identity_pose" / f"{name}.txt"
        poses = read_poses(path)
        n_frames = len(list((odo / "sequences" / name / "image_0").glob("*.png")))
        assert poses.shape == (n_frames, 4, 4)
        np.testing.assert_allclose(poses, np.tile(np.eye(4), (n_frames, 1, 1)), atol=1e-12)  # no motion
    vo = read_poses(suite_dir / "kitti_results" / "opencv_vo" / "11.txt")
    np.testing.assert_allclose(vo[0], np.eye(4), atol=1e-12)
    assert np.linalg.norm(vo[-1][:3, 3]) > 0


def test_kitti_results_are_camera_0_poses(tmp_path):
    """A camera-2 estimate becomes camera-0 poses: inv(T) C_i T with T = cam2_from_cam0."""
    from sfmbench.runner.exports import kitti_results_poses
    from sfmbench.geometry.transforms import axis_angle_to_rotmat, make_se3, se3_inverse
    from sfmbench.types import Frame, Intrinsics, Prediction, Sequence

    T = make_se3(np.eye(3), np.array([0.06, 0.001, -0.002]))
    world_from_cam0 = [make_se3(axis_angle_to_rotmat(np.array([0.0, 0.05 * i, 0.0])), np.array([0.1 * i, 0, i]))
                       for i in range(4)]
    world_from_cam2 = [P @ se3_inverse(T) for P in world_from_cam0]
    img = np.zeros((2, 2, 3), np.uint8)
    seq = Sequence("00", Intrinsics(1, 1, 0.5, 0.5, 2, 2), [Frame(img, f"{i}") for i in range(4)],
                   dataset="kitti_odometry", meta={"cam_from_cam0": T})
    preds = [Prediction(cam1_from_cam0=se3_inverse(world_from_cam2[i + 1]) @ world_from_cam2[i]) for i in range(3)]
    preds.append(Prediction())
    np.testing.assert_allclose(np.stack(kitti_results_poses(seq, preds)), np.stack(world_from_cam0), atol=1e-12)
    assert kitti_results_poses(seq, [*preds[:1], Prediction(), *preds[2:]]) is None


def test_data_option_and_datasets_are_checked_before_anything_runs(tmp_path, capsys):
    rc, _, err = _run(["--suite", "kitti_depth", "--datasets", "kitti_2015", "--out", str(tmp_path)], capsys)
    assert rc == 2 and "--datasets kitti_2015: no suite of kitti_depth tests it" in err
    rc, _, err = _run(["--suite", "kitti_depth", "--data-option", "kitti_odometry.camera=0", "--out", str(tmp_path)],
                      capsys)
    assert rc == 2 and "--data-option kitti_odometry: not a dataset of kitti_depth" in err
    rc, _, err = _run(["--suite", "kitti_odometry", "--data-option", "kitti_odometry.cam=0", "--out", str(tmp_path)],
                      capsys)
    assert rc == 2 and "no loader option 'cam'; did you mean camera?" in err
    rc, _, err = _run(["--suite", "kitti_odometry", "--data-option", "camera=0", "--out", str(tmp_path)], capsys)
    assert rc == 2 and "expected FORMAT.KEY=VALUE" in err
    assert not (tmp_path / "kitti_depth").exists() and not (tmp_path / "kitti_odometry").exists()


def test_calibration_environment_variable_and_option_precedence():
    from sfmbench.runner.data import effective_options
    from sfmbench.suites import DataRef

    ref = DataRef("kitti_stereo_2015", "KITTI 2015")
    env = {"SFMBENCH_KITTI_2015_CALIB": "/calib/calib_cam_to_cam.txt"}
    assert effective_options(ref, None, {}) == {}
    assert effective_options(ref, None, env) == {"calibration": "/calib/calib_cam_to_cam.txt"}
    assert effective_options(ref, {"calibration": "monodepth"}, env) == {"calibration": "monodepth"}


@pytest.mark.slow
def test_kitti_flow_on_the_real_2015_frame_names_what_it_lacks(tmp_path, capsys, kitti_raw_tiny,
                                                                kitti_stereo_2015_sample):
    """The real sample has frame 000046_10 without its _11 partner and without flow files: each
    row fails on that frame with the reason and the file (nothing is scored as if it were there)."""
    root = _real_depth_root(tmp_path, kitti_raw_tiny, kitti_stereo_2015_sample)
    out = tmp_path / "out"
    base = ["--suite", "kitti_flow", "--data-root", str(root), "--models", "zero_flow,opencv_flow", "--out", str(out),
            "--data-option", "kitti_stereo_2015.calibration=monodepth"]
    rc, _, err = _run(base, capsys)
    assert rc == 3, err
    table = (out / "kitti_flow" / "table.md").read_text()
    assert "Real data: KITTI 2015 (--data-root)." in table
    assert "no next frame to pair with" in table and "000046_10.png" in table
    # with a _11 frame (the _10 image copied) the pair exists, and the missing ground truth is named
    copy = tmp_path / "kitti_2015_with_11"
    shutil.copytree(kitti_stereo_2015_sample, copy)
    for cam in ("image_2", "image_3"):
        shutil.copy(copy / "training" / cam / "000046_10.png", copy / "training" / cam / "000046_11.png")
    (root / "kitti_stereo_2015").unlink()
    (root / "kitti_stereo_2015").symlink_to(copy, target_is_directory=True)
    rc, _, err = _run([*base, "--out", str(tmp_path / "out2")], capsys)
    assert rc == 3, err
    table = (tmp_path / "out2" / "kitti_flow" / "table.md").read_text()
    assert "no ground-truth flow for this frame (KITTI: flow_occ/000046_10.png)" in table
    assert "| zero_flow |" in table and "failed" in table
