"""``sfmbench`` entry point. Each subcommand lives in ``sfmbench/cli/<name>_cmd.py`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``."""
from __future__ import annotations

import argparse
import importlib
import sys

from .. import __version__
from ..errors import OutputError, SfmbenchError
from ..longwork import RunDeclined
from .exit_codes import EPILOG, EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK

SUBCOMMANDS = ("run", "evaluate", "train", "report", "list", "data")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sfmbench",
        description="Benchmark learned structure-and-motion (SfM-Net) against classical baselines.",
        epilog=EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"sfmbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        module_name = f"{__package__}.{name}_cmd"
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:  # that subcommand is not built yet
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_OK
    try:
        return int(args.func(args) or EXIT_OK)
    except OutputError as exc:
        print(f"sfmbench: error: {exc}", file=sys.stderr)
        print("sfmbench: fix the output folder or free the disk, then rerun the same command: finished results "
              "are kept and the run resumes from them", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (SfmbenchError, RunDeclined) as exc:
        print(f"sfmbench: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # a system failure no layer named: say which file, not a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"sfmbench: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("sfmbench: interrupted; finished results are kept and a rerun resumes", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
