"""Ship the weights of a finished `sfmbench run --retrain`, and re-score every shipped row.

    python benchmarks/shipped_weights.py ship RUN_DIR [RUN_DIR ...] --command "sfmbench run ..."
    python benchmarks/shipped_weights.py check [--out DIR]
    python benchmarks/shipped_weights.py timing [--suite kitti_depth] [--compare reports]

``ship`` writes each fit on built-in data into sfmbench/weights/ in half precision, re-scores it,
and keeps full precision for a checkpoint whose half-precision figures differ from the trained
run's. ``check`` runs each suite with shipped weights on its full built-in test split and prints,
per row, every table cell that differs from the manifest's ``scores`` (exit status 1 if any); a
suite a checkpoint serves but was not trained in (``kitti_odometry`` shares ``kitti_depth``'s
fits) gets its figures recorded in the manifest by the first check, as measured with the weights.
``timing`` runs ``sfmbench run --suite S`` as a new user would (an empty scene cache, a new output
folder), then again warm, then with 1 and 2 torch threads, and prints the wall times and whether
every ``table.md`` / ``table.csv`` is byte-identical (and equal to ``--compare``'s).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path


def record(shipped, suite: str, scores: dict) -> None:
    """Add ``suite``'s figures, measured with the shipped weights, to its manifest."""
    import json

    from sfmbench.io.atomic import write_json

    manifest = json.loads(shipped.path.with_suffix(".json").read_text())
    manifest["scores"][suite] = scores
    manifest.setdefault("scores_measured_with_shipped_weights", []).append(suite)
    write_json(shipped.path.with_suffix(".json"), manifest)
    print(f"{shipped.path.stem}: {suite} figures recorded from the shipped weights")


def rescore(out: Path) -> dict[str, list[str]]:
    """Run every suite that has shipped rows, with those rows only, into ``out``; per shipped
    checkpoint, the cells that differ from its manifest."""
    from sfmbench.report import write_suite_outputs
    from sfmbench.runner import run_suite
    from sfmbench.runner import shipped as SH
    from sfmbench.suites import PROFILES, SUITES

    index = SH.load_index()
    bad: dict[str, list[str]] = {}
    for suite in sorted({s for x in index for s in x.manifest["suites"]}):
        rows = sorted({x.manifest["row"] for x in index if suite in x.manifest["suites"]})
        run = run_suite(SUITES[suite], PROFILES["default"], out=out, models=rows, progress=False, log=lambda m: None)
        write_suite_outputs(run, figures=False)
        for x in index:
            if suite in x.manifest["suites"]:
                got = SH.row_scores(out, suite, x.manifest["row"], x.manifest["fit"].get("sequence"))
                if suite not in x.manifest["scores"]:   # a suite it serves without having been trained in
                    record(x, suite, got)
                    continue
                want = x.manifest["scores"][suite]
                diff = [f"{suite} {k}: manifest {want.get(k)}, now {got.get(k)}" for k in sorted(want.keys() | got.keys())
                        if want.get(k) != got.get(k)]
                bad.setdefault(x.path.stem, []).extend(diff)
    return bad


def timing(suite: str, compare: Path | None) -> int:
    """Wall seconds of fresh and warm runs, and byte-identity of their tables (see the docstring)."""
    import os
    import subprocess
    import time

    tmp = Path(tempfile.mkdtemp(prefix="shipped_timing_"))
    runs = {"fresh": ("fresh", None), "warm": ("fresh", None), "1 thread": ("t1", "1"), "2 threads": ("t2", "2")}
    tables: dict[str, dict[str, bytes]] = {}
    for label, (out, threads) in runs.items():
        env = {**os.environ, "SFMBENCH_CACHE": str(tmp / "cache")}
        if threads:
            env["OMP_NUM_THREADS"] = threads
        t0 = time.perf_counter()
        rc = subprocess.run([sys.executable, "-m", "sfmbench", "run", "--suite", suite, "--out", str(tmp / out),
                             "--no-progress"], env=env, stdout=subprocess.DEVNULL).returncode
        print(f"{label}: {time.perf_counter() - t0:.1f} s (exit {rc})", flush=True)
        tables[label] = {p.relative_to(tmp / out).as_posix(): p.read_bytes()
                         for p in sorted((tmp / out).glob("*/table.*"))}
    if compare is not None:
        tables["committed"] = {p.relative_to(compare).as_posix(): p.read_bytes()
                               for p in sorted(compare.glob("*/table.*")) if p.parent.name in {k.split("/")[0] for k in tables["fresh"]}}
    same = all(t == tables["fresh"] for t in tables.values())
    print(f"tables byte-identical across {', '.join(tables)}: {same}")
    return 0 if same else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("ship")
    s.add_argument("runs", nargs="+", type=Path)
    s.add_argument("--command", required=True,
                   help="the command that trained them, for the manifests ({suite}: the suite of the run)")
    c = sub.add_parser("check")
    c.add_argument("--out", type=Path, default=None, help="where to run the suites (default: a temporary folder)")
    t = sub.add_parser("timing")
    t.add_argument("--suite", default="kitti_depth")
    t.add_argument("--compare", type=Path, default=None, help="a folder of committed tables, e.g. reports")
    args = p.parse_args(argv)
    if args.cmd == "timing":
        return timing(args.suite, args.compare)
    from sfmbench.runner import shipped as SH

    out = args.out if args.cmd == "check" and args.out else Path(tempfile.mkdtemp(prefix="shipped_check_"))
    if args.cmd == "ship":
        written = SH.ship(args.runs, args.command, half=True)
        print(f"shipped {len(written)} checkpoints in half precision; re-scoring them")
        moved = {name for name, diff in rescore(out).items() if diff}
        if moved:
            print(f"full precision for {', '.join(sorted(moved))} (half precision moved a figure)")
            SH.ship(args.runs, args.command, half=False, only=moved)
    bad = rescore(out / "final")
    for name, diff in sorted(bad.items()):
        print(f"{name}: {'ok' if not diff else 'DIFFERS'}")
        for line in diff:
            print(f"    {line}")
    return 1 if any(bad.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
