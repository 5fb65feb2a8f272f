"""One lock per unit of work (a cache entry, a fit's work folder): two runs never compute it at once.

Runs of ``sfmbench run`` may share an ``--out`` (other suites, a second client, the workers of a
cluster, a worker that the scheduler retries): each holds ``OUT/.cache/locks/<name>.lock`` with an
exclusive ``flock`` while it computes that unit, then reads the cache again: a run that waited finds
the entry the other one stored and computes nothing. The system drops the lock when its process
dies (``kill -9``, a cluster worker killed), so a dead run never blocks a later one.

The lock file is removed by its holder before it lets go; a run that locked a file removed
meanwhile (it opened the name just before) sees that the name now points elsewhere, and locks
again. Where the system has no ``flock`` (not POSIX) the lock is a no-op, as the output folder's
(:mod:`sfmbench.runner.output`). On a network file system ``flock`` must reach the server
(Linux NFS v4 maps it to a byte-range lock; a mount with ``nolock`` makes it local to each host).
"""
from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from ..io.atomic import output_error
from .output import open_lock_file

#: OUT/.cache/<this>/<name>.lock
LOCKS_DIRNAME = "locks"
#: A run waiting for another's unit says so after this long (and again at this interval).
WAIT_NOTICE_S = 30.0
#: How often a waiting run tries the lock again.
POLL_S = 0.05


def lock_path(cache: str | Path, name: str) -> Path:
    """``cache/locks/<name>.lock``; ``name`` is a cache key or a fit folder's name (no separators)."""
    if not name or "/" in name or "\\" in name or name.startswith("."):
        raise ValueError(f"a unit lock's name must be a plain file name, got {name!r}")
    return Path(cache) / LOCKS_DIRNAME / f"{name}.lock"


@contextlib.contextmanager
def unit_lock(cache: str | Path, name: str, log: Callable[[str], None] | None = None,
              clock: Callable[[], float] = time.monotonic) -> Iterator[None]:
    """Hold the exclusive lock of unit ``name`` under the cache folder ``cache``; ``log`` hears
    every :data:`WAIT_NOTICE_S` that another run holds it."""
    try:
        import fcntl
    except ImportError:   # not POSIX: no lock (see the module docstring)
        yield
        return
    path = lock_path(cache, name)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(path.parent, exc) from exc
    t0 = notice = clock()
    while True:
        fd = open_lock_file(path)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            now = clock()
            if log is not None and now - notice >= WAIT_NOTICE_S:
                notice = now
                log(f"waiting for another run computing the same unit ({path} locked for {now - t0:.0f} s)")
            time.sleep(POLL_S)
            continue
        except OSError:   # a file system without locks: go on unlocked, as the output folder's lock does
            os.close(fd)
            yield
            return
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:   # its holder removed it between our open and our lock
            same = False
        if same:
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)
