"""`sfmbench run` killed inside an atomic write, or on a disk that fills up, in subprocesses
(tests/harness/write_faults.py puts the fault into the writes): the rerun removes what was left
and writes the CSVs of a run that was never interrupted; a full disk is an error naming the file
(exit 2), not a traceback, and stops the run at the first write that fails."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from sfmbench.io.atomic import is_temporary
from sfmbench.runner.output import is_probe

DRIVER = Path(__file__).with_name("write_faults.py")
ARGS = ("run", "--suite", "kitti_depth", "--profile", "smoke", "--models", "const_depth,layout_prior,opencv_sgbm",
        "--no-progress", "--no-figures")
CSVS = ("results.csv", "table.csv", "table.md")


def _run(out: Path, env: dict, **faults: object) -> subprocess.CompletedProcess:
    env = {**env, "SFMBENCH_FAULT_UNDER": str(out), **{f"SFMBENCH_FAULT_{k.upper()}": str(v) for k, v in faults.items()}}
    return subprocess.run([sys.executable, str(DRIVER), *ARGS, "--out", str(out)], env=env, capture_output=True,
                          text=True, timeout=120)


def _leftovers(out: Path) -> list[Path]:
    return [p for p in out.rglob("*") if p.is_file() and (is_temporary(p.name) or is_probe(p.name))]


@pytest.fixture
def clean_run(synth_cache, tmp_path):
    """(environment, the clean run's folder, the paths of its atomic writes in order)."""
    env = {**os.environ, "SFMBENCH_CACHE": str(synth_cache)}
    log = tmp_path / "writes.txt"
    res = _run(tmp_path / "clean", env, log=log)
    assert res.returncode == 0, res.stderr
    return env, tmp_path / "clean", [Path(p) for p in log.read_text().splitlines()]


def _index(writes: list[Path], clean: Path, predicate) -> int:
    """The 1-based number of the first write of the clean run that ``predicate`` accepts (relative path)."""
    return next(i for i, p in enumerate(writes, start=1) if predicate(p.relative_to(clean).as_posix()))


def test_kill_inside_atomic_writes_then_rerun_leaves_no_temporary_and_the_csvs_of_a_clean_run(clean_run, tmp_path):
    env, clean, writes = clean_run
    points = {   # inside the write, after its temporary file was written, before the rename
        "a cache entry's arrays": _index(writes, clean, lambda p: p.startswith(".cache/predictions/") and p.endswith(".npz")) + 2,
        "a depth export": _index(writes, clean, lambda p: p.endswith(".npy")) + 1,
        "results.csv": _index(writes, clean, lambda p: p.endswith("results.csv")),
        "table.md": _index(writes, clean, lambda p: p.endswith("table.md")),
    }
    for what, k in points.items():
        out = tmp_path / f"killed-{k}"
        killed = _run(out, env, kill_at=k)
        assert killed.returncode == -signal.SIGKILL, (what, killed.stderr)
        left = _leftovers(out)
        assert len(left) == 1 and left[0].name.startswith(f".{writes[k - 1].name}."), (what, left)
        res = _run(out, env)
        assert res.returncode == 0, (what, res.stderr)
        assert "removed 1 temporary file(s) an interrupted run left" in res.stderr, what
        assert not _leftovers(out), what
        for name in CSVS:
            assert (out / "kitti_depth" / name).read_bytes() == (clean / "kitti_depth" / name).read_bytes(), (what, name)


def test_a_full_disk_stops_the_run_naming_the_file_and_a_rerun_on_a_freed_disk_matches_a_clean_run(clean_run, tmp_path):
    env, clean, writes = clean_run
    first_entry = _index(writes, clean, lambda p: p.startswith(".cache/predictions/"))
    cases = {"the second cache entry": first_entry + 2, "table.csv": _index(writes, clean, lambda p: p.endswith("table.csv"))}
    for what, k in cases.items():
        out = tmp_path / f"full-{k}"
        res = _run(out, env, full_at=k)
        assert res.returncode == 2, (what, res.stderr)
        assert "Traceback" not in res.stderr + res.stdout, what
        failed = out / writes[k - 1].relative_to(clean)
        assert f"{failed}: cannot write: no space left on the device" in res.stderr, (what, res.stderr)
        assert "rerun the same command: finished results are kept" in res.stderr
        assert not _leftovers(out), what
        stored = sorted((out / ".cache" / "predictions").glob("*.json"))
        if what == "the second cache entry":   # stopped at the first failed write: nothing computed after it
            assert len(stored) == 1 and "fitting layout_prior" not in res.stderr, res.stderr
        res = _run(out, env)
        assert res.returncode == 0, (what, res.stderr)
        for name in CSVS:
            assert (out / "kitti_depth" / name).read_bytes() == (clean / "kitti_depth" / name).read_bytes(), (what, name)


def test_a_real_small_file_system_that_fills_up_then_is_enlarged(clean_run, tmp_path):
    """The same on a real tmpfs of 1800 KiB (the run writes about 2.9 MB): the probe fits, the depth
    exports fill it. Needs the right to mount (root in a container that allows it)."""
    env, clean, _ = clean_run
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1800k", "tmpfs", str(disk)], capture_output=True,
                             text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({mounted.stderr.strip() or mounted.returncode}); "
                    "the fault-injection test above covers a full disk")
    try:
        out = disk / "out"
        res = _run(out, env)
        assert res.returncode == 2, res.stderr
        assert "Traceback" not in res.stderr + res.stdout
        assert f"{out}/" in res.stderr and ": cannot write: no space left on the device" in res.stderr, res.stderr
        assert not _leftovers(out)
        subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True, capture_output=True)
        res = _run(out, env)
        assert res.returncode == 0, res.stderr
        for name in CSVS:
            assert (out / "kitti_depth" / name).read_bytes() == (clean / "kitti_depth" / name).read_bytes(), name
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)
