"""``sfmbench data``: check a dataset folder against its official layout, or write the
built-in scenes in those layouts.

    sfmbench data check ROOT --format kitti_raw [--option KEY=VALUE ...]
    sfmbench data synth --out DIR [--preset tiny|default|noisy|more_train|large] [--seed N] [--formats a,b]
"""
from __future__ import annotations

import argparse

from ..data import FORMATS, check_dataset
from ..errors import DatasetError

DEFAULT_PRESET = "default"


def register(subparsers) -> None:
    parser = subparsers.add_parser("data", help="check dataset folders; write the built-in scenes",
                                   description="Check a dataset against its official on-disk layout, or write the built-in scenes.")
    sub = parser.add_subparsers(dest="data_command", metavar="ACTION")

    check = sub.add_parser("check", help="check ROOT against a format's layout (exit 0 OK, 1 problems)")
    check.add_argument("root", metavar="ROOT", help="dataset root folder")
    check.add_argument("--format", required=True, choices=list(FORMATS), help="dataset format")
    check.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                       help="a loader option, as `sfmbench run --data-option FORMAT.KEY=VALUE` gives it "
                            "(e.g. calibration=monodepth for KITTI stereo, camera=0 for KITTI odometry); repeatable")
    check.set_defaults(func=run_check)

    synth = sub.add_parser("synth", help="write the built-in scenes in the official layouts")
    synth.add_argument("--out", required=True, metavar="DIR", help="output folder (one root per format)")
    synth.add_argument("--preset", default=DEFAULT_PRESET,
                       help="scene preset: tiny (tests), default (benchmark), noisy, more_train, large")
    synth.add_argument("--seed", type=int, default=0, help="scene seed (each seed is a different scene)")
    synth.add_argument("--formats", default=None, help=f"comma-separated subset of: {', '.join(FORMATS)}")
    synth.set_defaults(func=run_synth)

    parser.set_defaults(func=lambda args: _help(parser))


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 0


def run_check(args: argparse.Namespace) -> int:
    from .options import parse_key_value

    options = dict(parse_key_value(item, "--option") for item in args.option)
    report = check_dataset(args.format, args.root, **options)
    if report.ok:
        print(f"OK: {args.root} is a valid {args.format} dataset")
        print(report.summary)
        return 0
    print(f"PROBLEMS: {args.root} is not a valid {args.format} dataset")
    for problem in report.problems:
        print(f"  - {problem}")
    print("expected layout:")
    print(report.expected_layout)
    return 1


def parse_formats(text: str | None) -> list[str] | None:
    """``"a,b"`` -> ["a", "b"], checked against the known formats; None -> None (all)."""
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in FORMATS]
    if unknown or not names:
        raise DatasetError(f"--formats: unknown {', '.join(unknown) or '(empty list)'}; known: {', '.join(FORMATS)}")
    return names


def run_synth(args: argparse.Namespace) -> int:
    formats = parse_formats(args.formats)
    from ..data.synth import write_all  # lazy: the generator is only needed here

    roots = write_all(args.out, preset=args.preset, seed=args.seed, formats=formats)
    for name, root in roots.items():
        print(f"{name}: {root}")
    return 0
