"""The catalogue of malformed inputs: each :class:`Case` corrupts a copy of the generator's
``tiny`` scenes (or writes a bad file of its own), runs one ``sfmbench`` command in-process,
and :func:`check_case` asserts what a script and a researcher must be able to trust:

* no traceback, ever (a traceback in the output is a failure of the case);
* the exit status: 2 for bad input or usage (nothing was scored), 3 where the tables were
  written but a row failed or is partial, 0 only where every row is ok;
* the message (stderr, stdout and, where a table was written, ``table.md``) names the file,
  and the line where the file has lines (``Case.names``);
* no silent number: with exit 3 the row of the bad input is not ``ok`` in the table.

Cases live in ``test_catalogue_*.py`` files, one per area, each a list ``CASES`` passed to
``pytest.mark.parametrize``; ``tiny_data`` (conftest) is the scenes, written once a session.
"""
from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

#: Every format the generator writes (``sfmbench.data.synth``).
FORMATS = ("kitti_raw", "kitti_stereo_2012", "kitti_stereo_2015", "kitti_odometry", "tum_rgbd", "moseg")
EXIT_OK, EXIT_BAD_INPUT, EXIT_ROW_FAILED = 0, 2, 3


@dataclass(frozen=True)
class Case:
    """One malformed input.

    ``corrupt(data)`` mutates ``data`` (a data root with one folder per format: the ``copy``
    formats are real copies, the others links to the shared scenes, never to be written);
    ``argv(data, out, tmp)`` is the command line after ``sfmbench``; ``names`` must all appear
    in the output; ``row`` (with exit 3) is the table row whose status must not be ``ok``;
    ``or_exit`` are other statuses the case accepts (an input a pre-flight check may refuse, exit 2,
    before a run would score it as a failed row, exit 3: never 0).
    """

    id: str
    copy: tuple[str, ...]
    corrupt: Callable[[Path], None]
    argv: Callable[[Path, Path, Path], list[str]]
    exit_code: int
    names: tuple[str, ...]
    row: str | None = None
    suite: str | None = None
    extra: dict = field(default_factory=dict)
    or_exit: tuple[int, ...] = ()


def data_root(tiny: Path, tmp: Path, copy: tuple[str, ...]) -> Path:
    """``tmp/data`` with every format of ``tiny``: copies for ``copy``, links for the rest."""
    root = tmp / "data"
    root.mkdir()
    for fmt in FORMATS:
        if fmt in copy:
            shutil.copytree(tiny / fmt, root / fmt, symlinks=True)
        else:
            os.symlink(tiny / fmt, root / fmt, target_is_directory=True)
    return root


def check_case(case: Case, tiny: Path, tmp: Path, capsys) -> str:
    """Run ``case`` and assert the catalogue's promises; returns the output that was checked."""
    from sfmbench.cli.main import main

    data = data_root(tiny, tmp, case.copy)
    out = tmp / "out"
    case.corrupt(data)
    capsys.readouterr()
    rc = main(case.argv(data, out, tmp))
    captured = capsys.readouterr()
    text = captured.out + captured.err
    tables = sorted(out.glob("*/table.md")) if out.is_dir() else []
    text += "".join(t.read_text(encoding="utf-8") for t in tables)
    assert "Traceback" not in text, text
    assert rc == case.exit_code or rc in case.or_exit, f"exit {rc}, expected {case.exit_code}:\n{text}"
    for name in case.names:
        assert name in text, f"{name!r} not in the output:\n{text}"
    if rc == EXIT_ROW_FAILED and case.row:
        line = next((ln for t in tables for ln in t.read_text().splitlines() if ln.startswith(f"| {case.row} |")), None)
        assert line is not None and not line.rstrip().endswith("| ok |"), f"row {case.row} says ok:\n{text}"
    return text
