"""Long work is honest and Ctrl-C ends it, in subprocesses as a user runs them.

* ``sfmbench train`` for endless steps: without a terminal and without ``--yes`` it stops after
  the first timed steps with exit 2 and the estimate; with ``--yes`` it trains, and SIGINT ends
  it within :data:`INTERRUPT_BOUND_S` with exit 130, the CLI's message and no traceback.
* ``sfmbench run --suite kitti_depth --profile paper --yes`` (paper-sized SfM-Net, 100000 steps)
  on the tiny built-in scenes: the same, and the rows done stay cached and a rerun reads them
  back. In-process, the runner hands the estimate to ``confirm`` and a refusal stops the run.
* SIGINT during COLMAP's exhaustive matching (which pycolmap does not interrupt itself) ends
  the run within the same bound and leaves no matcher behind.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

#: The behaviour asked for: any stage ends within this many seconds of SIGINT (a paper-sized
#: training step, the longest stretch that cannot be interrupted here, is well below it).
INTERRUPT_BOUND_S = 5.0
#: Give up waiting for a subprocess's marker after this long (it failed to get there).
MARKER_TIMEOUT_S = 120.0
INTERRUPTED = "sfmbench: interrupted; finished results are kept and a rerun resumes"


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory) -> Path:
    synth = pytest.importorskip("sfmbench.data.synth")
    root = tmp_path_factory.mktemp("tiny")
    synth.write_all(root, preset="tiny", seed=0, formats=["kitti_raw", "kitti_stereo_2012", "kitti_stereo_2015"])
    return root


def _run_args(root: Path, out: Path, models: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", "sfmbench", "run", "--suite", "kitti_depth", "--profile", "paper",
            "--data-root", str(root), "--models", models, "--out", str(out), "--no-figures", *extra]


def _cache(out: Path) -> dict[str, float]:
    """Every file of the result cache with its modification time."""
    folder = out / ".cache" / "predictions"
    return {p.name: p.stat().st_mtime for p in folder.iterdir()} if folder.is_dir() else {}


def _sigint_now(proc: subprocess.Popen) -> tuple[str, float]:
    """Send SIGINT; return (the rest of stderr, seconds from SIGINT to exit)."""
    proc.send_signal(signal.SIGINT)
    sent = time.monotonic()
    try:
        _, err = proc.communicate(timeout=MARKER_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    return err, time.monotonic() - sent


def _sigint_after_line(proc: subprocess.Popen, marker: str, delay: float = 0.0) -> tuple[str, float]:
    """Read stderr up to the first line holding ``marker`` (or its end), wait ``delay`` seconds,
    then :func:`_sigint_now`."""
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if marker in line:
            break
    time.sleep(delay)
    err, seconds = _sigint_now(proc)
    return "".join(lines) + err, seconds


#: Steps no CPU trains within the hour that needs confirmation (the estimate is measured).
ENDLESS_STEPS = 10_000_000
#: SIGINT this long after training has started (the estimate is printed), to land inside a step.
INTO_TRAINING_S = 0.5


def _train_args(root: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "sfmbench", "train", "--dataset", "kitti_raw", "--data-root", str(root / "kitti_raw"),
            "--variant", "stereo", "--steps", str(ENDLESS_STEPS), "--out", str(out), "--threads", "2", *extra]


def test_train_estimate_refusal_and_sigint(tiny_root, tmp_path):
    out = tmp_path / "run"
    # no terminal, no --yes: stops once the first steps are measured, with the estimate
    refused = subprocess.run(_train_args(tiny_root, out), stdin=subprocess.DEVNULL, capture_output=True, text=True,
                             timeout=MARKER_TIMEOUT_S)
    assert refused.returncode == 2, refused.stderr
    assert f"sfmnet stereo: {ENDLESS_STEPS} steps at " in refused.stderr
    assert "s/step (median of 3 steps measured on cpu)" in refused.stderr
    assert "were not confirmed" in refused.stderr and "--yes" in refused.stderr
    assert "Traceback" not in refused.stderr and not (out / "checkpoint.pt").exists()
    # --yes: trains on; SIGINT inside a step
    proc = subprocess.Popen(_train_args(tiny_root, out, "--yes"), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    err, seconds = _sigint_after_line(proc, "s/step", delay=INTO_TRAINING_S)
    assert proc.returncode == 130, err
    assert seconds < INTERRUPT_BOUND_S, (seconds, err)
    assert INTERRUPTED in err and "Traceback" not in err
    assert not list(out.rglob("*.tmp"))   # no half-written checkpoint


def test_paper_profile_sigint_in_training_then_resume(tiny_root, tmp_path):
    """The probe's case: `sfmbench run --profile paper --yes` on a CPU, interrupted while it trains."""
    out = tmp_path / "out"
    proc = subprocess.Popen(_run_args(tiny_root, out, "const_depth,sfmnet_stereo", "--yes"), stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err, seconds = _sigint_after_line(proc, "s/step", delay=INTO_TRAINING_S)
    assert proc.returncode == 130, err
    assert seconds < INTERRUPT_BOUND_S, (seconds, err)
    assert "sfmnet stereo: 100000 steps at " in err
    assert INTERRUPTED in err and "Traceback" not in err
    done = _cache(out)
    assert done, "const_depth, the row before, is cached"
    assert not list(out.rglob("*.tmp")) and not list(out.rglob("checkpoint.pt"))  # none before the first one is due
    assert not (out / "kitti_depth" / "results.csv").exists()
    # a rerun of the finished row reads it back from the cache and writes the table
    rerun = subprocess.run(_run_args(tiny_root, out, "const_depth"), stdin=subprocess.DEVNULL, capture_output=True,
                           text=True, timeout=MARKER_TIMEOUT_S)
    assert rerun.returncode == 0, rerun.stderr
    assert _cache(out) == done and (out / "kitti_depth" / "table.md").is_file()


def test_the_runner_hands_the_estimate_to_confirm_and_a_refusal_stops_the_run(tiny_root, tmp_path):
    from sfmbench.longwork import TIMED_STEPS, RunDeclined
    from sfmbench.runner import run_suite
    from sfmbench.suites import PROFILES, SUITES

    asked = []
    with pytest.raises(RunDeclined):
        run_suite(SUITES["kitti_depth"], PROFILES["smoke"], out=tmp_path, data_root=tiny_root,
                  models=["const_depth", "sfmnet_stereo", "layout_prior"], progress=False, log=lambda m: None,
                  confirm=lambda est: asked.append(est) and False)
    assert [(e.label, e.done) for e in asked] == [("sfmnet stereo", TIMED_STEPS)]   # the rows after it never ran


COLMAP_DRIVER = textwrap.dedent('''
    """A COLMAP row through the runner on textured frames that take a while to match
    exhaustively; an interrupt ends it as the CLI does."""
    import sys
    import cv2
    import numpy as np
    from sfmbench.runner import run_suite
    from sfmbench.suites import PROFILES, SUITES
    from sfmbench.types import Frame, Intrinsics, Sequence

    H, W, N = 300, 400, 12
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (2 * H, 2 * W, 3)).astype(np.float32), (0, 0), 1.0)
    texture = cv2.normalize(texture, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    frames = []
    for i in range(N):
        warp = cv2.getRotationMatrix2D((W, H), 0.3 * i, 1.0 + 0.004 * i)
        warp[0, 2] += 2 * i
        image = cv2.warpAffine(texture, warp, (2 * W, 2 * H))[H // 2: H // 2 + H, W // 2: W // 2 + W]
        pose = np.eye(4)
        pose[0, 3] = 0.1 * i
        frames.append(Frame(image=np.ascontiguousarray(image), name=f"{i:06d}", timestamp=0.1 * i,
                            world_from_cam=pose))
    seq = Sequence("texture", Intrinsics(300.0, 300.0, W / 2 - 0.5, H / 2 - 0.5, W, H), frames, dataset="tum_rgbd")
    try:
        run_suite(SUITES["tum_pose"], PROFILES["default"], out=sys.argv[1], datasets={"tum_rgbd": [seq]},
                  models=["colmap"], progress=False)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
''')


def _processes_naming(text: str) -> list[int]:
    """Ids of the processes whose command line holds ``text`` (a unique path of this test)."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and text in (proc / "cmdline").read_bytes().decode(errors="replace"):
                found.append(int(proc.name))
        except OSError:
            continue
    return found


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the matcher's process")
def test_sigint_during_colmap_exhaustive_matching(tmp_path):
    pytest.importorskip("pycolmap")
    driver = tmp_path / "driver.py"
    driver.write_text(COLMAP_DRIVER, encoding="utf-8")
    out, work = tmp_path / "out", tmp_path / "tmp"   # COLMAP works in a temporary folder under TMPDIR
    work.mkdir()
    proc = subprocess.Popen([sys.executable, str(driver), str(out)], env={**os.environ, "TMPDIR": str(work)},
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def matching() -> bool:
        return any("Feature matching & geometric verification" in p.read_text(errors="replace")
                   for p in work.rglob("colmap.log"))

    deadline = time.monotonic() + MARKER_TIMEOUT_S
    while not matching() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    time.sleep(1.0)   # inside the matching, which takes several seconds on these frames
    err, seconds = _sigint_now(proc)
    assert proc.returncode == 130, err
    assert seconds < INTERRUPT_BOUND_S, (seconds, err)
    assert "Traceback" not in err
    assert not _processes_naming(str(work)), "the matcher's process was left running"
    assert _cache(out) == {}, "no entry of the interrupted row"


def test_a_stale_database_and_its_sqlite_files_are_removed(tmp_path):
    from sfmbench.baselines.colmap import SQLITE_SIDE_FILES, remove_stale_database

    db = tmp_path / "database.db"
    for path in (db, *(tmp_path / f"database.db{s}" for s in SQLITE_SIDE_FILES), tmp_path / "images.db-wal"):
        path.write_bytes(b"x")
    remove_stale_database(db)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["images.db-wal"]
    remove_stale_database(db)  # nothing left to remove
