"""The runner and report on hand-made data with honest test methods (see conftest.py)."""
from __future__ import annotations

import csv
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sfmbench.report import read_results_csv, render_tables, write_suite_outputs
from sfmbench.registry import create_model
from sfmbench.runner import run_suite, select_rows
from sfmbench.suites import PROFILES, SUITES, MethodSpec, ScaleProtocol
from sfmbench.types import Supervision

SMOKE = PROFILES["smoke"]


def depth_suite(gt_dir: Path, *extra: MethodSpec, oracle_scale: float = 1.0):
    rows = (
        MethodSpec("oracle_depth", config={"gt_dir": str(gt_dir), "scale": oracle_scale},
                   supervision=frozenset({Supervision.NONE}), scale=ScaleProtocol.METRIC, note="test oracle"),
        MethodSpec("const_ten", scale=ScaleProtocol.METRIC),
        *extra,
    )
    return replace(SUITES["kitti_depth"], methods=rows)


def run(suite, data, out, figures=False, **kw):
    result = run_suite(suite, SMOKE, out=out, datasets=data, progress=False, log=lambda m: None, **kw)
    write_suite_outputs(result, figures=figures)
    return result


def values(records, method, dataset, metric):
    return [r.value for r in records if r.method == method and r.dataset == dataset and r.metric == metric]


def test_oracle_scores_zero_and_constant_scores_the_log_spread(depth_data, tmp_path):
    data, gt_dir = depth_data
    result = run(depth_suite(gt_dir), data, tmp_path / "out")
    recs = result.records
    for fmt in ("kitti_stereo_2012", "kitti_stereo_2015"):
        si = values(recs, "oracle_depth", fmt, "si_log_rmse")
        assert len(si) == 2  # smoke: 2 sequences, 1 frame with depth each
        assert np.allclose(si, 0.0, atol=1e-6)
        assert values(recs, "oracle_depth", fmt, "coverage") == [1.0, 1.0]
        # A constant prediction: SI log RMSE = std of log(gt) over the valid pixels (hand formula).
        expected = []
        for seq in sorted(data[fmt], key=lambda s: s.name)[:2]:
            gt = seq.frames[0].depth
            ok = (gt > 1e-3) & (gt < 80)
            expected.append(np.std(np.log(gt[ok].astype(np.float64))))
        assert np.allclose(values(recs, "const_ten", fmt, "si_log_rmse"), expected, rtol=1e-6)
    # Moving-object pixels are scored where the data marks them (only the 2015-shaped data here).
    assert values(recs, "oracle_depth", "kitti_stereo_2015", "si_log_rmse_moving")
    assert not values(recs, "oracle_depth", "kitti_stereo_2012", "si_log_rmse_moving")


def test_capability_filter_failed_import_and_bad_shapes_give_rows_and_the_rest_completes(depth_data, tmp_path):
    data, gt_dir = depth_data
    suite = depth_suite(gt_dir, MethodSpec("pose_only"), MethodSpec("broken"), MethodSpec("bad_shape"))
    result = run(suite, data, tmp_path / "out")
    status = {r.spec.model: r for r in result.rows}
    assert status["oracle_depth"].status == "ok"
    assert status["pose_only"].status == "skipped"
    assert "skipped because pose_only does not predict depth" in status["pose_only"].error
    assert status["broken"].status == "failed" and "failed to import" in status["broken"].error
    assert status["bad_shape"].status == "failed"
    assert "depth has shape (3, 3), expected (12, 16)" in status["bad_shape"].error
    table = (tmp_path / "out" / "kitti_depth" / "table.md").read_text()
    lines = {ln.split(" | ")[0][2:]: ln for ln in table.splitlines() if ln.startswith("| ")}
    notes = dict(ln.split(". ", 1) for ln in table.splitlines() if ln[:1].isdigit())
    # short status cells, the reason in the numbered note each points to
    skipped = re.search(r"\| skipped \[(\d+)\] \|$", lines["pose_only"])
    failed = re.search(r"\| failed \[(\d+)\] \|$", lines["broken"])
    assert skipped and failed, (lines["pose_only"], lines["broken"])
    assert notes[skipped.group(1)].startswith("skipped because pose_only does not predict depth")
    assert notes[failed.group(1)].startswith("PluginError: model 'broken'")


def test_every_table_row_names_its_scale_protocol_and_supervision(depth_data, tmp_path):
    data, gt_dir = depth_data
    run(depth_suite(gt_dir), data, tmp_path / "out")
    with (tmp_path / "out" / "kitti_depth" / "table.csv").open(newline="") as fh:
        lines = list(csv.reader(fh))
    header = lines[0]
    i_scale, i_sup = header.index("scale protocol"), header.index("supervision")
    assert len(lines) == 3
    for cells in lines[1:]:
        assert cells[i_scale] in {p.value for p in ScaleProtocol}
        assert cells[i_sup]


def test_report_reproduces_the_tables_from_results_csv_alone(depth_data, tmp_path):
    data, gt_dir = depth_data
    out = tmp_path / "out"
    run(depth_suite(gt_dir), data, out)
    suite_dir = out / "kitti_depth"
    before = {n: (suite_dir / n).read_bytes() for n in ("table.md", "table.csv")}
    for n in before:
        (suite_dir / n).unlink()
    render_tables(out)
    assert {n: (suite_dir / n).read_bytes() for n in before} == before
    assert "KITTI 2015 SI log RMSE" in before["table.md"].decode()


def test_rerun_is_served_from_the_cache_and_a_changed_config_invalidates_only_its_row(depth_data, tmp_path, monkeypatch):
    data, gt_dir = depth_data
    out = tmp_path / "out"
    fit_log = tmp_path / "fits.txt"
    monkeypatch.setenv("SFMBENCH_TEST_FIT_LOG", str(fit_log))
    run(depth_suite(gt_dir), data, out)
    first = (out / "kitti_depth" / "results.csv").read_bytes()
    assert fit_log.read_text().count("fit") == 1  # const_ten learns: fitted once for all sequences
    again = run(depth_suite(gt_dir), data, out)
    assert all(e.cached for row in again.rows for e in row.entries)
    assert fit_log.read_text().count("fit") == 1  # nothing missing: no fit on the rerun
    assert (out / "kitti_depth" / "results.csv").read_bytes() == first
    changed = run(depth_suite(gt_dir, oracle_scale=2.0), data, out)
    rows = {r.spec.model: r for r in changed.rows}
    assert not any(e.cached for e in rows["oracle_depth"].entries)
    assert all(e.cached for e in rows["const_ten"].entries)
    # SI log RMSE ignores a global scale: the oracle scaled by 2 still scores 0.
    assert np.allclose(values(changed.records, "oracle_depth", "kitti_stereo_2012", "si_log_rmse"), 0.0, atol=1e-6)


def test_a_failing_sequence_gives_a_partial_row_and_a_rerun_matches_a_clean_run(depth_data, tmp_path, monkeypatch):
    data, gt_dir = depth_data
    fail = tmp_path / "fail.txt"
    fail.write_text("kitti_stereo_2012/000001\n")
    monkeypatch.setenv("SFMBENCH_TEST_FAIL_FILE", str(fail))
    suite = depth_suite(gt_dir, MethodSpec("flaky", scale=ScaleProtocol.MEDIAN))
    out = tmp_path / "out"
    first = run(suite, data, out)
    flaky = next(r for r in first.rows if r.spec.model == "flaky")
    assert flaky.status == "partial"
    assert "flaky fails on 000001" in (out / "kitti_depth" / "table.md").read_text()
    fail.unlink()
    run(suite, data, out)
    clean = tmp_path / "clean"
    run(suite, data, clean)
    for name in ("results.csv", "table.md", "table.csv"):
        assert (out / "kitti_depth" / name).read_bytes() == (clean / "kitti_depth" / name).read_bytes(), name


def test_exports_depth_npy_named_like_the_frames(depth_data, tmp_path):
    data, gt_dir = depth_data
    out = tmp_path / "out"
    run(depth_suite(gt_dir), data, out)
    seq = sorted(data["kitti_stereo_2015"], key=lambda s: s.name)[0]
    # Frame names repeat across these hand-made sequences, so files are keyed <sequence>/<frame>.
    path = out / "kitti_depth" / "predictions" / "oracle_depth" / "kitti_stereo_2015" / seq.name / "000000.npy"
    assert not path.with_name("000001.npy").exists()  # no ground truth there: not scored, not written
    assert np.array_equal(np.load(path), seq.frames[0].depth)
    read = read_results_csv(out / "kitti_depth" / "results.csv")
    assert any(r.metric == "@data_source" and r.dataset == "kitti_stereo_2015" for r in read)


@pytest.mark.parametrize("name", ["kitti_depth", "tum_pose", "moseg_iou", "kitti_odometry"])
def test_presets_are_plain_data_with_unique_rows(name):
    suite = SUITES[name]
    labels = [m.label for m in suite.methods]
    assert len(labels) == len(set(labels))
    for key in suite.paper:   # every paper number has its row (a method's, or a paper row) and its column
        assert key[0] in {m.paper_key for m in suite.methods} | set(suite.paper_rows)
        assert key[1] in {ref.label for ref in suite.test} | set(suite.paper_sequences)
        assert key[2] in {c.metric for c in suite.columns}


def test_a_damaged_cache_entry_is_computed_again_not_fatal(depth_data, tmp_path):
    # a truncated .npz or .json (a copy gone wrong, a crash) used to stop every later run
    data, gt_dir = depth_data
    out = tmp_path / "out"
    run(depth_suite(gt_dir), data, out)
    first = (out / "kitti_depth" / "results.csv").read_bytes()
    cache = out / ".cache" / "predictions"
    npz, marker = sorted(cache.glob("*.npz"))[0], sorted(cache.glob("*.json"))[-1]
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    marker.write_text(marker.read_text()[:10])
    again = run(depth_suite(gt_dir), data, out)
    recomputed = [e for row in again.rows for e in row.entries if not e.cached]
    assert {e.key for e in recomputed} == {npz.stem, marker.stem}
    assert (out / "kitti_depth" / "results.csv").read_bytes() == first
    assert (cache / (npz.name + ".damaged")).is_file() and (cache / (marker.name + ".damaged")).is_file()


def test_a_model_whose_config_raises_gives_a_failed_row_and_the_rest_completes(depth_data, tmp_path, monkeypatch):
    # e.g. a model that hashes a checkpoint it cannot read: before, the whole suite stopped
    data, gt_dir = depth_data

    def config(self):
        raise FileNotFoundError("weights.pt: no such file")

    monkeypatch.setattr(type(create_model("const_ten")), "config", config)
    out = tmp_path / "out"
    result = run(depth_suite(gt_dir), data, out)
    rows = {r.spec.model: r for r in result.rows}
    assert rows["const_ten"].status == "failed" and "weights.pt: no such file" in rows["const_ten"].error
    assert rows["oracle_depth"].status == "ok"
    assert "weights.pt: no such file" in (out / "kitti_depth" / "table.md").read_text()


def test_a_model_named_twice_is_one_row(depth_data):
    assert [s.label for s in select_rows(SUITES["kitti_depth"], ["const_ten", "const_ten"])] == ["const_ten"]


def test_a_plugin_declaring_its_scale_as_text_gets_the_protocol_of_that_scale(depth_data, tmp_path):
    # text_scale sets depth_scale = "up_to_scale" (text, as plugins older than the Scale enum): a
    # row outside the preset is median-scaled, as for Scale.UP_TO_SCALE; a metric plugin is not
    data, gt_dir = depth_data
    rows = select_rows(SUITES["kitti_depth"], ["text_scale", "const_ten"])
    assert [r.supervision for r in rows] == [frozenset(), frozenset()]   # outside the preset: nothing yet
    result = run(replace(SUITES["kitti_depth"], methods=tuple(rows)), data, tmp_path / "out")
    scales = {r.spec.model: r.spec.scale for r in result.rows}
    assert scales == {"text_scale": ScaleProtocol.MEDIAN, "const_ten": ScaleProtocol.METRIC}
    assert all(r.status == "ok" for r in result.rows), [(r.spec.model, r.error) for r in result.rows]
    # a constant 2 m depth, median-scaled, is the ground truth's median: the constant's SI log RMSE
    si = values(result.records, "text_scale", "kitti_stereo_2015", "si_log_rmse")
    assert si == pytest.approx(values(result.records, "const_ten", "kitti_stereo_2015", "si_log_rmse"))


def test_exports_hold_only_this_runs_predictions(depth_data, tmp_path, monkeypatch):
    # a sequence that fails on the rerun must not keep the earlier run's depth files beside the
    # new ones (sfmbench evaluate depth --pred would score a mix of runs)
    data, gt_dir = depth_data
    suite = depth_suite(gt_dir, MethodSpec("flaky", scale=ScaleProtocol.MEDIAN))
    out = tmp_path / "out"
    run(suite, data, out)
    flaky_dir = out / "kitti_depth" / "predictions" / "flaky" / "kitti_stereo_2012"
    before = sorted(p.relative_to(flaky_dir).as_posix() for p in flaky_dir.rglob("*.npy"))
    assert any(p.startswith("000001/") for p in before)
    fail = tmp_path / "fail.txt"
    fail.write_text("kitti_stereo_2012/000001\n")
    monkeypatch.setenv("SFMBENCH_TEST_FAIL_FILE", str(fail))
    run(replace(suite, methods=suite.methods), data, out, seed=1)  # another seed: computed again, 000001 fails
    after = sorted(p.relative_to(flaky_dir).as_posix() for p in flaky_dir.rglob("*.npy"))
    assert after == [p for p in before if not p.startswith("000001/")]
    assert (out / "kitti_depth" / "predictions" / "oracle_depth").is_dir()  # the other rows' exports stand
