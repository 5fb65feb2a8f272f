"""Atomic writes: a result file is either complete or absent, never half-written.

Every failure of the system to write (a full disk, a read-only folder, a path through a file)
is raised as :class:`~sfmbench.errors.OutputError` naming the file, so no caller has to turn an
``OSError`` without a file name (``write(2)`` on a full disk names none) into a message.
A write interrupted before its rename (``kill -9``) leaves a temporary file named
``.<name>.<8 random characters>.tmp`` beside the target (:func:`is_temporary`), never the
target itself half-written.
"""
from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputError

#: The suffix of the temporary file of a write in progress (``.<name>.XXXXXXXX.tmp``).
TEMP_SUFFIX = ".tmp"
#: ``tempfile.mkstemp``'s random part: 8 characters of ``[a-z0-9_]``.
_TEMP_NAME = re.compile(r"^\..+\.[a-z0-9_]{8}" + re.escape(TEMP_SUFFIX) + "$")
#: Errors of a full disk (no space; the user's quota exhausted).
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})
_REASONS = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "the disk quota is exhausted",
            errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
            errno.EPERM: "operation not permitted", errno.ENOTDIR: "a part of the path is a file, not a folder",
            errno.EEXIST: "a part of the path is a file, not a folder"}


def is_temporary(name: str) -> bool:
    """Whether a file name is that of an atomic write's temporary file (:func:`atomic_path`)."""
    return _TEMP_NAME.match(name) is not None


#: numpy's message for a write(2) that wrote less than asked (a full disk), an OSError without errno.
_SHORT_WRITE = re.compile(r"\d+ requested and \d+ written")


def output_error(path: str | Path, exc: OSError) -> OutputError:
    """An :class:`OutputError` naming ``path`` and why the system refused to write it."""
    number = exc.errno
    reason = _REASONS.get(number) or exc.strerror or str(exc)
    if number is None and _SHORT_WRITE.search(str(exc)):   # np.save on a full disk
        number = errno.ENOSPC
        reason = f"{_REASONS[number]} (a short write: {exc})"
    where = f" (at {exc.filename})" if exc.filename and str(exc.filename) != str(path) and \
        not is_temporary(Path(str(exc.filename)).name) else ""
    return OutputError(f"{path}: cannot write: {reason}{where}", path=str(path), errno=number)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[str]:
    """Yield a temporary file name in the target's folder; rename it onto ``path`` on success.

    The file's data reach the disk before the rename and the rename before we return (fsync of
    the file and, where the system allows, of its folder), so a crash leaves the old file or
    the complete new one, never a renamed but empty one. The file gets the permissions a plain
    ``open`` would give (``mkstemp`` makes it private to its owner).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
    except OSError as exc:  # a path through a file (FileExistsError, NotADirectoryError), read-only, full
        raise output_error(path, exc) from exc
    os.close(fd)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
        with contextlib.suppress(OSError):  # folders cannot be opened or synced on every system
            dfd = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):  # the file could not be made: name it
            raise output_error(path, exc) from exc
        raise


def write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


def write_json(path: str | Path, obj: Any) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def write_npz(path: str | Path, **arrays: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)


def write_npy(path: str | Path, array: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.save(fh, array)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj)}")
