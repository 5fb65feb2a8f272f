"""The output folder (checked before a run, cleared of what an interrupted run left), write
failures named, torch's thread count in the cache key, and a row's status set by its scoring."""
from __future__ import annotations

import errno
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sfmbench.errors import DatasetError, OutputError
from sfmbench.io.atomic import is_temporary, output_error, write_text
from sfmbench.report import write_suite_outputs
from sfmbench.runner import run_suite
from sfmbench.runner import output as O
from sfmbench.suites import PROFILES, SUITES, MethodSpec, ScaleProtocol
from sfmbench.types import Frame, LazyFrames, Supervision

SMOKE = PROFILES["smoke"]
#: A temporary file as atomic_path names it (mkstemp's 8 random characters).
TEMP = ".table.md.a1b2c3d4.tmp"


def _age(path: Path, seconds: float) -> None:
    t = time.time() - seconds
    os.utime(path, (t, t))


# --- atomic writes and the output check --------------------------------------------------------

def test_the_temporary_file_names_of_atomic_writes_are_recognised_and_nothing_else():
    assert is_temporary(TEMP) and is_temporary(".abc.npz.x_y0z9kk.tmp")
    for name in ("table.md", "a.tmp", ".table.md.tmp", "table.md.a1b2c3d4.tmp", ".x.npz.damaged", ".t.ABCDEFGH.tmp"):
        assert not is_temporary(name), name


def test_a_write_on_a_full_disk_names_the_target_and_leaves_no_temporary(tmp_path, monkeypatch):
    def full(self, *args, **kwargs):   # write(2) on a full disk: ENOSPC, no file name
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Path, "write_text", full)
    target = tmp_path / "suite" / "table.md"
    with pytest.raises(OutputError) as info:
        write_text(target, "x")
    assert str(info.value) == f"{target}: cannot write: no space left on the device"
    assert info.value.errno == errno.ENOSPC and info.value.path == str(target)
    assert list((tmp_path / "suite").iterdir()) == []


def test_numpys_short_write_is_read_as_a_full_disk(tmp_path):
    err = output_error(tmp_path / "a.npy", OSError("53248 requested and 49120 written"))
    assert err.errno == errno.ENOSPC
    assert str(err) == f"{tmp_path / 'a.npy'}: cannot write: no space left on the device (a short write: " \
                       "53248 requested and 49120 written)"


def test_an_output_that_is_a_file_or_lies_inside_one_is_refused_naming_it(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(OutputError, match=f"^{afile} is a file, expected a folder: cannot write the results into "
                                          f"{afile} "):
        O.check_writable(afile)
    with pytest.raises(OutputError, match=f"^{afile} is a file, expected a folder: cannot write the results into "
                                          f"{afile / 'out' / '.cache'} "):
        O.check_writable(afile / "out" / ".cache")
    O.check_writable(tmp_path / "new" / "folder")   # made, probed, the probe removed
    assert list((tmp_path / "new" / "folder").iterdir()) == []


def test_stale_temporaries_go_when_no_other_run_holds_the_output_and_only_old_ones_when_one_does(tmp_path):
    suite = tmp_path / "kitti_depth"
    (suite / "predictions").mkdir(parents=True)
    keep = [suite / "table.md", suite / "a.tmp", suite / "predictions" / ".x.npz.damaged"]
    fresh, old = suite / TEMP, suite / "predictions" / ".000000_10.npy.zz99yy88.tmp"
    for p in (*keep, fresh, old):
        p.write_text("x")
    _age(old, O.STALE_TEMP_AGE_S + 60)
    now = time.time() + 1
    assert O.remove_stale_temporaries([suite], now, alone=False) == [old]      # another run writes: only the old one
    assert fresh.exists()
    assert O.remove_stale_temporaries([suite], now, alone=True) == [fresh]     # alone: every one older than the run
    assert all(p.exists() for p in keep)
    later = suite / ".results.csv.abcdefgh.tmp"
    later.write_text("x")
    _age(later, -60)   # written after this run started: not this rule's to remove
    assert O.remove_stale_temporaries([suite], now, alone=True) == []


def test_a_session_removes_leftovers_unless_another_run_holds_the_lock(tmp_path):
    import fcntl

    out = tmp_path / "out"
    (out / ".cache").mkdir(parents=True)
    left = out / "kitti_depth" / TEMP
    left.parent.mkdir()
    left.write_text("x")
    other = os.open(out / ".cache" / O.LOCK_NAME, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(other, fcntl.LOCK_SH)          # another run of the same OUT is going on
        with O.output_session(out, ["kitti_depth"]):
            assert left.exists()
    finally:
        os.close(other)
    said = []
    with O.output_session(out, ["kitti_depth"], said.append):
        assert not left.exists()
        left.write_text("x")                       # a write of this very run in progress
        with O.output_session(out, ["kitti_depth"]):   # run_suite inside the CLI's session: no second clean
            assert left.exists()
    assert said == [f"removed 1 temporary file(s) an interrupted run left (first: {left})"]


def test_run_suite_checks_the_output_before_it_creates_a_model(depth_data, tmp_path, monkeypatch):
    import sfmbench.runner.run as run_module

    data, _ = depth_data
    afile = tmp_path / "afile"
    afile.write_text("x")
    monkeypatch.setattr(run_module, "create_model", lambda *a, **k: pytest.fail("a model was created"))
    suite = replace(SUITES["kitti_depth"], methods=(MethodSpec("const_ten", scale=ScaleProtocol.METRIC),))
    with pytest.raises(OutputError, match=f"{afile} is a file"):
        run_suite(suite, SMOKE, out=afile / "out", datasets=data, progress=False, log=lambda m: None)


def test_help_lists_the_exit_statuses(capsys):
    from sfmbench.cli.main import main

    for argv in (["--help"], ["run", "--help"]):
        with pytest.raises(SystemExit):
            main(argv)
        text = " ".join(capsys.readouterr().out.split())
        assert "exit status: 0 = every table row is ok" in text and "3 = the tables were written but some row" in text
        assert "2 = bad input or usage" in text and "130 = interrupted" in text


# --- the thread count in the cache key ---------------------------------------------------------

def test_the_thread_count_keys_the_rows_whose_predictions_depend_on_it(depth_data, tmp_path):
    import torch

    from sfmbench.baselines.floors import ConstDepth
    from sfmbench.models.sfmnet.method import SfMNetStereo
    from sfmbench.runner.threads import threads_change_results

    assert threads_change_results(SfMNetStereo) and not threads_change_results(ConstDepth)
    data, gt_dir = depth_data
    suite = replace(SUITES["kitti_depth"], methods=(
        MethodSpec("oracle_depth", config={"gt_dir": str(gt_dir)}, supervision=frozenset({Supervision.NONE}),
                   scale=ScaleProtocol.METRIC),
        MethodSpec("const_ten", scale=ScaleProtocol.METRIC)))   # learns, declares nothing: keyed
    out, before = tmp_path / "out", torch.get_num_threads()
    try:
        runs = []
        for threads in (1, 2):
            torch.set_num_threads(threads)
            runs.append(run_suite(suite, SMOKE, out=out, datasets=data, progress=False, log=lambda m: None))
            write_suite_outputs(runs[-1], figures=False)
    finally:
        torch.set_num_threads(before)
    rows = [{r.spec.model: r for r in run.rows} for run in runs]
    assert all(e.cached for e in rows[1]["oracle_depth"].entries)
    assert not any(e.cached for e in rows[1]["const_ten"].entries)
    assert (rows[0]["const_ten"].threads, rows[1]["const_ten"].threads, rows[1]["oracle_depth"].threads) == (1, 2, None)
    manifest = json.loads((out / "kitti_depth" / "manifest.json").read_text())
    assert {r["model"]: r["torch_threads"] for r in manifest["rows"]} == {"oracle_depth": None, "const_ten": 2}


# --- a row's status from its scoring -----------------------------------------------------------

def _unreadable_after_first_read(frame: Frame, path: str):
    """A frame loader that answers once (the fingerprint of data given in code reads every frame),
    then fails as a truncated file does (when the method reads the frame)."""
    calls = []

    def load():
        calls.append(1)
        if len(calls) > 1:
            raise DatasetError(f"{path}: cannot decode image (image file is truncated)")
        return frame
    return load


def test_test_data_that_cannot_be_read_or_has_no_valid_ground_truth_makes_the_row_partial_and_is_named(
        depth_data, tmp_path):
    data, gt_dir = depth_data
    s12, s15 = sorted(data["kitti_stereo_2012"], key=lambda s: s.name), data["kitti_stereo_2015"]
    zero = s12[0].frames[0]
    s12[0] = replace(s12[0], frames=[replace(zero, depth=np.zeros_like(zero.depth)), *s12[0].frames[1:]])
    lazy = sorted(s15, key=lambda s: s.name)[1]
    names = [f.name for f in lazy.frames]
    loaders = [_unreadable_after_first_read(lazy.frames[0], "image_2/000001_10.png")] + \
        [lambda f=f: f for f in lazy.frames[1:]]
    s15 = [s for s in s15 if s is not lazy] + [replace(lazy, frames=LazyFrames(loaders, names),
                                                        meta={"frames_with_depth": (names[0],)})]
    data = {**data, "kitti_stereo_2012": s12, "kitti_stereo_2015": s15}
    suite = replace(SUITES["kitti_depth"], methods=(MethodSpec("const_ten", scale=ScaleProtocol.METRIC),))
    out = tmp_path / "out"
    result = run_suite(suite, SMOKE, out=out, datasets=data, progress=False, log=lambda m: None)
    write_suite_outputs(result, figures=False)
    row = result.rows[0]
    assert (row.status, row.frames_failed, row.frames_expected) == ("partial", 2, 4)   # smoke: 2 sequences a dataset
    table = (out / "kitti_depth" / "table.md").read_text()
    line = next(ln for ln in table.splitlines() if ln.startswith("| const_ten"))
    assert line.rstrip().endswith("| partial: 2 of 4 frames failed [1] |"), line   # the row has no other note
    assert ("\n1. first failure: kitti_stereo_2012/000000/000000: 000000/000000: no valid ground-truth depth (no "
            "pixel finite and within 0.001..80 m; an all-zero disparity map?): not scored\n") in table
    assert "Input errors (test data that could not be read" in table
    # the frame of the zero map (named), the sequence whose image the method could not read
    assert "- `const_ten` on kitti_stereo_2012: 000000/000000: 000000/000000: no valid ground-truth depth" in table
    assert "- `const_ten` on kitti_stereo_2015: 000001: DatasetError: image_2/000001_10.png: cannot decode" in table
    assert "Failed sequences" not in table   # neither is the method's result
    # the cells average the two frames that were scored
    si = [r for r in result.records if r.metric == "si_log_rmse"]
    assert sorted((r.dataset, r.sequence) for r in si) == [("kitti_stereo_2012", "000001"), ("kitti_stereo_2015", "000000")]


def test_a_method_that_fails_on_a_sequence_is_its_rows_result_not_an_input_error(depth_data, tmp_path, monkeypatch):
    data, gt_dir = depth_data
    fail = tmp_path / "fail.txt"
    fail.write_text("kitti_stereo_2012/000001\n")
    monkeypatch.setenv("SFMBENCH_TEST_FAIL_FILE", str(fail))
    suite = replace(SUITES["kitti_depth"], methods=(MethodSpec("flaky", scale=ScaleProtocol.MEDIAN),))
    out = tmp_path / "out"
    result = run_suite(suite, SMOKE, out=out, datasets=data, progress=False, log=lambda m: None)
    write_suite_outputs(result, figures=False)
    assert (result.rows[0].status, result.rows[0].frames_failed, result.rows[0].frames_expected) == ("partial", 1, 4)
    table = (out / "kitti_depth" / "table.md").read_text()
    assert "Failed sequences (the method's result):" in table and "Input errors" not in table
    assert "| partial: 1 of 4 frames failed [1] |" in table
    assert "\n1. first failure: kitti_stereo_2012/000001: RuntimeError: flaky fails on 000001\n" in table
