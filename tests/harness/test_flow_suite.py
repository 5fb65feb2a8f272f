"""kitti_flow end to end on the built-in pairs: the table's figures equal the metric computed here
from the loader's ground truth, every real row beats the zero-flow floor, the exported KITTI PNGs
score the same through `sfmbench evaluate flow` and read back as a `--results` row."""
from __future__ import annotations

import csv

import pytest

from sfmbench.evaluate.flow_folders import evaluate_flow_folders
from sfmbench.evaluate.results_rows import results_spec
from sfmbench.metrics import flow as MF
from sfmbench.report import write_suite_outputs
from sfmbench.runner import run_suite
from sfmbench.runner.data import builtin_root
from sfmbench.suites import PROFILES, SUITES

SUITE = SUITES["kitti_flow"]
ROWS = ("opencv_flow:dis", "opencv_flow:farneback", "rigid_flow", "zero_flow")
#: KITTI PNGs keep 1/64 px: a read-back moves an end-point error by at most 1/128 px per component
PNG_EPE_TOLERANCE_PX = 1 / 64


def _table(suite_dir):
    with (suite_dir / "table.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    return {r[0]: dict(zip(head, r)) for r in rows[1:]}


@pytest.fixture(scope="module")
def flow_run(synth_cache, tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("SFMBENCH_CACHE", str(synth_cache))
    out = tmp_path_factory.mktemp("flow-run")
    run = run_suite(SUITE, PROFILES["smoke"], out=out, models=list(ROWS), progress=False, log=lambda m: None)
    suite_dir = write_suite_outputs(run)
    yield run, suite_dir, builtin_root("kitti_stereo_2015", PROFILES["smoke"].synth_preset)
    mp.undo()


def test_the_table_is_the_metric_on_the_loaders_ground_truth(flow_run):
    run, suite_dir, root = flow_run
    table = _table(suite_dir)
    seqs = run.test_sets["kitti_stereo_2015"]
    gts = [s.frames[0] for s in seqs]
    for label in ROWS:
        assert table[label]["status"] == "ok", table[label]
        preds = [run.predictions[(label, "kitti_stereo_2015", s.name)][0].flow for s in seqs]
        ev = MF.evaluate_flow(preds, [f.flow for f in gts], None, [f.meta["flow_noc_valid"] for f in gts],
                              [f.instance_mask for f in gts])
        assert float(table[label]["KITTI 2015 EPE-all (px)"]) == pytest.approx(ev.epe("all"), abs=1e-3)
        assert float(table[label]["KITTI 2015 EPE-noc (px)"]) == pytest.approx(ev.epe("noc"), abs=1e-3)
        assert float(table[label]["KITTI 2015 Fl-all (%)"]) == pytest.approx(ev.fl("all"), abs=1e-3)
        assert float(table[label]["KITTI 2015 Fl-bg (%)"]) == pytest.approx(ev.fl("bg"), abs=1e-3)
    zero = float(table["zero_flow"]["KITTI 2015 EPE-all (px)"])
    for label in ROWS[:-1]:
        assert float(table[label]["KITTI 2015 EPE-all (px)"]) < zero, label
    assert (suite_dir / "figures").is_dir() and any((suite_dir / "figures").glob("*.png"))


def test_exports_score_the_same_through_evaluate_flow(flow_run):
    run, suite_dir, root = flow_run
    table = _table(suite_dir)
    for label in ("opencv_flow:dis", "rigid_flow"):
        export = suite_dir / "flow" / label.replace(":", "-") / "kitti_stereo_2015"
        res = evaluate_flow_folders(root, export).to_dict()
        assert res["all"]["epe"] == pytest.approx(float(table[label]["KITTI 2015 EPE-all (px)"]),
                                                  abs=PNG_EPE_TOLERANCE_PX)
        assert res["density"] == 1.0


def test_an_export_reads_back_as_a_results_row(flow_run, tmp_path):
    run, suite_dir, root = flow_run
    spec = results_spec(SUITE, "dis_again", suite_dir / "flow" / "opencv_flow-dis", None)
    again = run_suite(SUITE, PROFILES["smoke"], out=tmp_path, models=["zero_flow"], results=[spec],
                      progress=False, log=lambda m: None)
    table = _table(write_suite_outputs(again))
    first = _table(suite_dir)["opencv_flow:dis"]
    row = table["results:dis_again"]
    assert row["status"] == "ok" and row["supervision"] == "none"
    for col in ("KITTI 2015 EPE-all (px)", "KITTI 2015 EPE-fg (px)"):
        assert float(row[col]) == pytest.approx(float(first[col]), abs=PNG_EPE_TOLERANCE_PX)


def test_a_results_row_without_a_file_names_it(flow_run, tmp_path):
    run, suite_dir, root = flow_run
    empty = tmp_path / "empty" / "flow" / "kitti_stereo_2015"
    empty.mkdir(parents=True)
    spec = results_spec(SUITE, "nothing", empty.parent, None)
    again = run_suite(SUITE, PROFILES["smoke"], out=tmp_path / "out", models=["zero_flow"], results=[spec],
                      progress=False, log=lambda m: None)
    row = next(r for r in again.rows if r.spec.label == "results:nothing")
    assert row.status == "failed" and "flow to the next frame" in row.error and ".flo" in row.error
