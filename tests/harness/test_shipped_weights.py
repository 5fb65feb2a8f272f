"""Shipped weights: a row whose configuration and built-in data match a shipped checkpoint loads it
(training nothing, reading no training data) and prints the trained run's figures; any mismatch
trains and says why; a given checkpoint (``--weights``) that does not fit its row is refused."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

import sfmbench.runner.shipped as SH
from sfmbench.report import write_suite_outputs
from sfmbench.runner import run_suite as _run_suite
from sfmbench.suites import PROFILES, SUITES

ROW = "sfmnet_stereo:stereo"
FLOORS = ["const_depth", "layout_prior"]


def run_suite(*args, **kwargs):
    """A suite's run with its tables written (no figures)."""
    run = _run_suite(*args, **kwargs)
    write_suite_outputs(run, figures=False)
    return run


def _table(out: Path) -> dict[str, dict[str, str]]:
    with open(out / "kitti_depth" / "table.csv", newline="") as fh:
        return {r["method"]: r for r in csv.DictReader(fh)}


def _facts(out: Path, metric: str) -> dict[str, str]:
    with open(out / "kitti_depth" / "results.csv", newline="") as fh:
        return {f"{r['method']}:{r['variant']}": r["value"] for r in csv.DictReader(fh) if r["metric"] == metric}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A smoke run that trained the stereo row on the tiny built-in scenes, its fit shipped into a
    folder of weights (full precision)."""
    mp = pytest.MonkeyPatch()
    cache = tmp_path_factory.mktemp("cache")
    mp.setenv("SFMBENCH_CACHE", str(cache))
    out = tmp_path_factory.mktemp("trained")
    run_suite(SUITES["kitti_depth"], PROFILES["smoke"], out=out, models=[ROW, *FLOORS], retrain=True,
              progress=False, log=lambda m: None)
    weights = tmp_path_factory.mktemp("weights")
    manifests = SH.ship([out], "sfmbench run --suite {suite} --profile smoke --retrain", dest=weights, half=False)
    yield out, weights, manifests
    mp.undo()


def test_the_fit_is_shipped_with_its_manifest(trained):
    out, weights, manifests = trained
    assert sorted(p.name for p in manifests) == ["kitti_raw-const_depth.json", "kitti_raw-layout_prior.json",
                                                 "kitti_raw-sfmnet_stereo-stereo.json"]
    floor = json.loads((weights / "kitti_raw-const_depth.json").read_text())
    assert floor["file"] == "kitti_raw-const_depth.npz" and floor["steps"] is None and floor["precision"] is None
    assert floor["scores"]["kitti_depth"]["KITTI 2015 SI log RMSE"] == _table(out)["const_depth"]["KITTI 2015 SI log RMSE"]
    manifests = [weights / "kitti_raw-sfmnet_stereo-stereo.json"]
    m = json.loads(manifests[0].read_text())
    assert m["format"] == SH.MANIFEST_FORMAT and m["row"] == ROW and m["suites"] == ["kitti_depth"]
    assert m["steps"] == 5 and m["seed"] == 0 and m["precision"] == "float32"
    assert m["fit"]["datasets"][0]["fmt"] == "kitti_raw" and m["fit"]["datasets"][0]["preset"] == "tiny"
    assert m["scores"]["kitti_depth"]["KITTI 2015 SI log RMSE"] == _table(out)[ROW]["KITTI 2015 SI log RMSE"]
    assert len(m["data_fingerprint"]["kitti_raw"]) == 16
    # the probe: the checkpoint's prediction on the toy street, repeatable
    probe = SH.probe_values(m["model"], m["row_config"], manifests[0].with_suffix(".pt"))
    assert SH.probe_differences(m["probe"], probe) == []
    moved = {**probe, "mean_depth": probe["mean_depth"] * (1 + 1e-3)}
    assert [d.split(":")[0] for d in SH.probe_differences(m["probe"], moved)] == ["mean_depth"]


def test_a_matching_row_loads_the_shipped_weights_and_reads_no_training_data(trained, tmp_path, monkeypatch):
    out, weights, _ = trained
    monkeypatch.setattr(SH, "WEIGHTS_DIR", weights)
    run = run_suite(SUITES["kitti_depth"], PROFILES["smoke"], out=tmp_path, models=[ROW, *FLOORS], progress=False,
                    log=lambda m: None)
    assert "kitti_raw" not in run.sources   # no training data resolved (nor generated)
    assert _facts(tmp_path, "@weights")["layout_prior:"] == \
        "shipped fit (kitti_raw-layout_prior.npz: sfmbench run --suite kitti_depth --profile smoke --retrain)"
    for floor in FLOORS:
        assert _table(tmp_path)[floor]["KITTI 2012 SI log RMSE"] == _table(out)[floor]["KITTI 2012 SI log RMSE"]
    assert not (tmp_path / ".cache" / "fits").exists() or not list((tmp_path / ".cache" / "fits").rglob("fit.json"))
    assert _facts(tmp_path, "@weights")[ROW].startswith("shipped weights (kitti_raw-sfmnet_stereo-stereo.pt: 5 steps")
    table = (tmp_path / "kitti_depth" / "table.md").read_text()
    assert f"**Shipped fits**: {ROW}, const_depth, layout_prior use what was fitted once on the built-in scenes" in table
    assert "shipped weights (kitti_raw-sfmnet_stereo-stereo.pt: 5 steps, sfmbench run --suite kitti_depth" in table
    mine, theirs = _table(tmp_path)[ROW], _table(out)[ROW]
    same = lambda r: {k: v for k, v in r.items() if k not in ("supervision", "note")}  # noqa: E731
    assert same(mine) == same(theirs)


def test_a_mismatch_trains_and_says_why(trained, tmp_path, monkeypatch):
    out, weights, _ = trained
    monkeypatch.setattr(SH, "WEIGHTS_DIR", weights)
    run_suite(SUITES["kitti_depth"], PROFILES["smoke"], out=tmp_path, models=[ROW], seed=1, progress=False,
              log=lambda m: None)
    assert _facts(tmp_path, "@weights")[ROW] == "trained here: seed 1, the shipped weights' is 0"
    run_suite(SUITES["kitti_depth"], PROFILES["smoke"], out=tmp_path / "retrain", models=[ROW], retrain=True,
              progress=False, log=lambda m: None)
    assert _facts(tmp_path / "retrain", "@weights")[ROW] == "trained here (--retrain)"
    assert "Shipped fits" not in (tmp_path / "retrain" / "kitti_depth" / "table.md").read_text()


def test_why_not_names_the_difference():
    manifest = {"row": ROW, "seed": 0, "method_config": {"steps": 1500, "net": {"lr": 0.001, "width": 208}},
                "fit": {"scope": "train_split"}, "key": "k"}
    index = [SH.Shipped(Path("x.pt"), manifest)]
    split = {"scope": "train_split"}
    assert SH.why_not(index, "other:row", "train_split", {}, 0, split) is None   # nothing shipped for that row
    assert SH.why_not(index, ROW, "test_images", {}, 0, None) is None   # nor for that scope
    assert "not the built-in scenes" in SH.why_not(index, ROW, "train_split", manifest["method_config"], 0, None)
    assert SH.why_not(index, ROW, "train_split", {"steps": 300, "net": {"lr": 0.001, "width": 208}}, 0, split) \
        == "its configuration differs from the shipped weights' in steps"
    assert SH.why_not(index, ROW, "train_split", {"steps": 1500, "net": {"lr": 0.01, "width": 208}}, 0, split) \
        == "its configuration differs from the shipped weights' in net.lr"


def test_a_given_checkpoint_that_does_not_fit_its_row_is_refused(trained, tmp_path):
    out, weights, _ = trained
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.method import checkpoint_misfit

    row = make_config("cpu_small", "seq_masks", translation_prior_m=(0.0, 0.0, 0.0))
    assert checkpoint_misfit(make_config("cpu_small", "seq_masks", translation_prior_m=(0.0, 0.0, 0.0), steps=9, lr=1.0),
                             row) == []   # how it was optimised may differ
    assert checkpoint_misfit(make_config("cpu_small", "seq_masks"), row) == ["translation_prior_m"]
    assert checkpoint_misfit(make_config("cpu_small", "seq_masks", "depth", translation_prior_m=(0.0, 0.0, 0.0)),
                             row) == ["mode", "normalize_disparity", "weights.depth_sup"]
    # through the runner: the stereo checkpoint given to the stereo row of another profile's network
    synth = pytest.importorskip("sfmbench.data.synth")
    root = tmp_path / "data"
    synth.write_all(root, preset="tiny", seed=0, formats=["kitti_stereo_2012", "kitti_stereo_2015"])
    pt = weights / "kitti_raw-sfmnet_stereo-stereo.pt"
    run = run_suite(SUITES["kitti_depth"], PROFILES["paper"], out=tmp_path / "out", data_root=root, models=[ROW],
                    progress=False, log=lambda m: None, weights={ROW: str(pt)})
    row = run.rows[0]
    assert row.status == "failed" and "does not fit sfmnet_stereo's configuration" in row.error
    assert "preset" in row.error and "structure_widths" in row.error


def test_weights_arguments_name_rows_files_and_folders(tmp_path):
    from sfmbench.cli.run_cmd import parse_weights
    from sfmbench.errors import InputError

    rows = [ROW, "sfmnet_seq_masks:seq_masks"]
    ckpt = tmp_path / "a.pt"
    ckpt.write_bytes(b"x")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "checkpoint.pt").write_bytes(b"x")
    assert parse_weights([f"{ROW}={ckpt}"], rows) == {ROW: str(ckpt)}
    assert parse_weights([f"{ROW}={tmp_path / 'run'}"], rows) == {ROW: str(tmp_path / "run" / "checkpoint.pt")}
    folder = tmp_path / "many"
    (folder / "sfmnet_seq_masks-seq_masks").mkdir(parents=True)
    (folder / "sfmnet_seq_masks-seq_masks" / "checkpoint.pt").write_bytes(b"x")
    (folder / "sfmnet_stereo-stereo.pt").write_bytes(b"x")
    assert parse_weights([str(folder)], rows) == {ROW: str(folder / "sfmnet_stereo-stereo.pt"),
                                                  "sfmnet_seq_masks:seq_masks": str(folder / "sfmnet_seq_masks-seq_masks" / "checkpoint.pt")}
    with pytest.raises(InputError, match="no row 'nope:x'"):
        parse_weights([f"nope:x={ckpt}"], rows)
    with pytest.raises(InputError, match="neither a checkpoint file"):
        parse_weights([f"{ROW}={tmp_path / 'missing.pt'}"], rows)
    with pytest.raises(InputError, match="no <model>-<variant>.pt"):
        parse_weights([str(tmp_path / "run")], rows)
