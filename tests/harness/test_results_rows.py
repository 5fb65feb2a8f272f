"""Rows from files (`sfmbench run --results NAME=DIR[:SCALE]`), `--sequences`, and the paper's
Table 2 beside ours: the real RGB-D SLAM estimate on the real freiburg1_xyz sample, an earlier
run's exports read back as rows, and the errors a wrong folder gives."""
from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from sfmbench.cli.main import main
from sfmbench.data import load_dataset
from sfmbench.data.tum_format import read_tum_trajectory
from sfmbench.errors import InputError
from sfmbench.evaluate.results_rows import parse_results_arg, results_spec
from sfmbench.metrics import pose as P
from sfmbench.report import build_table
from sfmbench.report import records as R
from sfmbench.report.records import Record, read_results_csv
from sfmbench.suites import SUITES, ScaleProtocol
from sfmbench.suites.presets import TABLE2_BASELINE, TABLE2_SFMNET
from sfmbench.types import Supervision


def _run(args: list[str], capsys) -> tuple[int, str]:
    rc = main(["run", "--no-progress", "--no-figures", *args])
    return rc, capsys.readouterr().err


def _table_rows(path: Path) -> dict[str, list[str]]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return {"__header__": rows[0], **{r[0]: r for r in rows[1:]}}


def _values(records: list[Record], variant_of: dict[tuple[str, str], str]) -> dict:
    """(row, dataset, sequence, frame, metric) -> value of the numeric records of some rows."""
    return {(variant_of[(r.method, r.variant)], r.dataset, r.sequence, r.frame, r.metric): r.value
            for r in records if not r.is_meta and (r.method, r.variant) in variant_of}


# --- the paper's Table 2, as printed ---------------------------------------------------------

def _pose_records(rows: dict[tuple[str, str], str | None], rooms: list[str]) -> list[Record]:
    out = []
    for (model, variant), paper_key in rows.items():
        out.append(Record("tum_pose", "", model, variant, "", "", R.STATUS, "ok"))
        out.append(Record("tum_pose", "", model, variant, "", "", R.SCALE, "metric"))
        if paper_key:
            out.append(Record("tum_pose", "", model, variant, "", "", R.PAPER_KEY, paper_key))
        for room in rooms:
            seq = f"rgbd_dataset_freiburg1_{room}"
            out.append(Record("tum_pose", "tum_rgbd", model, variant, seq, "", "rpe_trans_m_rmse", 0.5))
            out.append(Record("tum_pose", "tum_rgbd", model, variant, seq, "", "rpe_rot_deg_rmse", 5.0))
    return out


def test_tum_pose_table_prints_the_papers_ten_numbers_of_each_column_pair_as_printed():
    rooms = [room for room, _, _ in TABLE2_SFMNET]
    table = build_table("tum_pose", _pose_records({("sfmnet_seq_masks", "depth_supervised"): None,
                                                   ("identity_pose", ""): None}, rooms))
    sfm = next(r for r in table.rows if r[0] == "sfmnet_seq_masks:depth_supervised")
    base = next(r for r in table.rows if r[0] == "paper: tum_baseline")
    other = next(r for r in table.rows if r[0] == "identity_pose")
    for room, trans, rot in TABLE2_SFMNET:
        j = table.columns.index(f"rgbd_dataset_freiburg1_{room} trans. (m) (paper)")
        assert (sfm[j], sfm[j + 2]) == (f"{trans:g}", f"{rot:g}") and other[j] == "–"
    for room, trans, rot in TABLE2_BASELINE:
        j = table.columns.index(f"rgbd_dataset_freiburg1_{room} trans. (m) (paper)")
        assert (base[j], base[j + 2]) == (f"{trans:g}", f"{rot:g}")
        assert base[j - 1] == "–"   # no number of ours for the baseline trajectories yet
    j = table.columns.index("rgbd_dataset_freiburg1_teddy trans. (m) (paper)")
    assert (sfm[j], base[j + 2]) == ("0.0123", "1.14")  # the paper's digits, not ours
    assert base[-1] == "in the paper only" and base[1] == "–"   # no supervision: the row's note says what it is
    assert "Sturm et al. 2012" in table.notes[table.rows.index(base)]["supervision"]
    assert "'baseline' columns (the benchmark's baseline trajectories, Sturm et al. 2012)" in "\n".join(table.header)
    # a row with that paper key (--results tum_baseline=DIR) takes the paper's baseline values
    table = build_table("tum_pose", _pose_records({("results", "tum_baseline"): "tum_baseline"}, ["desk", "desk2"]))
    assert [r[0] for r in table.rows] == ["results:tum_baseline"]
    j = table.columns.index("rgbd_dataset_freiburg1_desk2 rot. (deg) (paper)")
    assert table.rows[0][j] == "0.61" and table.rows[0][j - 1] == "5.000"


# --- the real RGB-D SLAM estimate on the real freiburg1_xyz sample -----------------------------

@pytest.fixture()
def rgbdslam_dir(tmp_path, tum_trajectories) -> Path:
    folder = tmp_path / "rgbdslam" / "trajectories"
    folder.mkdir(parents=True)
    shutil.copy(tum_trajectories / "freiburg1_xyz-rgbdslam.txt", folder / "freiburg1_xyz.tum")
    return folder.parent


def test_a_results_row_from_the_real_rgbdslam_estimate(tmp_path, capsys, tum_rgbd_sample, tum_trajectories,
                                                        rgbdslam_dir):
    out = tmp_path / "out"
    rc, err = _run(["--suite", "tum_pose", "--data-root", str(tum_rgbd_sample), "--sequences", "freiburg1_xyz",
                    "--models", "identity_pose", "--results", f"rgbdslam={rgbdslam_dir}", "--out", str(out)], capsys)
    assert rc == 0, err
    records = read_results_csv(out / "tum_pose" / "results.csv")
    got = {r.metric: r.value for r in records if r.method == "results" and not r.is_meta and r.frame == ""}
    # the same stamps of the two files by hand: the loader's ground-truth stamp of each RGB frame,
    # and the estimate's nearest stamp (the depth frames' .160407 and .262886: 14.9 and 12.4 ms off)
    seq, = load_dataset("tum_rgbd", tum_rgbd_sample)
    gt_stamps, gt_poses = read_tum_trajectory(tum_rgbd_sample / "rgbd_dataset_freiburg1_xyz" / "groundtruth.txt")
    est_stamps, est_poses = read_tum_trajectory(tum_trajectories / "freiburg1_xyz-rgbdslam.txt")
    frames = list(seq.frames)
    gt = np.stack([gt_poses[int(np.nonzero(gt_stamps == f.meta["gt_timestamp"])[0][0])] for f in frames])
    est = np.stack([est_poses[int(np.nonzero(np.isclose(est_stamps, s, atol=1e-7, rtol=0))[0][0])]
                    for s in (1305031102.160407, 1305031102.262886)])
    expected = P.relative_pose_error_indexed(gt, est, error_form=P.ErrorForm.PAPER)
    assert got["rpe_pairs"] == 1 and got["rpe_pairs_missing"] == 0
    assert got["rpe_trans_m_rmse"] == pytest.approx(expected.translation.rmse, rel=1e-9)
    assert got["rpe_rot_deg_rmse"] == pytest.approx(expected.rotation.rmse, rel=1e-9)
    table = (out / "tum_pose" / "table.md").read_text()
    assert "| results:rgbdslam | unknown [2] |" in table and "paper: tum_baseline" not in table   # [1]: identity_pose
    assert f"\n2. read from {rgbdslam_dir.resolve()}" in table
    # a frame without a pose within 0.02 s of its stamp fails that sequence, naming the file and frame
    lines = (rgbdslam_dir / "trajectories" / "freiburg1_xyz.tum").read_text().splitlines()
    kept = [ln for ln in lines if not ln.startswith(("1305031102.26", "1305031102.29", "1305031102.25"))]
    (rgbdslam_dir / "trajectories" / "freiburg1_xyz.tum").write_text("\n".join(kept) + "\n")
    rc, err = _run(["--suite", "tum_pose", "--data-root", str(tum_rgbd_sample), "--sequences", "freiburg1_xyz",
                    "--models", "identity_pose", "--results", f"rgbdslam={rgbdslam_dir}", "--out", str(out)], capsys)
    assert rc == 3   # the tables are written, the results row failed
    table = (out / "tum_pose" / "table.md").read_text()
    assert "freiburg1_xyz.tum: no pose within 0.02 s of frame 1305031102.275326" in table
    rc, err = _run(["--suite", "tum_pose", "--data-root", str(tum_rgbd_sample), "--sequences", "freiburg1_360",
                    "--out", str(out)], capsys)
    assert rc == 2 and "--sequences freiburg1_360: no such sequence in tum_rgbd" in err
    assert "(it has rgbd_dataset_freiburg1_xyz)" in err


# --- an earlier run's exports, read back as rows -----------------------------------------------

@pytest.mark.slow
def test_a_kitti_depth_runs_exports_reproduce_its_rows(tmp_path, capsys, synth_cache, monkeypatch):
    monkeypatch.setenv("SFMBENCH_CACHE", str(synth_cache))
    first = tmp_path / "first"
    models = "layout_prior,opencv_vo,opencv_sgbm"
    rc, err = _run(["--suite", "kitti_depth", "--profile", "smoke", "--models", models, "--out", str(first)], capsys)
    assert rc == 0, err
    pred = first / "kitti_depth" / "predictions"
    second = tmp_path / "second"
    args = ["--suite", "kitti_depth", "--profile", "smoke", "--models", "const_depth", "--out", str(second)]
    for label in models.split(","):
        args += ["--results", f"{label}_again={pred / label}"]   # the scale comes from sfmbench_row.json
    rc, err = _run(args, capsys)
    assert rc == 0, err
    before = _table_rows(first / "kitti_depth" / "table.csv")
    after = _table_rows(second / "kitti_depth" / "table.csv")
    assert before["__header__"] == after["__header__"]
    for label in models.split(","):
        a, b = before[label], after[f"results:{label}_again"]
        # scale protocol, every figure to the last digit, status (the columns before the notes)
        assert b[2:-2] == a[2:-2] and b[-1] == a[-1], label
        assert b[-2].startswith(f"read from {pred / label}"), b[-2]   # the note says where the row came from
    recs_a = read_results_csv(first / "kitti_depth" / "results.csv")
    recs_b = read_results_csv(second / "kitti_depth" / "results.csv")
    rows_a = {(m, ""): m for m in models.split(",")}
    rows_b = {("results", f"{m}_again"): m for m in models.split(",")}
    assert _values(recs_a, rows_a) == _values(recs_b, rows_b)   # every per-frame record, all 10 digits
    # a row's folder that lacks a scored frame's file fails that sequence, naming the file looked for
    victim = sorted((pred / "layout_prior" / "kitti_stereo_2015").glob("*.npy"))[0]
    victim.unlink()
    rc, err = _run([*args[:8], "--results", f"lp={pred / 'layout_prior'}"], capsys)
    assert rc == 3   # the tables are written, the results row is not ok
    table = (second / "kitti_depth" / "table.md").read_text()
    assert f"frame 0 ({victim.stem}): no depth (the frame has ground-truth depth); looked for" in table
    assert f"{victim.stem}.npy (or .npz, .png" in table
    # the suite folder instead of a row's: the error names the row folders to choose from
    rc, err = _run([*args[:8], "--results", f"all={first / 'kitti_depth'}"], capsys)
    assert rc == 3
    assert "this looks like a run's suite folder: give one row's" in (second / "kitti_depth" / "table.md").read_text()


@pytest.mark.slow
def test_moseg_and_odometry_exports_reproduce_their_rows(tmp_path, capsys, synth_cache, monkeypatch):
    monkeypatch.setenv("SFMBENCH_CACHE", str(synth_cache))
    for suite, models, export in (("moseg_iou", "full_mask,motion_seg_classical", "masks"),
                                  ("kitti_odometry", "opencv_vo,identity_pose", "trajectories")):
        first, second = tmp_path / suite / "first", tmp_path / suite / "second"
        rc, err = _run(["--suite", suite, "--profile", "smoke", "--models", models, "--out", str(first)], capsys)
        assert rc == 0, err
        args = ["--suite", suite, "--profile", "smoke", "--models", models.split(",")[0], "--out", str(second)]
        for label in models.split(","):
            args += ["--results", f"{label}_again={first / suite / export / label}"]
        rc, err = _run(args, capsys)
        assert rc == 0, err
        before, after = _table_rows(first / suite / "table.csv"), _table_rows(second / suite / "table.csv")
        for label in models.split(","):
            again, row = after[f"results:{label}_again"], before[label]
            assert again[2:-2] == row[2:-2] and again[-1] == row[-1], (suite, label)   # all but the row's note


# --- the argument and its errors ---------------------------------------------------------------

def test_results_argument_scale_and_row_file(tmp_path):
    (tmp_path / "d").mkdir()
    assert parse_results_arg(f"orb={tmp_path / 'd'}") == ("orb", (tmp_path / "d").resolve(), None)
    assert parse_results_arg(f"orb={tmp_path / 'd'}:median")[2] is ScaleProtocol.MEDIAN
    assert parse_results_arg(f"orb={tmp_path / 'd'}:gt-scaled per pair")[2] is ScaleProtocol.GT_PAIR_NORM
    for bad, match in (("orb", "expected NAME=DIR"), (f"a b={tmp_path}", "row name may hold"),
                       (f"orb={tmp_path / 'nope'}", "is not a folder"), (f"orb={tmp_path / 'd'}:mediam", "is not a folder")):
        with pytest.raises(InputError, match=match):
            parse_results_arg(bad)
    spec = results_spec(SUITES["tum_pose"], "tum_baseline", tmp_path / "d", None)
    assert (spec.label, spec.paper_key, spec.scale) == ("results:tum_baseline", "tum_baseline", ScaleProtocol.METRIC)
    assert spec.supervision == frozenset({Supervision.UNKNOWN})
    with pytest.raises(InputError, match="whose rows take the scale protocols .*not median-scaled"):
        results_spec(SUITES["tum_pose"], "orb", tmp_path / "d", ScaleProtocol.MEDIAN)
    (tmp_path / "d" / "sfmbench_row.json").write_text('{"scale": "gt-scaled per pair", "supervision": ["stereo"]}')
    spec = results_spec(SUITES["kitti_odometry"], "mine", tmp_path / "d", None)
    assert spec.scale is ScaleProtocol.GT_PAIR_NORM and spec.paper_key is None
    assert [s.value for s in spec.supervision] == ["stereo"]
    (tmp_path / "d" / "sfmbench_row.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="sfmbench_row.json: expected a JSON object"):
        results_spec(SUITES["kitti_odometry"], "mine", tmp_path / "d", None)


def test_a_kitti_trajectory_of_the_wrong_length_or_two_files_for_a_sequence(tmp_path):
    from sfmbench.errors import PluginError
    from sfmbench.evaluate.results_rows import ResultsFolder
    from sfmbench.models.base import FitContext
    from sfmbench.types import Frame, Intrinsics, Sequence

    img = np.zeros((2, 2, 3), np.uint8)
    seq = Sequence("04", Intrinsics(1, 1, 0.5, 0.5, 2, 2), [Frame(img, f"{i:06d}") for i in range(3)],
                   dataset="kitti_odometry")
    folder = tmp_path / "trajectories"
    folder.mkdir()
    eye = " ".join(f"{v:.6e}" for v in np.eye(4)[:3].ravel())
    (folder / "04.kitti").write_text(f"{eye}\n{eye}\n")
    method = ResultsFolder(str(tmp_path), "pose")
    with pytest.raises(PluginError, match=r"04\.kitti: 2 poses for the 3 frames of 04"):
        method.predict(seq, FitContext())
    (folder / "04.kitti").write_text(f"{eye}\n{eye}\n{eye}\n")
    preds = method.predict(seq, FitContext())
    assert len(preds) == 3 and np.allclose(preds[0].cam1_from_cam0, np.eye(4)) and preds[2].cam1_from_cam0 is None
    (folder / "x_04.kitti").write_text(f"{eye}\n")
    seq2 = Sequence("drive_x_04", seq.intrinsics, seq.frames, dataset="kitti_odometry")
    with pytest.raises(PluginError, match="2 files for sequence drive_x_04"):
        method.predict(seq2, FitContext())
    (folder / "05.tum").write_text("0 0 0 0 0 0 0 1\n0 0 0 1 0 0 0 1\n")
    seq5 = Sequence("05", seq.intrinsics, seq.frames, dataset="kitti_odometry")
    with pytest.raises(PluginError, match=r"05\.tum:2: timestamp 0\.000000 repeats line 1"):
        method.predict(seq5, FitContext())
    with pytest.raises(PluginError, match=r"no trajectory file for sequence 06 \(expected 06\.kitti or 06\.txt or 06\.tum\)"):
        method.predict(Sequence("06", seq.intrinsics, seq.frames, dataset="kitti_odometry"), FitContext())


def test_every_frame_check_reads_no_frame_where_the_loader_lists_the_frames_with_depth():
    """A results row's depth check (``predicts_every_frame``) needs only which frames have ground
    truth: with the loader's ``frames_with_depth`` it decodes none; without it, each one once."""
    from sfmbench.errors import PluginError
    from sfmbench.runner.validate import validate_predictions
    from sfmbench.types import Capability, Frame, Intrinsics, LazyFrames, Prediction, Sequence

    img = np.zeros((2, 2, 3), np.uint8)
    loads = []

    def loader(i):
        def load():
            loads.append(i)
            return Frame(img, f"f{i}", depth=np.ones((2, 2), np.float32) if i == 0 else None)
        return load

    frames = LazyFrames([loader(0), loader(1)], ["f0", "f1"])
    depth = frozenset({Capability.DEPTH})
    listed = Sequence("s", Intrinsics(1, 1, 0.5, 0.5, 2, 2), frames, meta={"frames_with_depth": ("f0",)})
    ok = [Prediction(depth=np.ones((2, 2), np.float32)), Prediction()]
    validate_predictions("results", listed, ok, depth, every_frame=True)
    assert loads == []
    with pytest.raises(PluginError, match=r"frame 0 \(f0\): no depth \(the frame has ground-truth depth\)"):
        validate_predictions("results", listed, [Prediction(), Prediction(depth=ok[0].depth)], depth, every_frame=True)
    unlisted = Sequence("s", listed.intrinsics, frames)
    validate_predictions("results", unlisted, ok, depth, every_frame=True)
    assert loads == [0, 1]
