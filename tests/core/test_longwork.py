"""Long work is honest: the step timer, the estimate as printed, the CLI's confirmation
(prompt on a terminal, no without one, --yes) and the progress lines, with known answers."""
from __future__ import annotations

import io

import pytest

from sfmbench.longwork import (CONFIRM_OVER_S, TIMED_STEPS, Confirmation, ProgressLines, RunDeclined, StepEstimate,
                               StepTimer, check_estimate, estimate_line, format_duration, is_terminal)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Unreadable(_Terminal):
    def readline(self, *args):
        raise AssertionError("stdin must not be read")


def _long(done: int = TIMED_STEPS) -> StepEstimate:
    return StepEstimate("sfmnet stereo", 100_000, done, 1.5)


def test_timer_takes_the_median_of_the_first_steps_and_says_when_it_is_complete():
    timer = StepTimer(3)
    assert [timer.add(5.0), timer.add(1.0), timer.add(2.0)] == [False, False, True]
    assert timer.s_per_step() == 2.0          # the slow first step is left out
    assert timer.complete and timer.add(100.0) is False and timer.s_per_step() == 2.0
    with pytest.raises(ValueError):
        StepTimer(0)


@pytest.mark.parametrize("seconds, text", [(0.4, "0 s"), (45, "45 s"), (125, "2 min 05 s"), (3600, "1 h 00 min"),
                                           (150_000, "1 d 17 h"), (23 * 3600 + 40 * 60 + 59, "23 h 40 min")])
def test_durations(seconds, text):
    assert format_duration(seconds) == text


def test_estimate_line_names_steps_seconds_per_step_and_total():
    est = _long()
    assert est.total_s == 150_000.0 and est.remaining_s == pytest.approx(149_995.5)
    assert estimate_line(est) == ("sfmnet stereo: 100000 steps at 1.5 s/step (median of 3 steps measured on cpu): "
                                  "about 1 d 17 h in all")
    resumed = estimate_line(_long(done=99_000))
    assert resumed.endswith("about 1 d 17 h in all, 25 min 00 s for the 1000 steps left")


def test_under_an_hour_goes_on_without_asking():
    short = StepEstimate("x", 1000, 3, (CONFIRM_OVER_S - 1) / 997)
    assert Confirmation(stdin=_Unreadable())(short) is True


def test_over_an_hour_without_a_terminal_is_no_unless_yes():
    assert Confirmation(stdin=io.StringIO("y\n"))(_long()) is False     # a pipe is no one to ask
    assert Confirmation(assume_yes=True, stdin=_Unreadable())(_long()) is True


@pytest.mark.parametrize("answer, expected", [("y\n", True), ("YES\n", True), ("n\n", False), ("\n", False),
                                              ("", False)])
def test_over_an_hour_on_a_terminal_asks(answer, expected):
    err = io.StringIO()
    confirm = Confirmation(stdin=_Terminal(answer), stderr=err)
    assert confirm(_long()) is expected
    assert err.getvalue() == "sfmnet stereo: about 1 d 17 h of training is over 1 h 00 min. Go on? [y/N] "
    if expected:  # one yes covers the command's later long fits
        confirm.stdin = _Unreadable()
        assert confirm(_long()) is True


def test_check_estimate_prints_then_stops_where_not_confirmed():
    said: list[str] = []
    check_estimate(_long(), said.append, lambda est: True)
    check_estimate(_long(), said.append, None)
    assert said == [estimate_line(_long())] * 2
    with pytest.raises(RunDeclined, match=r"estimated at about 1 d 17 h .*--yes"):
        check_estimate(_long(), said.append, lambda est: False)
    assert not issubclass(RunDeclined, Exception)  # a row's `except Exception` lets it through


def test_progress_lines_every_interval_with_time_left():
    now = [100.0]
    said: list[str] = []
    lines = ProgressLines("fit", total=1000, start=100, say=said.append, every_s=30.0, clock=lambda: now[0])
    for done in range(101, 1001):       # one step a second from step 100
        now[0] += 1.0
        lines.update(done, {"photometric": 0.1})
    assert len(said) == 30               # at 30, 60, ..., 900 s
    assert said[0] == "fit: step 130/1000 (13.0 %), 30 s elapsed, about 14 min 30 s left"
    assert said[-1] == "fit: step 1000/1000 (100.0 %), 15 min 00 s elapsed, about 0 s left"


def test_is_terminal_of_files_and_closed_streams():
    closed = io.StringIO()
    closed.close()
    assert not is_terminal(io.StringIO()) and not is_terminal(closed) and not is_terminal(None)
    assert is_terminal(_Terminal())
