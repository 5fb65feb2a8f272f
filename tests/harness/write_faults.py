"""Run ``sfmbench`` (arguments as after the command) with a fault in its atomic writes.

Not a test: a driver that the resume and disk-full tests start as a subprocess.
Environment:

* ``SFMBENCH_FAULT_KILL_AT=N``: ``kill -9`` of this process inside the N-th atomic write, after
  the temporary file was written and before its rename (what a crash at the worst moment leaves);
* ``SFMBENCH_FAULT_FULL_AT=N``: from the N-th atomic write on, each write raises
  ``OSError(ENOSPC)`` after writing, as ``write(2)`` on a full disk does;
* ``SFMBENCH_FAULT_LOG=FILE``: write the paths of the atomic writes done, one a line, to FILE
  at exit (so a test picks the write to fault by what it writes);
* ``SFMBENCH_FAULT_UNDER=DIR``: count only the writes under DIR (the run's ``--out``; not the
  built-in scenes a first run generates into ``$SFMBENCH_CACHE``).

Every module that takes ``atomic_path`` by name gets the faulty one too (it is installed before
any of them is imported).
"""
from __future__ import annotations

import atexit
import contextlib
import errno
import os
import signal
import sys
from pathlib import Path

import sfmbench.io.atomic as atomic

KILL_AT = int(os.environ.get("SFMBENCH_FAULT_KILL_AT", "0"))
FULL_AT = int(os.environ.get("SFMBENCH_FAULT_FULL_AT", "0"))
LOG_FILE = os.environ.get("SFMBENCH_FAULT_LOG")
UNDER = os.environ.get("SFMBENCH_FAULT_UNDER")
_real = atomic.atomic_path
#: What importing sfmbench.io.atomic imports.
ALREADY = {"sfmbench.io", "sfmbench.errors", "sfmbench.io.atomic"}
_done: list[str] = []


@contextlib.contextmanager
def faulty_atomic_path(path):
    with _real(path) as tmp:
        yield tmp
        if UNDER and not Path(path).resolve().is_relative_to(Path(UNDER).resolve()):
            return
        n = len(_done) + 1
        if n == KILL_AT:
            os.kill(os.getpid(), signal.SIGKILL)
        if FULL_AT and n >= FULL_AT:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        _done.append(str(path))


def _install() -> None:
    # before any other sfmbench module is imported: those that take atomic_path by name
    # (``from ..io.atomic import atomic_path``) then take the faulty one
    assert not [m for m in sys.modules if m.startswith("sfmbench.") and m not in ALREADY], sorted(sys.modules)
    atomic.atomic_path = faulty_atomic_path
    if LOG_FILE:
        atexit.register(lambda: Path(LOG_FILE).write_text("".join(f"{p}\n" for p in _done)))


if __name__ == "__main__":
    _install()
    from sfmbench.cli.main import main

    sys.exit(main(sys.argv[1:]))
