"""Errors a user can act on. The CLI prints their message and exits with status 2."""
from __future__ import annotations


class SfmbenchError(Exception):
    """Base class: a message that names the file or input and what was expected."""


class DatasetError(SfmbenchError):
    """A dataset folder or file is missing, unreadable or not in the expected layout."""


class InputError(SfmbenchError):
    """A user-supplied file (predictions, trajectories) is malformed or inconsistent."""


class PluginError(SfmbenchError):
    """A model plugin failed to load, or returned outputs of the wrong kind or shape."""


class OutputError(SfmbenchError):
    """A file or folder of the output (``--out``, a cache, an export) cannot be written: the disk
    is full, the folder is read-only, or a part of the path is a file. ``path`` is the file that
    could not be written, ``errno`` the system's error number (None where there was none)."""

    def __init__(self, message: str, path: str | None = None, errno: int | None = None):
        super().__init__(message)
        self.path, self.errno = path, errno
