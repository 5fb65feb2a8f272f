"""The smoke profile of every suite, end to end on the built-in scenes, with every preset row.

Each run generates the generator's ``tiny`` scenes into a temporary cache, fits and predicts
every row (SfM-Net for a handful of steps: plumbing, not learning), scores, and writes the
outputs. A row may fail (a baseline that cannot cope with 4 tiny frames); then its error must
be in the table. The floors never fail.
"""
from __future__ import annotations

import csv
import json

import pytest

from sfmbench.errors import DatasetError
from sfmbench.report import write_suite_outputs
from sfmbench.report.records import read_results_csv
from sfmbench.runner import run_suite
from sfmbench.suites import PROFILES, SUITES, ScaleProtocol

FLOORS = {"const_depth", "layout_prior", "identity_pose", "full_mask", "zero_flow"}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SUITES))
def test_smoke_profile_end_to_end(name, synth_cache, tmp_path, monkeypatch):
    monkeypatch.setenv("SFMBENCH_CACHE", str(synth_cache))
    suite = SUITES[name]
    try:
        from sfmbench.runner.data import builtin_root

        for ref in (*suite.train, *suite.test):
            builtin_root(ref.fmt, PROFILES["smoke"].synth_preset)
    except DatasetError as exc:
        pytest.skip(f"the built-in generator cannot write {name}'s data yet: {exc}")
    run = run_suite(suite, PROFILES["smoke"], out=tmp_path, progress=False, log=lambda m: None)
    suite_dir = write_suite_outputs(run)
    rows = {r.spec.label: r for r in run.rows}
    assert set(rows) == {m.label for m in suite.methods}
    for label, row in rows.items():
        if row.spec.model in FLOORS:
            assert row.status == "ok", (label, row.error)
        if row.status != "ok":
            assert row.error or any(e.error for e in row.entries), label
    table = (suite_dir / "table.md").read_text()
    assert "**Built-in data**" in table
    protocols = {p.value for p in ScaleProtocol}
    with (suite_dir / "table.csv").open(newline="") as fh:
        rows_csv = list(csv.reader(fh))
    assert rows_csv[0][:3] == ["method", "supervision", "scale protocol"]
    assert rows_csv[0][-3:] == ["status", "note", "status detail"]
    for line in rows_csv[1:]:   # every row run here names its protocol; the paper's own rows have none
        assert line[2] in protocols or (line[0].startswith("paper: ") and line[-3] == "in the paper only"), line
        assert len(line[1].split()) == 1, line   # the supervision alone; what the row used is its note
    # the paper's numbers sit in their rows, as printed: every "(paper)" column of a row with a
    # paper key holds the value of its (dataset or paper sequence, metric)
    headings = {c.heading: c.metric for c in suite.columns}
    by_label = {line[0]: line for line in rows_csv[1:]}
    checked = 0
    for j, column in enumerate(rows_csv[0]):
        if not column.endswith(" (paper)"):
            continue
        group, metric = next((column[: -len(f" {h} (paper)")], m) for h, m in headings.items()
                             if column.endswith(f" {h} (paper)"))
        for spec in suite.methods:
            paper = suite.paper.get((spec.paper_key, suite.paper_column(group), metric))
            if paper is not None:
                assert by_label[spec.label][j] == f"{paper.value:g}", (spec.label, column)
                checked += 1
        for key in suite.paper_rows:
            paper = suite.paper.get((key, suite.paper_column(group), metric))
            assert by_label[f"paper: {key}"][j] == (f"{paper.value:g}" if paper else "–"), (key, column)
    assert checked or not suite.paper
    records = read_results_csv(suite_dir / "results.csv")
    assert any(not r.is_meta for r in records)
    manifest = json.loads((suite_dir / "manifest.json").read_text())
    assert manifest["profile"] == "smoke" and manifest["git"] and manifest["packages"]["numpy"]
    assert all(d["kind"] == "built-in" for d in manifest["data"].values())
    assert list((suite_dir / "figures").glob("*.png"))


@pytest.mark.slow
@pytest.mark.parametrize("model", ["layout_prior", "opencv_sgbm"])
def test_exported_depth_is_scored_identically_by_sfmbench_evaluate_depth(model, synth_cache, tmp_path, monkeypatch,
                                                                         capsys):
    """The .npy files under predictions/ give our table's numbers through `sfmbench evaluate depth`:
    the SI log RMSE, the scored pixels (a sparse or holed map's coverage) and, for these metric
    rows on KITTI stereo roots, the pooled D1-all."""
    import numpy as np

    from sfmbench.cli.main import main
    from sfmbench.evaluate.depth_files import evaluate_depth_folders
    from sfmbench.runner.scoring import depth_protocol

    monkeypatch.setenv("SFMBENCH_CACHE", str(synth_cache))
    suite = SUITES["kitti_depth"]
    run = run_suite(suite, PROFILES["smoke"], out=tmp_path, models=[model], progress=False, log=lambda m: None)
    spec = run.rows[0].spec
    assert run.rows[0].status == "ok", run.rows[0].error
    for ref in suite.test:
        def ours(metric, fmt=ref.fmt):
            return [r.value for r in run.records if r.dataset == fmt and r.metric == metric]

        pred_dir = tmp_path / "kitti_depth" / "predictions" / model / ref.fmt
        # the exported folder scores as it is: the _11 frames (no ground truth) are not expected
        evaluation, _ = evaluate_depth_folders(run.sources[ref.fmt].root, pred_dir, depth_protocol(suite, spec),
                                               gt_format=ref.fmt)
        assert evaluation.n_images == len(ours("si_log_rmse")) > 0
        assert np.isclose(evaluation.summary["si_log"], np.mean(ours("si_log_rmse")), rtol=1e-9)
        assert evaluation.n_valid_pixels == sum(ours("n_valid_px"))
        assert evaluation.extra["d1_bad_px"] == sum(ours("d1_bad_px")) and ours("d1_bad_px")
        assert evaluation.extra["d1_gt_px"] == sum(ours("d1_gt_px"))
        # the table's pooled cell, and the command line's JSON
        table_d1 = 100.0 * sum(ours("d1_bad_px")) / sum(ours("d1_gt_px"))
        assert np.isclose(evaluation.extra["d1_all"], table_d1, rtol=1e-12)
        capsys.readouterr()
        assert main(["evaluate", "depth", "--gt", str(run.sources[ref.fmt].root), "--pred", str(pred_dir),
                     "--protocol", "none", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert np.isclose(out["d1_all"], table_d1, rtol=1e-12)
        # a protocol that median-scales the prediction has no metric disparity: no D1
        assert main(["evaluate", "depth", "--gt", str(run.sources[ref.fmt].root), "--pred", str(pred_dir),
                     "--protocol", "kitti", "--json"]) == 0
        assert "d1_all" not in json.loads(capsys.readouterr().out)
