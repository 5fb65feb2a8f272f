"""Progress of units run side by side (:mod:`sfmbench.runner.parallel`), readable with many workers.

On a terminal: one tqdm bar per suite, over that suite's units (fits and (row, sequence)
predictions), whatever worker finishes them. Elsewhere (a log file, CI, a batch job's output):
one line per finished or failed unit, in the order they finish, e.g.
``[tum_pose] 7/25 colmap on tum_rgbd/rgbd_dataset_freiburg1_desk: ok in 4.3 s (worker 10.0.0.5 pid 4242)``.
Nothing at all with ``enabled=False`` (``--no-progress``); a unit's failure is still reported by
the run's log.
"""
from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import TextIO

from ..longwork import is_terminal


class UnitProgress:
    """Counts finished units per suite (``totals``: suite -> number of units) and shows them."""

    def __init__(self, totals: Mapping[str, int], enabled: bool = True, stream: TextIO | None = None):
        bad = {s: n for s, n in totals.items() if int(n) < 0}
        if bad:
            raise ValueError(f"unit totals must not be negative, got {bad}")
        self.totals = {s: int(n) for s, n in totals.items() if int(n) > 0}
        self.done = dict.fromkeys(self.totals, 0)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and bool(self.totals)
        self.bars = {}
        if self.enabled and is_terminal(self.stream):
            from tqdm import tqdm

            self.bars = {s: tqdm(total=n, desc=s, unit="unit", position=i, leave=True, file=self.stream)
                         for i, (s, n) in enumerate(self.totals.items())}

    def finished(self, suite: str, what: str, status: str, seconds: float | None, where: str = "") -> None:
        """One unit of ``suite`` ended: ``what`` it was, its ``status`` (ok, failed: ..., cached),
        the ``seconds`` it computed and ``where`` (the worker)."""
        if suite not in self.done:
            raise KeyError(f"no units of suite {suite!r} were counted (suites: {', '.join(self.totals)})")
        self.done[suite] += 1
        if not self.enabled:
            return
        if self.bars:
            self.bars[suite].update(1)
            return
        took = f" in {seconds:.1f} s" if seconds is not None else ""
        at = f" ({where})" if where else ""
        print(f"[{suite}] {self.done[suite]}/{self.totals[suite]} {what}: {status}{took}{at}", file=self.stream,
              flush=True)

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()
        self.bars = {}
