"""Units side by side (``sfmbench run --jobs N``, ``--scheduler ADDRESS``): the tables equal a serial
run's byte for byte, a worker killed in the middle of a unit costs that unit only, and two clients
on one ``--out`` compute each entry once.

The runs use the ``smoke`` profile of ``kitti_depth`` with three rows: ``const_depth`` (a fit
unit on the training split, then its predictions), ``opencv_vo`` (classical), and ``slow_depth``,
a plugin made here that logs ``start``/``end`` with its process id for each sequence it predicts
and sleeps as long as a file says (so that a test can kill the worker while it predicts). A real
``distributed.LocalCluster`` with 2 worker processes serves the ``--scheduler`` tests.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from sfmbench.cli.main import main as cli

MODULE = "sfmbench_paralleltest_mod"
ROWS = "slow_depth,const_depth,opencv_vo"
CSVS = ("results.csv", "table.csv", "table.md")
SOURCE = textwrap.dedent('''
    """Test plugin for sfmbench's parallel runs (tests/harness/test_parallel.py)."""
    import os
    import time
    from pathlib import Path

    import numpy as np

    from sfmbench.models.base import Method
    from sfmbench.types import Capability, Prediction


    def _say(what, sequence):
        with open(os.environ["SFMBENCH_TEST_UNIT_LOG"], "a") as fh:
            fh.write(f"{what} {os.getpid()} {sequence.dataset}/{sequence.name}\\n")


    class SlowDepth(Method):
        name = "slow_depth"
        capabilities = frozenset({Capability.DEPTH})

        def predict(self, sequence, ctx):
            _say("start", sequence)
            sleep = Path(os.environ["SFMBENCH_TEST_SLEEP_FILE"])
            time.sleep(float(sleep.read_text()) if sleep.is_file() else 0.0)
            h, w = sequence.intrinsics.height, sequence.intrinsics.width
            out = [Prediction(depth=np.full((h, w), 4.0 + i, np.float32) + np.arange(w, dtype=np.float32) / w)
                   for i in range(len(sequence.frames))]
            _say("end", sequence)
            return out
''')


@pytest.fixture(scope="module")
def env(tmp_path_factory, synth_cache):
    """The plugin on sys.path and PYTHONPATH, the scene cache, the unit log and sleep file, set
    before any worker process starts (they inherit them)."""
    site = tmp_path_factory.mktemp("parallel-site")
    (site / f"{MODULE}.py").write_text(SOURCE, encoding="utf-8")
    dist = site / "sfmbench_paralleltest-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: sfmbench-paralleltest\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[sfmbench.models]\nslow_depth = {MODULE}:SlowDepth\n")
    work = tmp_path_factory.mktemp("parallel-work")
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(site))
    mp.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(site), os.environ.get("PYTHONPATH", "")) if p))
    mp.setenv("SFMBENCH_CACHE", str(synth_cache))
    mp.setenv("SFMBENCH_TEST_UNIT_LOG", str(work / "units.log"))
    mp.setenv("SFMBENCH_TEST_SLEEP_FILE", str(work / "sleep.txt"))
    yield work
    mp.undo()
    sys.modules.pop(MODULE, None)


def _args(out: Path, *extra: str) -> list[str]:
    return ["run", "--suite", "kitti_depth", "--profile", "smoke", "--models", ROWS, "--out", str(out),
            "--no-figures", *extra]


def _log(env: Path) -> list[tuple[str, int, str]]:
    path = env / "units.log"
    lines = path.read_text().split("\n") if path.is_file() else []
    return [(w, int(p), s) for w, p, s in (line.split() for line in lines if line)]


def _assert_same_tables(out: Path, ref: Path) -> None:
    for name in CSVS:
        assert (out / "kitti_depth" / name).read_bytes() == (ref / "kitti_depth" / name).read_bytes(), name


@pytest.fixture(scope="module")
def serial(env, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    assert cli(_args(out, "--no-progress")) == 0
    return out


@pytest.fixture(scope="module")
def cluster(env):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c, \
            Client(c, set_as_default=False) as client:
        yield c, client


@pytest.mark.slow
def test_jobs_2_writes_the_serial_tables(env, serial, tmp_path, capfd):
    (env / "sleep.txt").write_text("0")
    out = tmp_path / "out"
    assert cli(_args(out, "--jobs", "2")) == 0
    _assert_same_tables(out, serial)
    err = capfd.readouterr().err
    assert "[kitti_depth] 1/" in err and "fit of const_depth: ok" in err   # one line a unit, not a terminal
    from sfmbench.runner.threads import threads_per_worker

    threads = json.loads((out / "kitti_depth" / "manifest.json").read_text())["threads"]
    assert threads["jobs"] == 2 and threads["scheduler"] == "LocalCluster"
    assert threads["threads_per_worker"] == threads_per_worker(2)


@pytest.mark.slow
def test_scheduler_writes_the_serial_tables_and_a_rerun_computes_nothing(env, serial, cluster, tmp_path):
    (env / "sleep.txt").write_text("0")
    address = cluster[0].scheduler_address
    out = tmp_path / "out"
    assert cli(_args(out, "--scheduler", address, "--no-progress")) == 0
    _assert_same_tables(out, serial)
    before = len(_log(env))
    assert cli(_args(out, "--scheduler", address, "--no-progress")) == 0   # every entry cached: no unit
    assert len(_log(env)) == before
    _assert_same_tables(out, serial)
    manifest = json.loads((out / "kitti_depth" / "manifest.json").read_text())
    assert manifest["threads"]["scheduler"] == address and manifest["threads"]["workers"] == 2


@pytest.mark.slow
def test_a_worker_killed_in_a_unit_costs_that_unit_only(env, serial, cluster, tmp_path):
    local, client = cluster
    (env / "sleep.txt").write_text("3")
    seen = len(_log(env))
    out = tmp_path / "out"
    status: list[int] = []
    run = threading.Thread(target=lambda: status.append(cli(_args(out, "--scheduler", local.scheduler_address,
                                                                   "--no-progress"))))
    run.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(w == "start" for w, _, _ in _log(env)[seen:]):
        time.sleep(0.05)
    _, victim, unit = next(e for e in _log(env)[seen:] if e[0] == "start")
    os.kill(victim, signal.SIGKILL)   # a worker process, in the middle of predicting `unit`
    run.join(timeout=300)
    assert not run.is_alive()
    assert status == [0]
    _assert_same_tables(out, serial)
    events = _log(env)[seen:]
    assert ("end", victim, unit) not in events                              # it died in that unit
    assert any(w == "end" and s == unit and p != victim for w, p, s in events)   # which ran again elsewhere
    ended = [s for w, _, s in events if w == "end"]
    assert len(ended) == len(set(ended)) == 4   # every other unit ran once: nothing finished was lost
    client.wait_for_workers(2, timeout=60)      # the nanny restarted the killed worker
    (env / "sleep.txt").write_text("0")


@pytest.mark.slow
def test_two_clients_on_one_out_compute_each_entry_once(env, tmp_path):
    (env / "sleep.txt").write_text("1")
    seen = len(_log(env))
    out = tmp_path / "out"
    command = [sys.executable, "-m", "sfmbench", "run", "--suite", "kitti_depth", "--profile", "smoke", "--models",
               "slow_depth", "--out", str(out), "--no-figures", "--no-progress"]
    procs = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [p.communicate(timeout=300) for p in procs]
    (env / "sleep.txt").write_text("0")
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outputs]
    ended = [s for w, _, s in _log(env)[seen:] if w == "end"]
    assert len(ended) == len(set(ended)) == 4   # each (row, sequence) computed by one of the two clients
    assert not list((out / ".cache" / "locks").glob("*.lock"))   # the locks are gone with their holders


def test_an_unreachable_scheduler_is_named(env, tmp_path, monkeypatch, capsys):
    from sfmbench.runner import parallel

    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT_S", 1.0)
    assert cli(_args(tmp_path / "out", "--scheduler", "tcp://127.0.0.1:9")) == 2
    err = capsys.readouterr().err
    assert "--scheduler tcp://127.0.0.1:9: no Dask scheduler answered there" in err


@pytest.mark.parametrize("extra, message", [(("--jobs", "0"), "--jobs must be at least 1"),
                                            (("--threads", "0"), "--threads must be at least 1"),
                                            (("--jobs", "2", "--scheduler", "tcp://x:1"), "exclude each other")])
def test_bad_parallel_options_are_refused(extra, message, tmp_path, capsys):
    assert cli(_args(tmp_path / "out", *extra)) == 2
    assert message in capsys.readouterr().err


def test_a_serial_run_and_help_do_not_import_dask():
    code = ("import sys; from sfmbench.cli.main import build_parser; from sfmbench.cli.run_cmd import _execution; "
            "a = build_parser().parse_args(['run', '--suite', 'kitti_depth']); assert _execution(a) is None; "
            "print(sorted(m for m in ('dask', 'distributed') if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"


def test_units_only_run_preset_suites(tmp_path):
    from dataclasses import replace

    from sfmbench.errors import InputError
    from sfmbench.runner.parallel import Execution, SuiteJob, run_suites
    from sfmbench.suites import PROFILES, SUITES

    custom = replace(SUITES["kitti_depth"], methods=SUITES["kitti_depth"].methods[:1])
    with pytest.raises(InputError, match="not a preset"):
        run_suites([SuiteJob(custom)], PROFILES["smoke"], execution=Execution(jobs=2), out=tmp_path)


def test_a_unit_lock_waits_for_its_holder_and_is_removed(tmp_path):
    from sfmbench.runner.unit_lock import lock_path, unit_lock

    order: list[str] = []
    held = threading.Event()

    def other():
        with unit_lock(tmp_path, "abc"):
            held.set()
            time.sleep(0.3)
            order.append("other done")

    t = threading.Thread(target=other)
    t.start()
    held.wait(5)
    with unit_lock(tmp_path, "abc"):   # flock locks are per open file: a second open waits, thread or process
        order.append("this one")
    t.join()
    assert order == ["other done", "this one"]
    assert not lock_path(tmp_path, "abc").exists()
    with pytest.raises(ValueError, match="plain file name"):
        lock_path(tmp_path, "../x")


def test_unit_progress_prints_one_line_a_unit_off_a_terminal():
    import io

    from sfmbench.runner.unit_progress import UnitProgress

    stream = io.StringIO()
    bars = UnitProgress({"tum_pose": 2, "kitti_depth": 0}, stream=stream)
    bars.finished("tum_pose", "colmap on tum_rgbd/desk", "ok", 4.25, "host pid 7")
    bars.finished("tum_pose", "colmap on tum_rgbd/360", "failed: no pose", None)
    assert stream.getvalue().splitlines() == ["[tum_pose] 1/2 colmap on tum_rgbd/desk: ok in 4.2 s (host pid 7)",
                                              "[tum_pose] 2/2 colmap on tum_rgbd/360: failed: no pose"]
    with pytest.raises(KeyError, match="kitti_depth"):
        bars.finished("kitti_depth", "x", "ok", 1.0)
    quiet = io.StringIO()
    UnitProgress({"tum_pose": 1}, enabled=False, stream=quiet).finished("tum_pose", "x", "ok", 1.0)
    assert quiet.getvalue() == ""


def test_threads_per_worker_divides_the_cores():
    from sfmbench.runner.threads import thread_env, threads_per_worker

    assert [threads_per_worker(n, cores=16) for n in (1, 2, 3, 16, 32)] == [16, 8, 5, 1, 1]
    assert thread_env(3)["OMP_NUM_THREADS"] == "3" and thread_env(3)["OPENBLAS_NUM_THREADS"] == "3"
    with pytest.raises(ValueError):
        threads_per_worker(0)
