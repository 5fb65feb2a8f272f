"""Long-form result records and ``results.csv``.

One record per (suite, dataset, method, variant, sequence, frame, metric) with a value.
Frame-level metrics carry the frame name; sequence-level metrics (relative pose error
statistics) have ``frame == ""``; row facts that the tables need (status, scale protocol,
supervision, the data's origin) are records whose metric name starts with ``@`` and whose
value is text, so that ``sfmbench report`` can rebuild every table from this file alone.

Values are written with :data:`SIGNIFICANT_DIGITS` significant digits and records are sorted,
so a rerun (or a resumed run) writes the same bytes: numpy's SIMD reductions can differ in the
last bit between two processes for the same inputs (they depend on memory alignment), and 10
digits keep every number far beyond any table's precision while hiding that noise.
"""
from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..io.atomic import write_text

COLUMNS = ("suite", "dataset", "method", "variant", "sequence", "frame", "metric", "value")
META_PREFIX = "@"

# Row facts (metric names of text records).
STATUS = "@status"              # ok | failed | skipped | partial
ERROR = "@error"                # the error message of a failed/skipped row, or of a method's failed sequence
INPUT_ERROR = "@input_error"    # a sequence or frame not scored: its test data cannot be read / has no valid GT
SCORING_ERROR = "@scoring_error"  # a sequence the harness could not score (a bug to report)
FRAMES_EXPECTED = "@frames_expected"  # per row: the frames it is scored on
FRAMES_FAILED = "@frames_failed"      # per row: those not scored because of a failure
SCALE = "@scale_protocol"
SUPERVISION = "@supervision"
NOTE = "@note"
TEST_INPUTS = "@test_inputs"    # a row's test-time grant beyond its datasets' (e.g. "stereo")
CHECKPOINT = "@checkpoint"      # "shipped (...)" | "given (...)": a learned row's checkpoint file
WEIGHTS = "@weights"            # a learned row's weights: shipped (steps, command), given, or trained here and why
PAPER_KEY = "@paper_key"        # the paper row a table row sits beside
DATA_SOURCE = "@data_source"    # per dataset (method == "")
DATA_KIND = "@data_kind"        # "built-in" | "real"
DATA_NOTE = "@data_note"        # per dataset: options in effect, what the loaders say it lacks
DATA_SKIPPED = "@data_skipped"  # per test dataset not run (--datasets), with the reason
SUITE_PROFILE = "@profile"      # per suite (dataset == method == "")
SUITE_SEED = "@seed"            # per suite


@dataclass(frozen=True, order=True)
class Record:
    suite: str
    dataset: str
    method: str
    variant: str
    sequence: str
    frame: str
    metric: str
    value: float | str

    @property
    def is_meta(self) -> bool:
        return self.metric.startswith(META_PREFIX)


#: Digits kept in results.csv (float64 carries ~16; see the module docstring).
SIGNIFICANT_DIGITS = 10


def _fmt(value: float | str) -> str:
    if isinstance(value, str):
        return value
    v = float(value)
    if math.isnan(v):
        return "nan"
    return f"{v:.{SIGNIFICANT_DIGITS}g}"


def _sort_key(r: Record) -> tuple:
    return (r.suite, r.dataset, r.method, r.variant, r.sequence, r.frame, r.metric)


def to_csv_text(records: Iterable[Record]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for r in sorted(records, key=_sort_key):
        writer.writerow([r.suite, r.dataset, r.method, r.variant, r.sequence, r.frame, r.metric, _fmt(r.value)])
    return buf.getvalue()


def write_results_csv(path: str | Path, records: Iterable[Record]) -> None:
    write_text(path, to_csv_text(records))


def read_results_csv(path: str | Path) -> list[Record]:
    """Records from a results.csv; numeric values as float, ``@`` facts as text."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: results.csv not found (run `sfmbench run` first)")
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(header) != COLUMNS:
            raise InputError(f"{path}: expected the header {','.join(COLUMNS)}, got {header}")
        out = []
        for lineno, row in enumerate(reader, start=2):
            if len(row) != len(COLUMNS):
                raise InputError(f"{path}:{lineno}: expected {len(COLUMNS)} fields, got {len(row)}")
            *keys, metric, value = row
            if metric.startswith(META_PREFIX):
                val: float | str = value
            else:
                try:
                    val = float(value)
                except ValueError as exc:
                    raise InputError(f"{path}:{lineno}: metric {metric!r} has non-numeric value {value!r}") from exc
            out.append(Record(*keys, metric, val))
    return out
