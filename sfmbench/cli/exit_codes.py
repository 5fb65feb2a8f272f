"""The exit statuses of ``sfmbench`` (scripts and CI branch on them), with their help text."""
from __future__ import annotations

#: Every table row is ok (a row skipped because its model lacks the suite's capability counts as ok).
EXIT_OK = 0
#: Bad input or usage, or an output that cannot be written: nothing was scored, or the run stopped.
EXIT_BAD_INPUT = 2
#: The tables were written, but some row failed or is partial (see its status and the footer).
EXIT_ROWS_NOT_OK = 3
#: Interrupted (Ctrl-C): finished results are kept and a rerun resumes.
EXIT_INTERRUPTED = 130

EPILOG = (
    "exit status: "
    f"{EXIT_OK} = every table row is ok (a row skipped because its model does not predict what the suite "
    "scores is not a failure); "
    f"{EXIT_BAD_INPUT} = bad input or usage, or an output that cannot be written (the message names the file; "
    "finished results are kept and a rerun resumes); "
    f"{EXIT_ROWS_NOT_OK} = the tables were written but some row failed or is partial (test data that could "
    "not be read, or a method that failed on a sequence: the row's status and the table's footer say which); "
    f"{EXIT_INTERRUPTED} = interrupted."
)
