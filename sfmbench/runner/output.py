"""The output folder of ``sfmbench run``: checked before anything is computed, and cleared of the
temporary files an interrupted run left.

:func:`output_session` wraps a run (the CLI's loop over suites, or one :func:`run_suite`):

1. **Check** that ``OUT/.cache`` and every ``OUT/<suite>/`` can be made and written, with a probe
   file of :data:`PROBE_BYTES` written atomically and removed: an ``--out`` that is a file, lies
   inside a file, sits on a read-only or full file system fails in seconds with an
   :class:`~sfmbench.errors.OutputError` naming the path, before any data is generated or any
   model created.
2. **Lock**: the run holds a shared ``flock`` on ``OUT/.cache/run.lock`` until it ends (the system
   drops it when the process dies, ``kill -9`` included). Runs of other suites into the same
   ``OUT`` may go on side by side.
3. **Clean**: temporary files of interrupted atomic writes (``.<name>.XXXXXXXX.tmp``,
   :func:`sfmbench.io.atomic.is_temporary`) and a probe file left by a killed check, in
   ``OUT/.cache`` and ``OUT/<suite>/`` (sub-folders included), are removed when they are older
   than this run's start. Where the exclusive lock is free, no other run is writing there, so
   every such file is removed; where another run holds the folder, only files untouched for
   :data:`STALE_TEMP_AGE_S` are (a write in progress keeps its file's modification time fresh),
   so a concurrent run's write in flight is never deleted. The lock file itself stays.
"""
from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from ..errors import OutputError
from ..io.atomic import is_temporary, output_error, write_bytes

#: OUT/<this>: the result cache and fits (the runner's CACHE_DIRNAME).
CACHE_DIRNAME = ".cache"
#: The probe file written (and removed) in each output folder before a run; each process writes
#: ``<this>.<pid>``, so that two runs starting together on one OUT never remove each other's.
PROBE_NAME = ".sfmbench-write-probe"
#: The probe's size: a full disk fails here rather than after the compute.
PROBE_BYTES = 1 << 20
#: OUT/.cache/<this>: held (shared) by every run writing into OUT.
LOCK_NAME = "run.lock"
#: With another run in the same OUT, a temporary file untouched for this long is abandoned.
STALE_TEMP_AGE_S = 3600.0

#: Output folders this process holds (resolved path -> its lock's file descriptor, or None).
_HELD: dict[Path, int | None] = {}


def output_folders(out: str | Path, suites: Iterable[str]) -> list[Path]:
    """``OUT/.cache`` and ``OUT/<suite>`` for every suite: the folders a run writes."""
    out = Path(out)
    return [out / CACHE_DIRNAME, *(out / name for name in dict.fromkeys(suites))]


def check_writable(folder: str | Path) -> None:
    """Make ``folder`` and write and remove a probe file of :data:`PROBE_BYTES` in it, or raise an
    :class:`OutputError` naming the path and why."""
    folder = Path(folder)
    for part in (folder, *folder.parents):
        if part.exists() and not part.is_dir():
            raise OutputError(f"{part} is a file, expected a folder: cannot write the results into {folder} "
                              "(give --out a folder)", path=str(part))
        if part.exists():
            break
    probe = folder / f"{PROBE_NAME}.{os.getpid()}"
    write_bytes(probe, bytes(PROBE_BYTES))
    try:
        probe.unlink()
    except OSError as exc:
        raise output_error(probe, exc) from exc


def is_probe(name: str) -> bool:
    """Whether a file name is a probe file of :func:`check_writable` (left by a killed check)."""
    return name == PROBE_NAME or name.startswith(PROBE_NAME + ".")


def remove_stale_temporaries(folders: Iterable[str | Path], started: float, alone: bool) -> list[Path]:
    """Remove the temporary files of interrupted writes under ``folders``: those modified before
    ``started`` (a ``time.time()``) when ``alone`` (no other run holds the output), else those
    untouched for :data:`STALE_TEMP_AGE_S` before it. Returns the paths removed."""
    cutoff = started if alone else started - STALE_TEMP_AGE_S
    removed = []
    for folder in folders:
        for root, _dirs, files in os.walk(folder):
            for name in files:
                if not (is_temporary(name) or is_probe(name)):
                    continue
                path = Path(root) / name
                with contextlib.suppress(FileNotFoundError):   # another run may have removed it
                    if path.stat().st_mtime < cutoff:
                        path.unlink()
                        removed.append(path)
    return removed


def open_lock_file(path: Path) -> int:
    """A read-write descriptor of the lock file ``path`` (created if absent, mode 0o666 less the
    umask), for ``flock``; an OutputError naming it when it cannot be opened."""
    try:
        return os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise output_error(path, exc) from exc


def _lock(cache: Path) -> tuple[int | None, bool]:
    """(descriptor holding a shared lock on cache/run.lock, whether no other run held it), or
    (None, False) where the system has no ``flock`` (then only old temporaries are removed)."""
    try:
        import fcntl
    except ImportError:   # not POSIX
        return None, False
    fd = open_lock_file(cache / LOCK_NAME)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        alone = True
    except OSError:   # another run holds it (or the file system has no locks)
        alone = False
    return fd, alone


def _share(fd: int | None) -> None:
    if fd is None:
        return
    import fcntl

    with contextlib.suppress(OSError):
        fcntl.flock(fd, fcntl.LOCK_SH)


@contextlib.contextmanager
def output_session(out: str | Path, suites: Iterable[str],
                   log: Callable[[str], None] | None = None) -> Iterator[None]:
    """Check, lock and clean the output folders of a run (see the module docstring); nested
    sessions of one process on the same ``out`` share the outer one."""
    key = Path(out).resolve()
    if key in _HELD:   # checked, locked and cleaned by the outer session
        yield
        return
    started = time.time()
    folders = output_folders(out, suites)
    for folder in folders:
        check_writable(folder)
    fd, alone = _lock(folders[0])
    removed = remove_stale_temporaries(folders, started, alone)
    _share(fd)
    if removed and log is not None:
        log(f"removed {len(removed)} temporary file(s) an interrupted run left (first: {removed[0]})")
    _HELD[key] = fd
    try:
        yield
    finally:
        _HELD.pop(key)
        if fd is not None:
            os.close(fd)   # releases the lock
