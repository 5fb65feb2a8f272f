"""The result cache: one entry per (suite, method row, dataset, sequence), keyed by a hash of
everything that determines the predictions, written atomically.

An entry is two files under ``OUT/.cache/predictions/``: ``<key>.npz`` (the arrays) and
``<key>.json`` (what produced them, frame names, per-frame ``info``). The JSON is written
last and is the commit marker: an entry without it (a run killed between the two writes) is
absent, and is recomputed. Metrics are never cached: they are recomputed from the cached
predictions on every run, so changing a metric protocol costs no prediction.
"""
from __future__ import annotations

import hashlib
import inspect
import json
import math
import sys
from collections.abc import Callable, Mapping
from collections.abc import Sequence as SequenceABC
from pathlib import Path
from typing import Any

import numpy as np

from ..io.atomic import write_json, write_npz
from ..types import Prediction

#: Bump when the harness changes what a cached prediction means.
HARNESS_CACHE_VERSION = 1
#: The suffix of a damaged entry's files, moved aside (kept for inspection, never read).
DAMAGED_SUFFIX = ".damaged"


def stable_hash(obj: Any, length: int = 16) -> str:
    """sha256 of a canonical JSON form (sorted keys; Enums by value; sets sorted)."""
    return hashlib.sha256(json.dumps(_canonical(obj), sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:length]


def to_plain(obj: Any) -> Any:
    """JSON-ready plain data (Enums by value, mappings as dicts, sets sorted, arrays as lists)."""
    return _canonical(obj)


def _canonical(obj: Any) -> Any:
    import enum

    if isinstance(obj, enum.Enum):
        return _canonical(obj.value)
    if isinstance(obj, Mapping):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (set, frozenset)):
        return sorted(_canonical(v) for v in obj)
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    return repr(obj)


_SOURCE_HASHES: dict[tuple[bool, tuple[str, ...]], str] = {}


def code_version(obj: Any) -> dict[str, str]:
    """What identifies the code of a method: its distribution version, a hash of the Python
    files in the folder of the module defining its class, and a hash of every Python file of
    its top-level package, sub-packages included (``sfmbench`` for the built-in methods: its
    loaders and views shape what a method is given; a plugin's helpers in other folders of its
    package). An edit to any of them invalidates the method's cache.

    The folder's hash is taken once per process, when a class from that folder is first seen
    (right after its module was imported): a file edited while a long run goes on must not
    label results of the code in memory with the hash of the code on disk, and sibling classes
    of one module (SfM-Net's variants) share the hash of the code imported with the first.
    """
    cls = obj if isinstance(obj, type) else type(obj)
    return _code_version(cls)


def _python_files_hash(folders: tuple[str, ...], recursive: bool) -> str:
    """A hash of the ``*.py`` files in ``folders`` (and their sub-folders with ``recursive``),
    by path relative to their folder and content; taken once per process."""
    key = (recursive, folders)
    if key not in _SOURCE_HASHES:
        h = hashlib.sha256()
        for folder in folders:
            base = Path(folder)
            for file in sorted(base.rglob("*.py") if recursive else base.glob("*.py")):
                h.update(file.relative_to(base).as_posix().encode() + b"\0" + file.read_bytes())
        _SOURCE_HASHES[key] = h.hexdigest()[:16]
    return _SOURCE_HASHES[key]


def _code_version(cls: type) -> dict[str, str]:
    import importlib.metadata as md

    module = inspect.getmodule(cls)
    out = {"class": f"{cls.__module__}.{cls.__qualname__}"}
    top = cls.__module__.split(".")[0]
    try:
        dists = md.packages_distributions().get(top, [])
        out["distribution"] = f"{dists[0]}=={md.version(dists[0])}" if dists else top
    except Exception:  # noqa: BLE001 - metadata is best effort
        out["distribution"] = top
    path = getattr(module, "__file__", None)
    if path:
        out["source"] = _python_files_hash((str(Path(path).resolve().parent),), recursive=False)
    package_path = getattr(sys.modules.get(top), "__path__", None)  # None for a single-file module
    folders = tuple(sorted(str(Path(p).resolve()) for p in package_path or () if Path(p).is_dir()))
    if folders:
        out["package"] = _python_files_hash(folders, recursive=True)
    return out


class ResultStore:
    """Predictions per entry key, in ``root`` (created on first write); ``log`` hears of damaged
    entries moved aside."""

    def __init__(self, root: str | Path, log: Callable[[str], None] | None = None):
        self.root = Path(root)
        self.log = log

    def _paths(self, key: str) -> tuple[Path, Path]:
        return self.root / f"{key}.npz", self.root / f"{key}.json"

    def has(self, key: str) -> bool:
        npz, meta = self._paths(key)
        return npz.is_file() and meta.is_file()

    def save(self, key: str, predictions: SequenceABC[Prediction], meta: Mapping[str, Any]) -> None:
        """Write the arrays, then the JSON marker (both atomically)."""
        arrays: dict[str, np.ndarray] = {}
        infos = []
        for i, p in enumerate(predictions):
            for field in ("depth", "cam1_from_cam0", "masks", "flow"):
                value = getattr(p, field)
                if value is not None:
                    arrays[f"{field}_{i:06d}"] = np.asarray(value, dtype=np.float64 if field == "cam1_from_cam0" else np.float32)
            infos.append(_canonical(dict(p.info)))
        npz, marker = self._paths(key)
        write_npz(npz, **arrays)
        write_json(marker, {**_canonical(dict(meta)), "n_predictions": len(predictions), "info": infos})

    def load(self, key: str) -> tuple[list[Prediction], dict[str, Any]]:
        npz, marker = self._paths(key)
        meta = json.loads(marker.read_text(encoding="utf-8"))
        n = int(meta["n_predictions"])
        fields: list[dict[str, Any]] = [{} for _ in range(n)]
        with np.load(npz, allow_pickle=False) as data:
            for name in data.files:
                field, index = name.rsplit("_", 1)
                fields[int(index)][field] = data[name]
        preds = [Prediction(**fields[i], info=meta["info"][i]) for i in range(n)]
        return preds, meta

    def load_intact(self, key: str, n_frames: int) -> tuple[list[Prediction], dict[str, Any]] | None:
        """The entry's predictions and meta, or None when it is absent or damaged (unreadable,
        truncated, or not ``n_frames`` predictions): a damaged entry is moved aside (suffix
        ``.damaged``) so that it is computed again, instead of failing every later run."""
        if not self.has(key):
            return None
        try:
            preds, meta = self.load(key)
            if len(preds) != n_frames:
                raise ValueError(f"{len(preds)} predictions for {n_frames} frames")
            return preds, meta
        except Exception as exc:  # noqa: BLE001 - any damage means: compute it again
            for path in self._paths(key):
                if path.exists():
                    path.replace(path.with_name(path.name + DAMAGED_SUFFIX))
            if self.log is not None:
                reason = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
                self.log(f"{self._paths(key)[0]}: damaged cache entry ({reason}); moved aside "
                         f"({DAMAGED_SUFFIX}) and computed again")
            return None
