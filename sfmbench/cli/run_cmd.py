"""``sfmbench run --suite NAME``: run a suite and write its tables (thin: parse, call the library)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..errors import InputError, OutputError, SfmbenchError
from .exit_codes import EPILOG, EXIT_BAD_INPUT, EXIT_OK, EXIT_ROWS_NOT_OK

DEFAULT_OUT = "./out"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run a benchmark suite and write its tables",
        description="Run a suite (fit, predict, cache, score) and write OUT/<suite>/table.md, table.csv, "
                    "results.csv, figures/, manifest.json, trajectories/ and predictions/. Without a data "
                    "root the built-in scenes are generated once into $SFMBENCH_CACHE (~/.cache/sfmbench). "
                    "A rerun resumes from the cache in OUT/.cache. OUT is checked (written and removed a probe "
                    "file) before anything is computed. A learned row measures its first training "
                    "steps and prints the estimate (steps, s/step, total); where the rest would take over an "
                    "hour it asks first (a prompt when stdin is a terminal, else it stops with exit 2 unless "
                    "--yes). Ctrl-C (SIGINT) stops any stage within seconds with exit 130; finished results "
                    "stay cached and a rerun resumes.",
        epilog=EPILOG)
    p.add_argument("--suite", required=True, help="kitti_depth, tum_pose, moseg_iou, kitti_odometry or all")
    p.add_argument("--data-root", default=None,
                   help="folder holding the datasets (DIR/<format>/ or DIR itself); else the env vars "
                        "SFMBENCH_KITTI_RAW, SFMBENCH_KITTI_2012, SFMBENCH_KITTI_2015, SFMBENCH_TUM, "
                        "SFMBENCH_MOSEG, SFMBENCH_KITTI_ODOMETRY; else the built-in scenes")
    p.add_argument("--models", default=None, help="comma-separated model or row names (default: the suite's rows)")
    p.add_argument("--datasets", default=None,
                   help="comma-separated test datasets to run (format names such as kitti_stereo_2015, or the "
                        "table's labels); the others are skipped and the table says so (default: all)")
    p.add_argument("--sequences", default=None,
                   help="comma-separated test sequences in place of the suite's own (a sequence's name, or the "
                        "end of it after an underscore: freiburg1_xyz picks rgbd_dataset_freiburg1_xyz); each "
                        "must exist (default: the suite's, e.g. tum_pose's five freiburg1 rooms on real data)")
    p.add_argument("--results", action="append", default=[], metavar="NAME=DIR[:SCALE]",
                   help="add a row NAME scored from files in DIR (trajectories/<sequence>.tum|.kitti, "
                        "predictions/<dataset>/<frame>.npy|.png, masks/<dataset>/<frame>.npy; or a row's export "
                        "folder of an earlier run), with the scale protocol SCALE (metric, median, gt_pair, sim3; "
                        "default: DIR/sfmbench_row.json, else metric); repeatable. NAME=tum_baseline sits beside "
                        "the paper's baseline columns of tum_pose")
    p.add_argument("--data-option", action="append", default=[], metavar="FORMAT.KEY=VALUE",
                   help="a dataset loader option, repeatable: kitti_stereo_2015.calibration=monodepth|FILE, "
                        "kitti_odometry.camera=0, kitti_raw.poses=none, tum_rgbd.max_difference=0.02, ... "
                        "(`sfmbench data check --option` takes the same); recorded in the table and manifest")
    p.add_argument("--profile", default="default", help="smoke | default | paper (default: default)")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output folder (default: {DEFAULT_OUT})")
    p.add_argument("--seed", type=int, default=0, help="seed for every method (default 0)")
    p.add_argument("--device", default="cpu", help="torch device for learned methods (default cpu)")
    p.add_argument("--retrain", action="store_true", help="train learned methods from scratch (ignore shipped checkpoints)")
    p.add_argument("--weights", action="append", default=[], metavar="ROW=PATH",
                   help="evaluate the row ROW (model:variant) with the checkpoint PATH (a file, or a folder "
                        "holding checkpoint.pt as `sfmbench train --out` writes it) instead of fitting it; "
                        "a checkpoint that does not fit the row's configuration is refused; repeatable. "
                        "A folder alone gives every row whose <model>-<variant>.pt or <model>-<variant>/ "
                        "checkpoint.pt it holds")
    p.add_argument("--yes", action="store_true",
                   help="go on with fits estimated (from their first steps) at over an hour without asking")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bars (nor, where stderr is not a terminal, the progress lines of long fits)")
    p.add_argument("--no-figures", action="store_true", help="skip figures/*.png")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="run the fits and (row, sequence) predictions in N worker processes on this machine (a "
                        "Dask LocalCluster); the tables are byte-identical to --jobs 1 with the same --threads "
                        "(default 1: in this process)")
    p.add_argument("--threads", type=int, default=None, metavar="T",
                   help="CPU threads of each worker for torch, OpenCV and BLAS (default with --jobs N: the cores "
                        f"divided by N, here {_default_threads_text()}; with --scheduler: the smallest of each "
                        "worker host's cores divided by its worker processes; with neither: torch's default). The "
                        "SfM-Net rows' results depend on it (it is in their cache key and the manifest); the "
                        "classical rows' and the floors' do not")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="send the units to the Dask scheduler at ADDRESS (e.g. tcp://10.0.0.5:8786); its workers "
                        "write the cache entries into --out, which must be the same folder for them (a shared file "
                        "system), and this process writes the tables")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from ..evaluate.results_rows import parse_results_arg
    from ..runner.output import output_session
    from ..suites import get_profile, get_suites
    from ..longwork import Confirmation
    from .options import parse_data_options

    suites = get_suites(args.suite)
    results = [parse_results_arg(item) for item in args.results]
    names = [name for name, _, _ in results]
    if len(set(names)) != len(names):
        raise InputError(f"--results: each row needs its own name, got {', '.join(names)}")
    profile = get_profile(args.profile)
    models = _names(args.models)
    datasets = _names(args.datasets)
    data_options = parse_data_options(args.data_option)
    used = {r.fmt for s in suites for r in (*s.train, *s.test)}
    unused = sorted(set(data_options) - used)
    if unused:
        raise InputError(f"--data-option {', '.join(unused)}: not a dataset of {args.suite} "
                         f"(it reads {', '.join(sorted(used))})")
    if datasets:
        tested = {name for s in suites for r in s.test for name in (r.fmt, r.label)}
        unknown = [d for d in datasets if d not in tested]
        if unknown:
            raise InputError(f"--datasets {', '.join(unknown)}: no suite of {args.suite} tests it "
                             f"(test datasets: {', '.join(sorted({r.fmt for s in suites for r in s.test}))})")
        suites = [s for s in suites if any(n in (r.fmt, r.label) for r in s.test for n in datasets)]
    weights = parse_weights(args.weights, [m.label for s in suites for m in s.methods])
    execution = _execution(args)
    confirm = Confirmation(assume_yes=args.yes)   # one answer for the whole command
    with output_session(args.out, [s.name for s in suites], lambda msg: print(msg, file=sys.stderr)):
        if execution is None:
            runs = _serial_runs(args, suites, profile, models, datasets, data_options, results, confirm, weights)
        else:
            runs = _parallel_runs(args, execution, suites, profile, models, datasets, data_options, results, weights)
        return _report(args, suites, runs)


def _default_threads_text() -> str:
    from ..runner.threads import cpu_cores

    return f"{cpu_cores()} cores / N"


def _execution(args):
    """The runner.parallel Execution of --jobs / --threads / --scheduler, None for a serial run."""
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads must be at least 1, got {args.threads}")
    if args.scheduler is not None and args.jobs != 1:
        raise InputError("--jobs and --scheduler exclude each other: the scheduler's workers are the jobs")
    if args.jobs == 1 and args.scheduler is None:
        if args.threads is not None:
            from ..runner.threads import apply_threads

            apply_threads(args.threads)
        return None
    from ..runner.parallel import Execution   # imports no Dask (that waits until the workers start)

    return Execution(jobs=args.jobs, scheduler=args.scheduler, threads=args.threads)


def _checkpoint_file(path: Path, what: str) -> str:
    """``path`` itself, or the ``checkpoint.pt`` in the folder ``path``; an error naming ``what``."""
    if path.is_dir() and (path / "checkpoint.pt").is_file():
        return str(path / "checkpoint.pt")
    if path.is_file():
        return str(path)
    raise InputError(f"--weights {what}: {path} is neither a checkpoint file nor a folder with checkpoint.pt")


def parse_weights(items: list[str], rows: list[str]) -> dict[str, str]:
    """``--weights`` items (``ROW=PATH``, or a folder of ``<model>-<variant>.pt`` or
    ``<model>-<variant>/checkpoint.pt``) -> row label -> checkpoint file; ``rows`` are the labels
    of the suites run (an unknown ROW is an error naming them)."""
    out: dict[str, str] = {}
    for item in items:
        row, sep, path = item.partition("=")
        if sep:
            if row not in rows:
                raise InputError(f"--weights {item}: no row {row!r} in the suites run (rows: {', '.join(sorted(set(rows)))})")
            out[row] = _checkpoint_file(Path(path).expanduser(), item)
            continue
        folder = Path(item).expanduser()
        if not folder.is_dir():
            raise InputError(f"--weights {item}: expected ROW=PATH or a folder of checkpoints")
        found = {r: p for r in rows for p in (folder / f"{r.replace(':', '-')}.pt",
                                               folder / r.replace(":", "-") / "checkpoint.pt") if p.is_file()}
        if not found:
            raise InputError(f"--weights {item}: no <model>-<variant>.pt or <model>-<variant>/checkpoint.pt of the "
                             f"rows run there (rows: {', '.join(sorted(set(rows)))})")
        out |= {r: str(p) for r, p in found.items()}
    return out


def _only(suite, datasets):
    return [d for d in datasets if any(d in (r.fmt, r.label) for r in suite.test)] if datasets else None


def _serial_runs(args, suites, profile, models, datasets, data_options, results, confirm, weights):
    """(suite, its SuiteRun or the SfmbenchError that stopped it), one suite after the other."""
    from ..evaluate.results_rows import results_spec
    from ..runner import run_suite

    for suite in suites:
        rows = [results_spec(suite, name, folder, scale) for name, folder, scale in results]
        try:
            yield suite, run_suite(suite, profile, out=args.out, data_root=args.data_root, seed=args.seed,
                                   device=args.device, retrain=args.retrain, models=models,
                                   progress=not args.no_progress, data_options=data_options,
                                   only_datasets=_only(suite, datasets), sequences=_names(args.sequences),
                                   results=rows, confirm=confirm, weights=weights)
        except OutputError:   # the output cannot be written: no other suite could be either
            raise
        except SfmbenchError as exc:
            yield suite, exc


def _parallel_runs(args, execution, suites, profile, models, datasets, data_options, results, weights):
    """The same, every suite's units at once on the workers of ``execution``."""
    from ..runner.parallel import SuiteJob, run_suites

    only = {s.name: _only(s, datasets) for s in suites}
    jobs = [SuiteJob(s, tuple(only[s.name]) if only[s.name] else None, tuple(results)) for s in suites]
    return run_suites(jobs, profile, execution=execution, out=args.out, data_root=args.data_root, seed=args.seed,
                      device=args.device, retrain=args.retrain, models=models, progress=not args.no_progress,
                      data_options=data_options, sequences=_names(args.sequences), assume_yes=args.yes,
                      weights=weights)


def _report(args, suites, runs) -> int:
    """Write each suite's tables as its run arrives; the exit status of them all."""
    from ..report import write_suite_outputs
    from ..runner.outcome import NOT_OK

    failed_suites, rows_not_ok = [], []
    t0 = time.perf_counter()
    for suite, run in runs:
        if isinstance(run, SfmbenchError):
            if len(suites) == 1:
                raise run
            # One suite's missing data must not stop the others (`--suite all`).
            print(f"{suite.name}: failed: {run}", file=sys.stderr)
            failed_suites.append(suite.name)
            t0 = time.perf_counter()
            continue
        suite_dir = write_suite_outputs(run, figures=not args.no_figures)
        for row in run.rows:
            if row.status != "ok":
                frames = (f" {row.frames_failed} of {row.frames_expected} frames failed"
                          if row.status in NOT_OK and row.frames_expected else "")
                print(f"  {row.spec.label}: {row.status}{frames}" + (f" ({row.error})" if row.error else ""),
                      file=sys.stderr)
            if row.status in NOT_OK:
                rows_not_ok.append(f"{suite.name}:{row.spec.label}")
        print(f"{suite.name}: {suite_dir / 'table.md'} ({time.perf_counter() - t0:.1f} s)")
        t0 = time.perf_counter()
    if failed_suites:
        print(f"sfmbench: error: suites without results: {', '.join(failed_suites)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if rows_not_ok:
        print(f"sfmbench: {len(rows_not_ok)} row(s) failed or partial ({', '.join(rows_not_ok)}); the tables say "
              f"why (exit status {EXIT_ROWS_NOT_OK})", file=sys.stderr)
        return EXIT_ROWS_NOT_OK
    return EXIT_OK


def _names(text: str | None) -> list[str] | None:
    """``"a, b"`` -> ["a", "b"]; None or empty -> None."""
    names = [n.strip() for n in (text or "").split(",") if n.strip()]
    return names or None
