"""Where a suite's data comes from, its fingerprint, and the views methods are allowed to see.

Resolution, per dataset format, first match wins:

1. ``--data-root DIR``: ``DIR/<format>/`` if it exists, else ``DIR`` itself when it passes
   ``check_dataset(format, DIR)``;
2. the format's environment variable (:data:`ENV_VARS`);
3. only when neither a data root nor that variable was given: the built-in scenes, generated
   once per format by ``sfmbench.data.synth.write_format`` into ``$SFMBENCH_CACHE`` (default
   ``~/.cache/sfmbench``) ``/synth/<preset>-<seed>-<generator code hash>/<format>/``.

A data root that lacks a format the suite needs is an error (never a silent fallback to
built-in data). Which source each dataset came from is recorded and printed in every table.
"""
from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterable, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, replace
from pathlib import Path

from typing import Any

from ..errors import DatasetError, InputError
from ..types import Frame, LazyFrames, Sequence, Supervision

ENV_VARS: dict[str, str] = {
    "kitti_raw": "SFMBENCH_KITTI_RAW",
    "kitti_stereo_2012": "SFMBENCH_KITTI_2012",
    "kitti_stereo_2015": "SFMBENCH_KITTI_2015",
    "kitti_odometry": "SFMBENCH_KITTI_ODOMETRY",
    "tum_rgbd": "SFMBENCH_TUM",
    "moseg": "SFMBENCH_MOSEG",
}
#: One calibration file for every image of a KITTI stereo dataset (the loader option
#: ``calibration``), for a copy without the benchmark's calibration download.
CALIBRATION_ENV_VARS: dict[str, str] = {
    "kitti_stereo_2012": "SFMBENCH_KITTI_2012_CALIB",
    "kitti_stereo_2015": "SFMBENCH_KITTI_2015_CALIB",
}
CACHE_ENV = "SFMBENCH_CACHE"
DEFAULT_CACHE = Path("~/.cache/sfmbench")
#: Seed of the built-in scenes (method seeds come from --seed; the data stays fixed).
DATA_SEED = 0
#: Files up to this size with these suffixes are hashed by content; others by size and mtime.
_CONTENT_HASH_MAX_BYTES = 1 << 20
_CONTENT_HASH_SUFFIXES = {".txt", ".dat", ".json", ".csv", ".yaml", ".yml"}

SOURCE_BUILTIN = "built-in"
SOURCE_REAL = "real"
SOURCE_GIVEN = "given"


@dataclass(frozen=True)
class DataSource:
    """A resolved dataset root. ``origin`` says how it was found (for the table header)."""

    fmt: str
    root: Path
    kind: str          # SOURCE_BUILTIN or SOURCE_REAL
    origin: str        # "--data-root", "$SFMBENCH_TUM", "built-in preset default, seed 0"


def cache_dir() -> Path:
    """The folder for generated scenes (``$SFMBENCH_CACHE`` or ``~/.cache/sfmbench``)."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else DEFAULT_CACHE.expanduser()


def _hash_files(paths: Iterable[Path], base: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(paths):
        rel = path.relative_to(base).as_posix()
        h.update(rel.encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def synth_code_hash() -> str:
    """Hash of the generator's source (a changed generator writes a new cache folder)."""
    import sfmbench.data.synth as synth

    base = Path(synth.__file__).resolve().parent
    return _hash_files(base.rglob("*.py"), base)[:12]


def builtin_root(fmt: str, preset: str, seed: int = DATA_SEED) -> Path:
    """The built-in ``fmt`` dataset, generated on first use with ``sfmbench.data.synth.write_format``
    (idempotent: the generator writes its completion marker last and skips finished datasets),
    under a lock (:func:`~sfmbench.runner.unit_lock.unit_lock`) so that concurrent runs generate it once."""
    from sfmbench.data.synth import write_format

    from .unit_lock import unit_lock

    target = cache_dir() / "synth" / f"{preset}-{seed}-{synth_code_hash()}" / fmt
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        # two runs starting together on a fresh cache: one generates, the other waits and finds it done
        with unit_lock(target.parent, f"synth-{fmt}"):
            return Path(write_format(target, fmt, preset=preset, seed=seed))
    except ImportError as exc:
        raise DatasetError(f"the built-in scene generator cannot write {fmt} ({exc}); "
                           f"give a real dataset with --data-root or ${ENV_VARS.get(fmt, '?')}") from exc


def resolve_sources(formats: Iterable[str], *, data_root: str | Path | None, preset: str,
                    environ: Mapping[str, str] | None = None,
                    options: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, DataSource]:
    """Resolve every needed format to a :class:`DataSource` (see the module docstring);
    ``options`` (format -> loader options) are those the layout of ``--data-root`` is checked with."""
    environ = os.environ if environ is None else environ
    out: dict[str, DataSource] = {}
    for fmt in dict.fromkeys(formats):
        source = None
        if data_root is not None:
            source = _from_data_root(fmt, Path(data_root).expanduser(), dict((options or {}).get(fmt, {})))
        var = ENV_VARS.get(fmt)
        if source is None and var and environ.get(var):
            root = Path(environ[var]).expanduser()
            if not root.is_dir():
                raise DatasetError(f"${var} points at {root}, which is not a folder (expected a {fmt} dataset root)")
            source = DataSource(fmt, root, SOURCE_REAL, f"${var}")
        if source is None:
            if data_root is not None:
                raise DatasetError(
                    f"--data-root {data_root}: no {fmt} dataset there (looked for {Path(data_root) / fmt}/ "
                    f"and for {data_root} itself in the {fmt} layout); set ${var} or add that folder. "
                    "Run `sfmbench data check ROOT --format " + fmt + "` for the expected layout.")
            source = DataSource(fmt, builtin_root(fmt, preset), SOURCE_BUILTIN,
                                f"built-in scenes, preset {preset}, seed {DATA_SEED}")
        out[fmt] = source
    return out


def _from_data_root(fmt: str, root: Path, options: dict[str, Any]) -> DataSource | None:
    if not root.is_dir():
        raise DatasetError(f"--data-root {root} is not a folder")
    if (root / fmt).is_dir():
        return DataSource(fmt, root / fmt, SOURCE_REAL, "--data-root")
    from sfmbench.data import check_dataset

    try:
        report = check_dataset(fmt, root, files=False, **options)
    except DatasetError:
        return None
    return DataSource(fmt, root, SOURCE_REAL, "--data-root") if report.ok else None


def fingerprint(root: str | Path) -> str:
    """A hash of a dataset folder: every file's relative path and size; small text files
    (calibration, splits, poses, timestamps) by content, the rest by size and mtime.

    Cheap on real datasets (no image is read); regenerating or editing a text file changes it.
    Symlinked folders are followed (KITTI copies often link their date or drive folders), each
    real folder once.
    """
    root = Path(root)
    h = hashlib.sha256()
    for path in sorted(_files_following_links(root)):
        rel = path.relative_to(root).as_posix()
        st = path.stat()
        h.update(f"{rel}\0{st.st_size}\0".encode())
        if path.suffix.lower() in _CONTENT_HASH_SUFFIXES and st.st_size <= _CONTENT_HASH_MAX_BYTES:
            h.update(hashlib.sha256(path.read_bytes()).digest())
        else:
            h.update(str(st.st_mtime_ns).encode())
    return h.hexdigest()[:16]


def content_fingerprint(root: str | Path) -> str:
    """A hash of every file under ``root`` by relative path and content (for the built-in scenes,
    whose files are rewritten with new times but the same bytes)."""
    root = Path(root)
    return _hash_files(_files_following_links(root), root)[:16]


def _files_following_links(root: Path) -> list[Path]:
    """Every file under ``root`` (as paths under ``root``), through symlinked folders, each real
    folder visited once (a link loop ends there)."""
    out: list[Path] = []
    seen: set[str] = set()
    for folder, dirs, files in os.walk(root, followlinks=True):
        real = os.path.realpath(folder)
        if real in seen:
            dirs[:] = []
            continue
        seen.add(real)
        dirs.sort()
        out += [Path(folder) / f for f in files if (Path(folder) / f).is_file()]
    return out


def sequences_fingerprint(seqs: Iterable[Sequence]) -> str:
    """A hash of sequences given in code: names, intrinsics, every frame's image and ground truth."""
    import numpy as np

    h = hashlib.sha256()
    for seq in seqs:
        h.update(f"{seq.name}\0{seq.dataset}\0{seq.intrinsics}\0{seq.baseline_m}\0".encode())
        for frame in seq.frames:
            h.update(frame.name.encode() + b"\0")
            for arr in (frame.image, frame.depth, frame.world_from_cam, frame.instance_mask, frame.flow):
                h.update(b"-" if arr is None else np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()[:16]


def select_test_datasets(suite, only: SequenceABC[str] | None) -> tuple[list, list[tuple[Any, str]]]:
    """(the suite's test DataRefs to run, [(DataRef, why skipped)]) for ``--datasets``.

    ``only`` holds format names (``kitti_stereo_2015``) or table labels (``KITTI 2015``); None runs
    every test dataset. A name the suite does not test is an InputError listing its datasets.
    """
    if not only:
        return list(suite.test), []
    known = {r.fmt for r in suite.test} | {r.label for r in suite.test}
    unknown = [n for n in only if n not in known]
    if unknown:
        listing = ", ".join(f"{r.fmt} ({r.label})" for r in suite.test)
        raise InputError(f"--datasets {', '.join(unknown)}: suite {suite.name} tests {listing}")
    keep = [r for r in suite.test if r.fmt in only or r.label in only]
    skipped = [(r, f"not run: --datasets {','.join(only)}") for r in suite.test if r not in keep]
    return keep, skipped


def effective_options(ref, cli: Mapping[str, Any] | None, environ: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The loader options a dataset is read with: the suite's (``DataRef.options``), then the
    calibration file of :data:`CALIBRATION_ENV_VARS`, then ``--data-option`` (last wins)."""
    environ = os.environ if environ is None else environ
    out = dict(ref.options)
    var = CALIBRATION_ENV_VARS.get(ref.fmt)
    if var and environ.get(var):
        out["calibration"] = str(Path(environ[var]).expanduser())
    out.update(dict(cli or {}))
    return out


def data_notes(options: Mapping[str, Any], sequences: SequenceABC[Sequence]) -> list[str]:
    """What the tables say about a dataset as loaded: the loader options in effect (the suite's,
    the environment's, ``--data-option``) and the loaders' notes (a calibration fallback, the
    camera picked, missing poses)."""
    from sfmbench.data import dataset_notes

    notes = [f"loaded with {k}={v}" for k, v in sorted(options.items())]
    return notes + dataset_notes(list(sequences))


def split_file(source: DataSource, split: str | None) -> Path | None:
    """The split file for ``split`` (``<root>/splits/<split>.txt``), or None for all of the data."""
    if split is None:
        return None
    path = source.root / "splits" / f"{split}.txt"
    if not path.is_file():
        raise DatasetError(f"{source.fmt} at {source.root}: split file {path} not found "
                           f"(the suite uses the {split!r} split; expected lines '<drive> <frame>')")
    return path


def sequence_matches(name: str, wanted: str) -> bool:
    """Whether sequence ``name`` is the ``wanted`` one: the same name, or one ending in ``_`` +
    ``wanted`` (``freiburg1_desk`` picks ``rgbd_dataset_freiburg1_desk``, not ``..._desk2``)."""
    return name == wanted or name.endswith("_" + wanted)


def load_sequences(source: DataSource, *, split: str | None = None, names: SequenceABC[str] = (),
                   max_sequences: int | None = None, max_frames: int | None = None,
                   options: Mapping[str, object] | None = None, chosen: SequenceABC[str] | None = None) -> list[Sequence]:
    """Load a dataset through ``sfmbench.data.load_dataset`` and apply the suite's selection.

    ``names``: the suite's sequences (:func:`sequence_matches`, the paper's TUM rooms), applied on
    real data only (the built-in rooms are named by the generator). ``chosen``: the user's
    ``--sequences``, which replace ``names`` on any data, each one required to match. Sequences
    are sorted by name; ``max_sequences`` keeps the first ones, ``max_frames`` truncates each.
    """
    from sfmbench.data import load_dataset

    seqs = load_dataset(source.fmt, source.root, split=split_file(source, split), **dict(options or {}))
    if chosen:
        unmatched = [n for n in chosen if not any(sequence_matches(s.name, n) for s in seqs)]
        if unmatched:
            listing = ", ".join(sorted(s.name for s in seqs)[:20])
            raise InputError(f"--sequences {', '.join(unmatched)}: no such sequence in {source.fmt} at {source.root} "
                             f"(it has {listing})")
        seqs = [s for s in seqs if any(sequence_matches(s.name, n) for n in chosen)]
    elif names and source.kind == SOURCE_REAL:
        seqs = [s for s in seqs if any(sequence_matches(s.name, n) for n in names)]
        if not seqs:
            raise DatasetError(f"{source.fmt} at {source.root}: none of the sequences {list(names)} found "
                               "(--sequences picks others)")
    seqs = sorted(seqs, key=lambda s: s.name)
    if max_sequences is not None:
        seqs = seqs[:max_sequences]
    if max_frames is not None:
        seqs = [truncate(s, max_frames) for s in seqs]
    if not seqs:
        raise DatasetError(f"{source.fmt} at {source.root}: no sequences to score")
    return seqs


def preflight_test_sets(test_sets: Mapping[str, SequenceABC[Sequence]], sources: Mapping[str, DataSource]) -> None:
    """The pre-flight check of a suite's test data, before any row runs
    (:func:`sfmbench.data.preflight_sequences`: every scored frame's files from their headers,
    nothing decoded): a DatasetError listing every file with a problem, so that a run fails in
    seconds instead of after computing. Sequences given in code (no files) pass."""
    from sfmbench.data import preflight_sequences
    from sfmbench.data.preflight import listing

    for fmt, seqs in test_sets.items():
        problems = preflight_sequences(list(seqs))
        if problems:
            src = sources.get(fmt)
            where = f" at {src.root}" if src is not None and src.kind != SOURCE_GIVEN else ""
            raise DatasetError(f"{fmt}{where}: {len(problems)} problem(s) in the test data, found before "
                               f"computing anything (`sfmbench data check ROOT --format {fmt}` lists them all):\n"
                               + listing(problems))


def truncate(seq: Sequence, n: int) -> Sequence:
    """The first ``n`` frames of a sequence (and of its stereo partner)."""
    if len(seq.frames) <= n:
        return seq
    right = None if seq.right_frames is None else seq.right_frames[:n]
    return replace(seq, frames=seq.frames[:n], right_frames=right)


# --- what a method may see ------------------------------------------------------------------

_GT_FIELDS = ("depth", "world_from_cam", "flow", "instance_mask")


def _strip_frame(frame: Frame, keep: frozenset[str]) -> Frame:
    changes = {f: None for f in _GT_FIELDS if f not in keep and getattr(frame, f) is not None}
    return frame.with_(**changes) if changes else frame


def map_frames(frames: SequenceABC[Frame], fn: Callable[[Frame], Frame]) -> LazyFrames:
    """``fn`` applied to each frame as it loads (nothing is loaded here; the names carry over)."""
    names = frames.names if isinstance(frames, LazyFrames) else [f.name for f in frames]

    def loader(i: int):
        return lambda: fn(frames[i])

    return LazyFrames([loader(i) for i in range(len(frames))], names)


def _wrap(frames: SequenceABC[Frame], keep: frozenset[str]) -> LazyFrames:
    return map_frames(frames, lambda frame: _strip_frame(frame, keep))


def _view(seq: Sequence, keep: frozenset[str], stereo: bool) -> Sequence:
    right = _wrap(seq.right_frames, keep) if (stereo and seq.right_frames is not None) else None
    return replace(seq, frames=_wrap(seq.frames, keep), right_frames=right,
                   baseline_m=seq.baseline_m if stereo else None)


def training_view(seq: Sequence, granted: frozenset[Supervision]) -> Sequence:
    """The sequence with only the ground truth a row is granted (depth, poses, flow, stereo,
    moving-object instance masks). Frames load lazily, so memory stays flat.
    """
    keep = set()
    if Supervision.DEPTH in granted:
        keep.add("depth")
    if Supervision.EGOMOTION in granted:
        keep.add("world_from_cam")
    if Supervision.FLOW in granted:
        keep.add("flow")
    if Supervision.MASKS in granted:
        keep.add("instance_mask")
    return _view(seq, frozenset(keep), Supervision.STEREO in granted)


def prediction_view(seq: Sequence, inputs: frozenset[str]) -> Sequence:
    """The sequence a method predicts on: images, intrinsics, timestamps, and only the
    sensor inputs the dataset reference allows (``"depth"`` for TUM's Kinect, ``"stereo"``)."""
    keep = frozenset(f for f in _GT_FIELDS if f in inputs)
    return _view(seq, keep, "stereo" in inputs)
