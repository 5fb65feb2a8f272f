"""Pivot long-form records into the paper's table layout: ``table.md`` and ``table.csv``.

Everything is computed from :class:`~sfmbench.report.records.Record` s (what results.csv holds)
and the suite preset (titles, column order, the paper's numbers), so ``sfmbench report``
reproduces the tables from results.csv alone.

Layout: one row per table row (model and variant), in the preset's order; the row names its
supervision, its scale protocol and its status; then, per test dataset (or per sequence, for
the pose suites), our number for each column beside the paper's where the paper printed one.
Frame-level metrics are averaged over the frames of all sequences of a dataset (the paper
averages per image); sequence-level metrics (RPE statistics) are shown per sequence.

Cells are short, as a paper prints them: the supervision cell holds the supervision alone
(``stereo``), the status cell the status (``failed``, ``partial: 2 of 4 frames failed``); what
the row used beyond that (its note, test-time inputs, a checkpoint) and why a row failed are
numbered notes under the Markdown table, the cell marked ``[n]``, one number per distinct text.
``table.csv`` carries the same text in its ``note`` and ``status detail`` columns instead.
"""
from __future__ import annotations

import csv
import io
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence as SequenceABC
from dataclasses import dataclass, field

import numpy as np

from ..suites import SUITES
from ..suites.spec import Association, Suite, Task
from . import records as R
from .records import Record

MISSING = "–"
DECIMALS = 3
#: The footer's sections of what was not scored, by the record metric of the failure's kind.
FAILURE_SECTIONS = {
    R.ERROR: "Failed sequences (the method's result):",
    R.INPUT_ERROR: "Input errors (test data that could not be read or has no valid ground truth; not the method's "
                   "result: fix the data and rerun, finished results are kept):",
    R.SCORING_ERROR: "Scoring errors (the harness could not score these; please report them):",
}


#: The columns whose cells may carry a numbered note, and the CSV column that holds its text.
NOTE_COLUMNS = {"supervision": "note", "status": "status detail"}


@dataclass(frozen=True)
class Table:
    """One suite's table. ``rows`` hold the short cells; ``notes`` (one dict per row, or empty
    for none) map a column of :data:`NOTE_COLUMNS` to the longer text that cell points to."""

    suite: str
    header: list[str]          # Markdown lines above the table
    columns: list[str]
    rows: list[list[str]]
    footer: list[str]
    notes: list[dict[str, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        """Check that every row has a cell per column and that notes sit on noted columns only."""
        if any(len(row) != len(self.columns) for row in self.rows):
            raise ValueError(f"table {self.suite}: every row needs {len(self.columns)} cells")
        if self.notes and len(self.notes) != len(self.rows):
            raise ValueError(f"table {self.suite}: {len(self.notes)} note entries for {len(self.rows)} rows")
        bad = sorted({c for n in self.notes for c in n if c not in NOTE_COLUMNS or c not in self.columns})
        if bad:
            raise ValueError(f"table {self.suite}: notes on columns {bad}; only {sorted(NOTE_COLUMNS)} take notes")

    def numbered(self) -> tuple[list[list[str]], list[str]]:
        """(rows with each noted cell marked ``[n]``, the note texts in order 1..N): numbered
        in reading order, row by row, left to right; a text met again keeps its number."""
        texts: list[str] = []
        rows = []
        for i, row in enumerate(self.rows):
            row = list(row)
            notes = self.notes[i] if self.notes else {}
            for j, column in enumerate(self.columns):
                text = notes.get(column, "")
                if not text:
                    continue
                if text not in texts:
                    texts.append(text)
                row[j] = f"{row[j]} [{texts.index(text) + 1}]"
            rows.append(row)
        return rows, texts

    def to_markdown(self) -> str:
        def esc(cell: str) -> str:
            return cell.replace("|", "\\|")

        lines = []
        for item in self.header:   # one paragraph per header item
            lines += [item, ""] if item else []

        rows, notes = self.numbered()
        lines.append("| " + " | ".join(esc(c) for c in self.columns) + " |")
        lines.append("|" + "|".join("---" for _ in self.columns) + "|")
        for row in rows:
            lines.append("| " + " | ".join(esc(c) for c in row) + " |")
        if notes:   # under the table, as a paper prints its table notes
            lines.append("")
            lines += [f"{k}. {text}" for k, text in enumerate(notes, 1)]
        if self.footer:
            lines.append("")
            for item in self.footer:
                lines += [item] if item.startswith("- ") or not item else [item, ""]
        return "\n".join(lines) + "\n"

    def to_csv(self) -> str:
        """The cells as in Markdown without the ``[n]`` marks, then one column per entry of
        :data:`NOTE_COLUMNS` with the text of that cell's note (empty where none)."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow([*self.columns, *NOTE_COLUMNS.values()])
        for i, row in enumerate(self.rows):
            notes = self.notes[i] if self.notes else {}
            writer.writerow([*row, *(notes.get(column, "") for column in NOTE_COLUMNS)])
        return buf.getvalue()


def _num(value: float | None) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return MISSING
    return f"{value:.{DECIMALS}f}"


def _paper_num(pv) -> str:
    """A paper value as printed (``0.0123``, ``1.14``: its own digits, not ours), or the blank."""
    return MISSING if pv is None or pv.value is None else f"{pv.value:g}"


def _row_keys(suite: Suite, recs: Iterable[Record]) -> list[tuple[str, str]]:
    """(model, variant) of every row, preset order first, then the others sorted."""
    seen = {(r.method, r.variant) for r in recs if r.method and r.metric == R.STATUS}
    order = [(m.model, m.variant) for m in suite.methods if (m.model, m.variant) in seen]
    return order + sorted(seen - set(order))


def _label(model: str, variant: str) -> str:
    return f"{model}:{variant}" if variant else model


def build_table(suite_name: str, records: SequenceABC[Record]) -> Table:
    """The table of one suite from its records."""
    if suite_name not in SUITES:
        raise KeyError(f"no suite preset named {suite_name!r}")
    suite = SUITES[suite_name]
    recs = [r for r in records if r.suite == suite_name]
    facts: dict[tuple[str, str, str], str] = {}
    values: dict[tuple[str, str, str, str], list[float]] = defaultdict(list)   # (row, dataset, seq, metric)
    # (error metric) -> (row, dataset) -> "sequence[/frame]: message"
    seq_errors: dict[str, dict[tuple[str, str], list[str]]] = {m: defaultdict(list) for m in FAILURE_SECTIONS}
    seq_notes: list[str] = []
    for r in recs:
        row = _label(r.method, r.variant)
        if r.is_meta:
            if r.metric in FAILURE_SECTIONS and r.sequence:
                where = f"{r.sequence}/{r.frame}" if r.frame else r.sequence
                seq_errors[r.metric][(row, r.dataset)].append(f"{where}: {r.value}")
            elif r.metric == R.NOTE and r.sequence:
                seq_notes.append(f"- `{row}` on {r.dataset} {r.sequence}: {r.value}")
            elif not r.sequence:
                facts[(row if r.method else "", r.dataset, r.metric)] = str(r.value)
            continue
        values[(row, r.dataset, r.sequence, r.metric)].append(float(r.value))

    profile = facts.get(("", "", R.SUITE_PROFILE), "?")
    seed = facts.get(("", "", R.SUITE_SEED))
    command = f": `sfmbench run --suite {suite.name} --profile {profile} --seed {seed}`" if seed else ""
    header = [f"# {suite.title}", f"Suite `{suite.name}`, profile `{profile}`, seed {seed or '?'}{command}."]
    sources = []
    for ref in (*suite.train, *suite.test):
        kind = facts.get(("", ref.fmt, R.DATA_KIND))
        origin = facts.get(("", ref.fmt, R.DATA_SOURCE))
        if kind:
            sources.append((ref, kind, origin))
    builtin = [f"{ref.label} ({ref.fmt})" for ref, kind, _ in sources if kind == "built-in"]
    if builtin:
        origin = next(o for _, k, o in sources if k == "built-in")
        header.append(f"**Built-in data**: {', '.join(builtin)} come from sfmbench's generated scenes "
                      f"({origin}), not the real datasets; the paper's numbers are beside ours for the "
                      "protocol, not as a like-for-like comparison.")
    real = [f"{ref.label} ({origin})" for ref, kind, origin in sources if kind == "real"]
    if real:
        header.append(f"Real data: {', '.join(real)}.")
    for ref in (*suite.train, *suite.test):
        note = facts.get(("", ref.fmt, R.DATA_NOTE))
        if note:
            header.append(f"{ref.label} ({ref.fmt}): {note}.")
    skipped = [f"{ref.label} ({facts[('', ref.fmt, R.DATA_SKIPPED)]})" for ref in suite.test
               if ("", ref.fmt, R.DATA_SKIPPED) in facts]
    if skipped:
        header.append(f"**Datasets not run**, so their columns are absent: {', '.join(skipped)}.")
    row_keys = _row_keys(suite, recs)
    shipped = [_label(m, v) for m, v in row_keys
               if facts.get((_label(m, v), "", R.WEIGHTS), "").startswith("shipped")]
    if shipped:
        header.append(f"**Shipped fits**: {', '.join(shipped)} use what was fitted once on the built-in scenes and "
                      "ships in the package (SfM-Net's weights, the floors' statistics; each row's note names the "
                      "command, and the steps); nothing is fitted for them, and `--retrain` fits them from scratch.")
    if suite.paper_note:
        header.append(suite.paper_note)

    # Columns: per dataset (or per sequence) x per metric: ours [+ paper].
    groups: list[tuple[str, str, str | None]] = []   # (fmt, heading, sequence or None)
    for ref in suite.test:
        if ("", ref.fmt, R.DATA_SKIPPED) in facts:
            continue
        if suite.per_sequence_columns:
            seqs = sorted({r.sequence for r in recs if r.dataset == ref.fmt and r.sequence and not r.is_meta})
            groups += [(ref.fmt, s, s) for s in seqs]
        else:
            groups.append((ref.fmt, ref.label, None))
    columns = ["method", "supervision", "scale protocol"]
    cells: list[tuple[str, str, str | None, str, str]] = []  # (kind, fmt, seq, metric, group heading)
    for fmt, heading, seq in groups:
        paper_label = suite.paper_column(heading)
        for col in suite.columns:
            present = any(k[1] == fmt and k[3] == col.metric and (seq is None or k[2] == seq) for k in values)
            has_paper = any(key[1] == paper_label and key[2] == col.metric for key in suite.paper)
            if not present and not has_paper:
                continue
            columns.append(f"{heading} {col.heading}")
            cells.append(("ours", fmt, seq, col.metric, heading))
            if has_paper:
                columns.append(f"{heading} {col.heading} (paper)")
                cells.append(("paper", fmt, seq, col.metric, paper_label))
    columns.append("status")

    by_metric = {c.metric: c for c in suite.columns}
    used_paper_keys: set[str | None] = set()
    rows = []
    notes: list[dict[str, str]] = []   # per row: column -> the note its cell points to
    footer: list[str] = []
    for model, variant in row_keys:
        label = _label(model, variant)
        spec = next((m for m in suite.methods if (m.model, m.variant) == (model, variant)), None)
        paper_key = facts.get((label, "", R.PAPER_KEY)) or (spec.paper_key if spec else None)
        used_paper_keys.add(paper_key)
        supervision = facts.get((label, "", R.SUPERVISION), "?")
        note = facts.get((label, "", R.NOTE), "")
        scale = facts.get((label, "", R.SCALE), "?")
        weights = facts.get((label, "", R.WEIGHTS), "")
        inputs = facts.get((label, "", R.TEST_INPUTS))
        extras = "; ".join(x for x in (f"test-time inputs: {inputs}" if inputs else "", note, weights) if x)
        line = [label, supervision, scale]
        row_notes = {"supervision": extras} if extras else {}
        for kind, fmt, seq, metric, heading in cells:
            if kind == "paper":
                pv = suite.paper.get((paper_key, heading, metric)) if paper_key else None
                line.append(_paper_num(pv))
                continue
            col = by_metric[metric]

            def cell_values(name: str) -> list[float]:
                vals = [v for (rw, ds, sq, mt), vs in values.items()
                        if rw == label and ds == fmt and mt == name and (seq is None or sq == seq) for v in vs]
                return [v for v in vals if not math.isnan(v)]

            if col.aggregate == "pooled":
                num, den = (sum(cell_values(name)) for name in col.ratio_of)
                line.append(_num(col.ratio_scale * num / den) if den > 0 else MISSING)
                continue
            vals = cell_values(metric)
            line.append(_num(float(np.mean(vals))) if vals else MISSING)
        status = facts.get((label, "", R.STATUS), "?")
        err = facts.get((label, "", R.ERROR))
        failed, expected = facts.get((label, "", R.FRAMES_FAILED)), facts.get((label, "", R.FRAMES_EXPECTED))
        if status in ("failed", "skipped") and err:
            row_notes["status"] = err   # "skipped because ..." / the error of the failed row
        elif status == "partial" and failed is not None and expected is not None:
            status = f"partial: {failed} of {expected} frames failed"
            if err:
                row_notes["status"] = f"first failure: {err}"
        elif status == "partial":   # a results.csv of an older sfmbench
            n_err = sum(len(v) for errs in seq_errors.values() for (rw, _), v in errs.items() if rw == label)
            status = f"partial: {n_err} sequence(s) failed"
        line.append(status)
        rows.append(line)
        notes.append(row_notes)
    for metric, heading in FAILURE_SECTIONS.items():
        section = [f"- `{label}` on {ds}: {e}" for label in (_label(m, v) for m, v in row_keys)
                   for (rw, ds), errs in sorted(seq_errors[metric].items()) if rw == label for e in errs]
        if section:
            footer += ([""] if footer else []) + [heading, *section]
    for key, what in suite.paper_rows.items():   # the paper's rows that nothing here produced
        shown = [c for c in cells if c[0] == "paper" and (key, c[4], c[3]) in suite.paper]
        if key not in used_paper_keys and shown:
            line = [f"paper: {key}", MISSING, MISSING]
            for kind, _fmt, _seq, metric, heading in cells:
                line.append(_paper_num(suite.paper.get((key, heading, metric))) if kind == "paper" else MISSING)
            rows.append([*line, "in the paper only"])
            notes.append({"supervision": what})
    legend = ""
    if suite.task in (Task.DEPTH, Task.POSE):   # masks and flow have no scale to fix
        legend = ("Scale protocols: `metric` = as predicted; `median-scaled` = per image median(gt)/median(pred) "
                  "before the Eigen set (SI log RMSE ignores a global scale either way); `gt-scaled per pair` = "
                  "translation rescaled to the ground-truth norm per pair; `sim3-aligned` = Umeyama Sim(3).")
    if suite.task is Task.DEPTH:
        legend += (" Coverage = fraction of valid ground-truth pixels with an estimate (sparse methods). "
                   "`moving px` = SI log RMSE over the moving-object pixels alone, where the data marks them: "
                   "its log offset is taken over those pixels, so a constant prediction is charged only for the "
                   "depth variation inside the objects.")
    shown = {metric for kind, _, _, metric, _ in cells if kind == "ours"}
    for col in suite.columns:
        if col.legend and col.metric in shown:
            legend += " " + col.legend
    if suite.task is Task.POSE:
        form = ("E = B A^-1, as the TUM benchmark's evaluate_rpe.py" if suite.pose.association is Association.TUM
                else "E = A^-1 B, as evo")
        legend += (f" RPE: frame to frame over every consecutive pair with an estimate, A and B the true and the "
                   f"estimated motion of the pair, each pair's error {form} computes it.")
    if seq_notes:
        footer += ([""] if footer else []) + ["Notes:", *sorted(seq_notes)]
    legend = legend.strip()
    footer = [*([legend] if legend else []), *([""] if legend and footer else []), *footer]
    return Table(suite.name, header, columns, rows, footer, notes)


def suites_in(records: Iterable[Record]) -> list[str]:
    names = []
    for r in records:
        if r.suite not in names:
            names.append(r.suite)
    return names
