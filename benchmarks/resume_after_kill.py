"""kill -9 at random moments of ``sfmbench run --suite all --profile smoke``, then the same command
again: are the CSVs byte-identical to an uninterrupted run's, and is no temporary file left?

    python benchmarks/resume_after_kill.py --kills 20 [--seed 0] [--work DIR] [--keep]

A clean run first (it also generates the built-in tiny scenes into WORK/scenes), which writes F
files into its OUT. Then per trial: start the command into a fresh OUT and ``SIGKILL`` its
process group as soon as its OUT holds k files, k drawn uniformly (seeded) from 0..F-1 (a point
in the run's progress: on a shared machine a delay in seconds lands anywhere, or after the end),
count the temporary files left, rerun to completion, and compare every suite's ``results.csv``,
``table.csv`` and ``table.md`` with the clean run's. Prints one line a trial and a summary;
exits 1 if any trial differs, leaves a temporary file or exits otherwise than the clean run.
"""
from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sfmbench.io.atomic import is_temporary
from sfmbench.runner.output import PROBE_NAME

SUITES = ("kitti_depth", "tum_pose", "moseg_iou", "kitti_odometry")
CSVS = ("results.csv", "table.csv", "table.md")
#: A killed run is given this long to be reaped before the next step.
REAP_S = 30
#: How often a trial counts the files of its OUT.
POLL_S = 0.02
REMOVED = re.compile(r"removed (\d+) temporary file\(s\)")


def command(out: Path) -> list[str]:
    return [sys.executable, "-m", "sfmbench", "run", "--suite", "all", "--profile", "smoke", "--out", str(out),
            "--no-progress"]


def run(out: Path, env: dict) -> tuple[int, float, str]:
    t0 = time.perf_counter()
    res = subprocess.run(command(out), env=env, capture_output=True, text=True)
    return res.returncode, time.perf_counter() - t0, res.stderr


def count_files(out: Path) -> int:
    return sum(len(files) for _, _, files in os.walk(out))


def run_killed(out: Path, env: dict, at_files: int) -> tuple[int | None, float]:
    """Start the command, SIGKILL its process group once ``out`` holds ``at_files`` files:
    (its exit status if it finished first, else None; seconds it ran)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(command(out), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    while proc.poll() is None:
        if count_files(out) >= at_files:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=REAP_S)
            return None, time.perf_counter() - t0
        time.sleep(POLL_S)
    return proc.returncode, time.perf_counter() - t0


def leftovers(out: Path) -> list[Path]:
    return [p for p in out.rglob("*") if p.is_file() and (is_temporary(p.name) or p.name == PROBE_NAME)]


def differing(out: Path, ref: Path) -> list[str]:
    bad = []
    for suite in SUITES:
        for name in CSVS:
            a, b = out / suite / name, ref / suite / name
            if not a.is_file() or a.read_bytes() != b.read_bytes():
                bad.append(f"{suite}/{name}")
    return bad


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--work", type=Path, default=None, help="working folder (default: a temporary one)")
    ap.add_argument("--keep", action="store_true", help="keep the working folder")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="sfmbench-kill-"))
    work.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "SFMBENCH_CACHE": str(work / "scenes")}
    rng = random.Random(args.seed)
    try:
        ref = work / "clean"
        rc_ref, t_ref, _ = run(ref, env)
        n_files = count_files(ref)
        print(f"clean run: exit {rc_ref} in {t_ref:.1f} s (scenes generated first), {n_files} files in its OUT")
        ok = True
        n_identical = n_clean = n_killed = n_left = 0
        for i in range(args.kills):
            at = rng.randrange(n_files)
            out = work / f"trial-{i:02d}"
            status, ran = run_killed(out, env, at)
            left = leftovers(out)
            n_left += bool(left)
            rc, t_rerun, err = run(out, env)
            removed = sum(int(m) for m in REMOVED.findall(err))
            after = leftovers(out)
            bad = differing(out, ref)
            n_killed += status is None
            n_identical += not bad
            n_clean += not after
            ok &= not bad and not after and rc == rc_ref
            killed = f"killed after {ran:5.1f} s" if status is None else f"finished first (exit {status})"
            print(f"trial {i:2d}: kill at file {at:3d} of {n_files}: {killed}; {len(left)} temporary file(s) left; "
                  f"rerun exit {rc} in {t_rerun:4.1f} s, removed {removed}; after it {len(after)} left; "
                  f"CSVs {'identical' if not bad else 'DIFFER: ' + ', '.join(bad)}")
            if not args.keep:
                shutil.rmtree(out)
        print(f"summary: {args.kills} trials ({n_killed} killed before the end, {n_left} leaving a temporary file), "
              f"{n_identical} byte-identical to the clean run, {n_clean} without a temporary file after the rerun")
        return 0 if ok else 1
    finally:
        if not args.keep and args.work is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
