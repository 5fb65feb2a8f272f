"""Ship the weights of a finished `sfmbench run --retrain`, and re-score every shipped row.

    python benchmarks/shipped_weights.py ship RUN_DIR [RUN_DIR ...] --command "sfmbench run ..."
    python benchmarks/shipped_weights.py check [--out DIR]

``ship`` writes each fit on built-in data into sfmbench/weights/ in half precision, re-scores it,
and keeps full precision for a checkpoint whose half-precision figures differ from the trained
run's. ``check`` runs each suite with shipped weights on its full built-in test split and prints,
per row, every table cell that differs from the manifest's ``scores`` (exit status 1 if any).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path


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
                want = x.manifest["scores"].get(suite, {})
                diff = [f"{suite} {k}: manifest {want.get(k)}, now {got.get(k)}" for k in sorted(want.keys() | got.keys())
                        if want.get(k) != got.get(k)]
                bad.setdefault(x.path.stem, []).extend(diff)
    return bad


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("ship")
    s.add_argument("runs", nargs="+", type=Path)
    s.add_argument("--command", required=True, help="the command that trained them (for the manifests)")
    c = sub.add_parser("check")
    c.add_argument("--out", type=Path, default=None, help="where to run the suites (default: a temporary folder)")
    args = p.parse_args(argv)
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
