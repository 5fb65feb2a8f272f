"""Dataset loaders for the official on-disk layouts (KITTI raw / stereo 2012 / stereo 2015 /
odometry, TUM RGB-D, FBMS/BMS MoSeg).

    from sfmbench.data import FORMATS, load_dataset, check_dataset, preflight, CheckReport

Each format module has ``NAME``, ``EXPECTED_LAYOUT`` (a text tree), ``check(root) ->
list[str]`` (problems, empty = OK: the layout and the index files, text only) and
``load(root, split=None, **options) -> list[Sequence]`` (frames are
:class:`~sfmbench.types.LazyFrames`, read on access, with each frame's files by role).
:func:`preflight` adds the checks of every frame's files from their headers
(:mod:`sfmbench.data.preflight`): what a run must know before it computes.
The scene generator (``sfmbench.data.synth``) is not imported here.
"""
from __future__ import annotations

import difflib
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

from ..errors import DatasetError
from ..types import Sequence
from . import kitti_odometry, kitti_raw, kitti_stereo, moseg, tum_rgbd
from . import preflight as _preflight

FORMATS: dict[str, ModuleType | Any] = {
    "kitti_raw": kitti_raw,
    "kitti_stereo_2012": kitti_stereo.STEREO_2012,
    "kitti_stereo_2015": kitti_stereo.STEREO_2015,
    "kitti_odometry": kitti_odometry,
    "tum_rgbd": tum_rgbd,
    "moseg": moseg,
}

__all__ = ["FORMATS", "CheckReport", "check_dataset", "check_options", "dataset_notes", "load_dataset", "loader_options",
           "format_module", "preflight", "preflight_sequences"]


def format_module(fmt: str):
    """The loader for format ``fmt``; unknown names answered with the close matches."""
    try:
        return FORMATS[fmt]
    except KeyError:
        close = difflib.get_close_matches(str(fmt), list(FORMATS), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise DatasetError(f"unknown dataset format {fmt!r}{hint} (known: {', '.join(FORMATS)})") from None


def load_dataset(fmt: str, root: str | Path, *, split: str | Path | None = None, **options: Any) -> list[Sequence]:
    """Load the dataset at ``root`` in format ``fmt`` -> list of Sequences.

    Raises DatasetError (with the expected layout in the message) when the layout is wrong.
    ``split`` and ``options`` are format-specific (see each module's docstring).
    """
    module = format_module(fmt)
    check_options(fmt, options)
    return module.load(Path(root), split=split, **options)


@dataclass(frozen=True)
class CheckReport:
    """Result of :func:`check_dataset`: ``ok``, the ``problems`` found, the ``expected_layout``
    text and a one-paragraph ``summary`` of what was found."""

    ok: bool
    problems: list[str] = field(default_factory=list)
    expected_layout: str = ""
    summary: str = ""


MAX_LISTED_SEQUENCES = 10


def dataset_notes(sequences: list[Sequence]) -> list[str]:
    """What a loaded dataset lacks or was given in place of its files, once each: the loaders'
    ``Sequence.meta["notes"]`` (a calibration fallback, a camera picked, no poses), naming the
    sequences where a note holds for some of them only, and how many sequences have a single
    frame (no pair for the methods that need one)."""
    where: dict[str, list[str]] = {}
    for seq in sequences:
        for note in seq.meta.get("notes", ()):
            where.setdefault(note, []).append(seq.name)
    notes = [note if len(names) == len(sequences) else f"{note} (sequence{'s' if len(names) > 1 else ''} "
             f"{', '.join(names[:MAX_LISTED_SEQUENCES])}{', ...' if len(names) > MAX_LISTED_SEQUENCES else ''})"
             for note, names in where.items()]
    single = [s.name for s in sequences if len(s.frames) == 1]
    if single:
        notes.append(f"{len(single)} of {len(sequences)} sequence(s) have a single frame (e.g. {single[0]}): "
                     "methods that need a pair give no estimate there")
    return notes


def loader_options(fmt: str) -> list[str]:
    """The options ``load_dataset(fmt, ...)`` takes (keyword arguments of the format's ``load``)."""
    params = inspect.signature(format_module(fmt).load).parameters
    return [n for n, p in params.items() if p.kind is inspect.Parameter.KEYWORD_ONLY]


def check_options(fmt: str, options: dict[str, Any]) -> None:
    """A DatasetError naming any option the format's loader does not take, with close matches."""
    known = loader_options(fmt)
    for name in options:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise DatasetError(f"{fmt}: no loader option {name!r}{hint} (its options: {', '.join(known) or 'none'})")


def preflight_sequences(sequences: list[Sequence]) -> list[str]:
    """The pre-flight problems of loaded sequences (:mod:`sfmbench.data.preflight`: every
    frame's files from their headers, then the format's own ``preflight_sequence``), in order."""
    problems: list[str] = []
    for seq in sequences:
        problems += _preflight.sequence_problems(seq)
        extra = getattr(FORMATS.get(seq.dataset), "preflight_sequence", None)
        if extra is not None:
            problems += extra(seq)
    return problems


def _layout_problems(module, fmt: str, root: Path, options: dict[str, Any]) -> list[str]:
    """The format's ``check`` of the layout and index files, with the loader options it takes
    (the options checked against the loader first)."""
    check_options(fmt, options)
    check_params = inspect.signature(module.check).parameters
    return list(module.check(root, **{k: v for k, v in options.items() if k in check_params}))


def preflight(fmt: str, root: str | Path, *, split: str | Path | None = None, **options: Any) -> list[str]:
    """Every problem a run on ``root`` would meet before it computes, without decoding a frame:
    the layout and index files (the format's ``check``), then every frame's files from their
    headers (:func:`preflight_sequences`). Empty = fine."""
    module = format_module(fmt)
    root = Path(root)
    problems = _layout_problems(module, fmt, root, options)
    if problems:
        return problems
    try:
        sequences = module.load(root, split=split, **options)
    except DatasetError as exc:
        return [str(exc)]
    return preflight_sequences(sequences)


def check_dataset(fmt: str, root: str | Path, *, files: bool = True, **options: Any) -> CheckReport:
    """Check the layout under ``root``, load it (with the loader ``options``), check every
    frame's files from their headers (:func:`preflight_sequences`) and decode the first frame of
    each sequence; ``files=False`` checks the layout and index files only (to recognise a layout)."""
    module = format_module(fmt)
    root = Path(root)
    problems = _layout_problems(module, fmt, root, options)
    if problems:
        return CheckReport(False, problems, module.EXPECTED_LAYOUT, "")
    try:
        sequences = module.load(root, **options)
    except DatasetError as exc:
        return CheckReport(False, [str(exc)], module.EXPECTED_LAYOUT, "")
    if not sequences:
        return CheckReport(False, [f"{root}: no sequences found"], module.EXPECTED_LAYOUT, "")
    lines = []
    n_frames = 0
    for i, seq in enumerate(sequences):
        n_frames += len(seq)
        found = preflight_sequences([seq]) if files else []
        problems += found
        if found or not files:  # the first frame's decode would report the same files again
            if i < MAX_LISTED_SEQUENCES and not found:
                lines.append(f"  {seq.name}: {len(seq)} frames (files not checked)")
            continue
        try:
            first = seq.frames[0]
        except DatasetError as exc:
            problems.append(str(exc))
            continue
        if i < MAX_LISTED_SEQUENCES:
            lines.append(_describe(seq, first))
    if len(sequences) > MAX_LISTED_SEQUENCES:
        lines.append(f"  ... and {len(sequences) - MAX_LISTED_SEQUENCES} more")
    head = f"{fmt}: {len(sequences)} sequence(s), {n_frames} frame(s) under {root}"
    notes = dataset_notes(sequences)
    if notes:
        head += "\n" + "\n".join(f"  note: {n}" for n in notes)
    return CheckReport(not problems, problems, module.EXPECTED_LAYOUT, "\n".join([head, *lines]))


def _describe(seq: Sequence, first) -> str:
    K = seq.intrinsics
    parts = [f"  {seq.name}: {len(seq)} frames {K.width}x{K.height}, fx={K.fx:.4f}"]
    if seq.baseline_m is not None:
        parts.append(f"baseline={seq.baseline_m:.4f} m")
    if seq.right_frames is not None:
        parts.append("stereo")
    if seq.meta.get("depth_source"):
        parts.append(f"depth from {seq.meta['depth_source']}")
    truth = [n for n in ("depth", "world_from_cam", "instance_mask", "flow") if getattr(first, n) is not None]
    parts.append("first frame has " + (", ".join(truth) if truth else "no ground truth"))
    return ", ".join(parts)
