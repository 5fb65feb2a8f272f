"""A table row's outcome: ``ok`` only when every frame it is scored on was scored.

Each failure has a kind, and the table keeps the kinds apart:

* :attr:`FailureKind.INPUT`: the test data cannot be read (a truncated PNG, a disparity map of the
  wrong size: the loaders raise :class:`~sfmbench.errors.DatasetError`), or a frame has no valid
  ground truth (an all-zero disparity map). Not the method's result: the data must be fixed.
* :attr:`FailureKind.METHOD`: the method failed on a sequence (COLMAP on a pure rotation), or
  its output was invalid. A result of the method, shown in its row.
* :attr:`FailureKind.SCORING`: the harness could not score what it read (a bug to report).

A row's status: ``failed`` when every frame it is scored on failed, ``partial`` when some did
(the table says ``partial: N of M frames failed``, its note ``first failure: WHERE: reason``),
else ``ok``. A failed sequence counts all its frames; the frames of a sequence are those the
task scores (:func:`expected_frames`).
"""
from __future__ import annotations

import enum
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass

from ..errors import DatasetError
from ..report import records as R
from ..suites.spec import Task
from ..types import LazyFrames, Sequence

STATUS_OK, STATUS_PARTIAL, STATUS_FAILED, STATUS_SKIPPED = "ok", "partial", "failed", "skipped"
#: Row statuses that make ``sfmbench run`` exit with EXIT_ROWS_NOT_OK.
NOT_OK = frozenset({STATUS_FAILED, STATUS_PARTIAL})


class FailureKind(enum.Enum):
    INPUT = "input"
    METHOD = "method"
    SCORING = "scoring"


#: The record metric of each kind's message (results.csv keeps them apart for ``sfmbench report``).
RECORD_OF_KIND = {FailureKind.INPUT: R.INPUT_ERROR, FailureKind.METHOD: R.ERROR,
                  FailureKind.SCORING: R.SCORING_ERROR}
KIND_OF_RECORD = {metric: kind for kind, metric in RECORD_OF_KIND.items()}


def kind_of(exc: BaseException) -> FailureKind:
    """INPUT for data that cannot be read (a loader's DatasetError), else METHOD."""
    return FailureKind.INPUT if isinstance(exc, DatasetError) else FailureKind.METHOD


@dataclass(frozen=True)
class Failure:
    """``n_frames`` frames of ``dataset/sequence`` (one ``frame``, or the whole sequence when
    ``frame`` is empty) not scored, and why."""

    kind: FailureKind
    dataset: str
    sequence: str
    frame: str
    message: str
    n_frames: int

    @property
    def where(self) -> str:
        return "/".join(x for x in (self.dataset, self.sequence, self.frame) if x)


def expected_frames(task: Task, seq: Sequence) -> list[str]:
    """The names of the frames of ``seq`` a row of ``task`` is scored on, without decoding a frame
    the loader can answer for: for depth those with ground-truth depth (the loaders'
    ``meta["frames_with_depth"]``, else the frames held in memory that have depth, else all),
    for flow every frame that starts a pair (one frame of a sequence that should have been a pair:
    it fails, with the reason), for pose and masks every frame (a sequence is scored as a whole)."""
    names = seq.frames.names if isinstance(seq.frames, LazyFrames) else None
    if task is Task.DEPTH:
        with_depth = seq.meta.get("frames_with_depth")
        if with_depth is not None:
            return list(with_depth)
        if not isinstance(seq.frames, LazyFrames):
            return [f.name for f in seq.frames if f.depth is not None]
    if names is None:
        names = [f.name for f in seq.frames] if not isinstance(seq.frames, LazyFrames) else \
            [str(i) for i in range(len(seq.frames))]
    if task is Task.FLOW:
        return list(names[:max(1, len(names) - 1)])
    return list(names)


def row_outcome(n_expected: int, failures: SequenceABC[Failure]) -> tuple[str, str | None]:
    """(status, the first failure as ``WHERE: message``) of a row scored on ``n_expected`` frames."""
    if not failures:
        return STATUS_OK, None
    first = f"{failures[0].where}: {failures[0].message}"
    n_failed = sum(f.n_frames for f in failures)
    if n_failed >= n_expected:
        return STATUS_FAILED, first
    return STATUS_PARTIAL, first
