"""Long work is honest: a fit measures what its steps cost before it commits to them.

A fit that trains for many steps times its first :data:`TIMED_STEPS` steps on the device it
runs on (they are kept as its first steps of training: nothing is repeated or wasted), makes a
:class:`StepEstimate` of the steps asked, prints it (:func:`estimate_line`) and asks
``ctx.confirm`` (:class:`~sfmbench.models.base.FitContext`) whether to go on
(:func:`check_estimate`). The CLI's answer is a :class:`Confirmation`: yes when the rest of the
fit is estimated at :data:`CONFIRM_OVER_S` or less, or with ``--yes``; else a prompt when stdin is
a terminal, and no without one. A fit that is not confirmed raises :class:`RunDeclined`, which
stops the whole run (the CLI exits 2).

While it trains, a long fit shows its progress: a tqdm bar when stderr is a terminal, else
(logs, CI) one line every :data:`PROGRESS_EVERY_S` seconds (:class:`ProgressLines`).

No estimate is made before the first steps: a per-step cost stored from another run, machine or
load would not be a measurement of this one.
"""
from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TextIO

#: A fit whose remaining steps are estimated above this many seconds needs confirmation.
CONFIRM_OVER_S = 3600.0
#: Steps timed at the start of a fit; the estimate is their median (which leaves out the
#: one-off costs of the first step).
TIMED_STEPS = 3
#: Without a terminal on stderr, a fit prints one progress line at most this often.
PROGRESS_EVERY_S = 30.0
#: Answers to the prompt that confirm (lower case, stripped).
YES_ANSWERS = ("y", "yes")

Say = Callable[[str], None]


class RunDeclined(BaseException):
    """A long fit was not confirmed: the run stops.

    Like KeyboardInterrupt (and unlike a row's failure) it is the user's decision about the
    whole run, so it derives from BaseException: the harness's ``except Exception`` that turns a
    failing method into a failed row lets it through. The CLI prints it and exits 2.
    """


@dataclass(frozen=True)
class StepEstimate:
    """What a fit's steps cost, measured on its first steps.

    ``steps``: the steps the fit asks for in all; ``done``: the steps done when measured (the
    timed ones, and those of a resumed checkpoint); ``s_per_step``: seconds a step took;
    ``timed``: how many steps were timed; ``device``: where they ran.
    """

    label: str
    steps: int
    done: int
    s_per_step: float
    timed: int = TIMED_STEPS
    device: str = "cpu"

    @property
    def total_s(self) -> float:
        """Estimated seconds of all the steps asked."""
        return self.steps * self.s_per_step

    @property
    def remaining_s(self) -> float:
        """Estimated seconds of the steps not done yet."""
        return max(self.steps - self.done, 0) * self.s_per_step


class StepTimer:
    """Collects the durations of the first ``n`` steps; their median is the seconds per step."""

    def __init__(self, n: int = TIMED_STEPS):
        if n < 1:
            raise ValueError(f"at least one step must be timed, got {n}")
        self.n = n
        self.seconds: list[float] = []

    @property
    def complete(self) -> bool:
        return len(self.seconds) >= self.n

    def add(self, seconds: float) -> bool:
        """Record one step's duration; True exactly when this completes the ``n`` steps."""
        if self.complete:
            return False
        self.seconds.append(float(seconds))
        return len(self.seconds) == self.n

    def s_per_step(self) -> float:
        if not self.seconds:
            raise ValueError("no step timed yet")
        return float(statistics.median(self.seconds))


def format_duration(seconds: float) -> str:
    """``45 s``, ``2 min 05 s``, ``3 h 07 min``, ``2 d 05 h`` (rounded down to the unit shown)."""
    s = max(int(seconds), 0)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    if s < 86400:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    return f"{s // 86400} d {s % 86400 // 3600:02d} h"


def estimate_line(est: StepEstimate) -> str:
    """The estimate as printed: steps, seconds per step as measured, and the total."""
    line = (f"{est.label}: {est.steps} steps at {est.s_per_step:.3g} s/step (median of {est.timed} steps "
            f"measured on {est.device}): about {format_duration(est.total_s)} in all")
    if est.done > est.timed:   # resumed from a checkpoint
        line += f", {format_duration(est.remaining_s)} for the {est.steps - est.done} steps left"
    return line


def needs_confirmation(est: StepEstimate) -> bool:
    return est.remaining_s > CONFIRM_OVER_S


def declined_message(est: StepEstimate) -> str:
    return (f"{est.label}: the {est.steps - est.done} steps left are estimated at about "
            f"{format_duration(est.remaining_s)} ({est.s_per_step:.3g} s/step on {est.device}), over the "
            f"{format_duration(CONFIRM_OVER_S)} that needs confirmation, and were not confirmed: answer y at the "
            "prompt (stdin must be a terminal) or pass --yes; or train fewer steps (--profile default, "
            "sfmbench train --steps N)")


def check_estimate(est: StepEstimate, say: Say, confirm: Callable[[StepEstimate], bool] | None) -> None:
    """Print the estimate, then stop (raise RunDeclined) unless ``confirm`` is None or says yes."""
    say(estimate_line(est))
    if confirm is not None and not confirm(est):
        raise RunDeclined(declined_message(est))


def is_terminal(stream: TextIO | None) -> bool:
    """Whether ``stream`` is an open terminal (False for files, pipes, closed or missing streams)."""
    isatty = getattr(stream, "isatty", None)
    if isatty is None:
        return False
    try:
        return bool(isatty())
    except (ValueError, OSError):  # closed
        return False


@dataclass
class Confirmation:
    """The CLI's ``ctx.confirm``: whether a fit goes on after its estimate.

    Yes when the steps left take :data:`CONFIRM_OVER_S` or less, or with ``assume_yes``
    (``--yes``); else a prompt on stderr answered on stdin when stdin is a terminal (a yes
    then covers the command's later long fits), and no without one (no one to ask).
    ``stdin``/``stderr`` default to the process's at the time of the call.
    """

    assume_yes: bool = False
    stdin: TextIO | None = field(default=None, repr=False)
    stderr: TextIO | None = field(default=None, repr=False)

    def __call__(self, est: StepEstimate) -> bool:
        if self.assume_yes or not needs_confirmation(est):
            return True
        stdin = self.stdin if self.stdin is not None else sys.stdin
        if not is_terminal(stdin):
            return False
        if self._ask(est, stdin):
            self.assume_yes = True
            return True
        return False

    def _ask(self, est: StepEstimate, stdin: TextIO) -> bool:
        err = self.stderr if self.stderr is not None else sys.stderr
        err.write(f"{est.label}: about {format_duration(est.remaining_s)} of training is over "
                  f"{format_duration(CONFIRM_OVER_S)}. Go on? [y/N] ")
        err.flush()
        return stdin.readline().strip().lower() in YES_ANSWERS


class ProgressLines:
    """Progress of a long fit as a line at most every ``every_s`` seconds (for a stderr that is
    not a terminal): steps done of all, time elapsed since ``start``, time left at that rate."""

    def __init__(self, label: str, total: int, start: int, say: Say, every_s: float = PROGRESS_EVERY_S,
                 clock: Callable[[], float] = time.monotonic):
        self.label, self.total, self.start, self.say = label, total, start, say
        self.every_s, self.clock = every_s, clock
        self.t0 = self.last = clock()

    def update(self, done: int, terms: Mapping[str, float] | None = None) -> None:
        """Print a line when ``every_s`` has passed since the last (``terms``, the loss terms a
        terminal bar shows, are left out of the line)."""
        now = self.clock()
        if now - self.last < self.every_s or done <= self.start:
            return
        self.last = now
        elapsed = now - self.t0
        left = elapsed / (done - self.start) * max(self.total - done, 0)
        self.say(f"{self.label}: step {done}/{self.total} ({100.0 * done / self.total:.1f} %), "
                 f"{format_duration(elapsed)} elapsed, about {format_duration(left)} left")

    def close(self) -> None:
        """Nothing to close (the same interface as the terminal bar)."""


__all__ = ["CONFIRM_OVER_S", "TIMED_STEPS", "PROGRESS_EVERY_S", "RunDeclined", "StepEstimate", "StepTimer",
           "format_duration", "estimate_line", "needs_confirmation", "check_estimate", "is_terminal",
           "Confirmation", "ProgressLines"]
