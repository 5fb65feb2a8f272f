"""Berkeley / Freiburg motion segmentation (BMS-26, FBMS-59) in the official layout.

One :class:`~sfmbench.types.Sequence` per sequence folder: the frames ``<seq>_<NN>.jpg``
(or ``.ppm``/``.png``; in the order of ``<seq>.bmf`` when present, else natural name order)
and ``GroundTruth/<seq>Def.dat``, the definition file the official evaluation
(MoSegEval) reads::

    Ground truth definition file; do not change!

    Total number of regions:
    2
    Scale of region 0:
    0
    Scale of region 1:
    255

    Confusion penality matrix
    0 1
    1 0

    Total number of frames in this shot:
    20
    Total number of labeled frames for this shot:
    2
    Frame number:
    0
    File name:
    cars1_01_gt.pgm
    Input file name:
    cars1_01.ppm
    ...

"Scale of region k" is the value that marks region k in the marked frames: the grey level
of a ``.pgm``, or ``R * 65536 + G * 256 + B`` of a ``.ppm``. Frame numbers are 0-based
indices into the sequence (the "Input file name" stem, when it names a frame, wins).
Labelled frames get ``instance_mask`` = region index (region 0 is the background). A marked
value the .dat does not define is an error naming the file, the value (and its colour) and its
pixel count (option ``unknown_values="error"``, the default); ``unknown_values="background"``
maps them to region 0 as the official evaluation does (its colour -> region table is
zero-filled), said in ``meta["notes"]``. Unlabelled frames have ``instance_mask=None``.
File names in the .dat and the .bmf are relative to their folder: an absolute path or one
with ``..`` (outside the dataset) is refused at its line.
Intrinsics are unknown: the paper's defaults ``Intrinsics.from_normalized(width=W, height=H)``.
"""
from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..types import Frame, Intrinsics, LazyFrames, Sequence
from . import layouts
from .preflight import Role, file_problem

NAME = "moseg"
EXPECTED_LAYOUT = layouts.MOSEG

GT_FOLDER = "GroundTruth"
DEF_SUFFIX = "Def.dat"
FRAME_SUFFIXES = (".jpg", ".jpeg", ".png", ".ppm", ".pgm", ".bmp")
BMF_SUFFIX = ".bmf"
RGB_WEIGHTS = (65536, 256, 1)     # colour value of a .ppm pixel: R * 65536 + G * 256 + B
UNKNOWN_ERROR, UNKNOWN_BACKGROUND = "error", "background"
UNKNOWN_VALUES = (UNKNOWN_ERROR, UNKNOWN_BACKGROUND)
MAX_LISTED_VALUES = 5


@dataclass(frozen=True)
class LabelledFrame:
    frame_number: int        # 0-based, as in the .dat
    file_name: str           # marked frame, relative to GroundTruth/
    input_name: str | None   # the original frame's file name
    line: int = 0            # the .dat line of file_name


@dataclass(frozen=True)
class Definition:
    """Parsed ``<seq>Def.dat``: ``region_values[k]`` marks region k."""

    path: Path
    region_values: tuple[int, ...]
    confusion_penalty: np.ndarray | None
    total_frames: int
    labelled: tuple[LabelledFrame, ...]


class _Lines:
    """Cursor over the non-blank lines of a file, with errors naming file:line."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.items = [(no, line.strip()) for no, line in enumerate(text.splitlines(), start=1) if line.strip()]
        self.i = 0

    def peek(self) -> str | None:
        return self.items[self.i][1] if self.i < len(self.items) else None

    def next(self, what: str) -> tuple[int, str]:
        if self.i >= len(self.items):
            raise DatasetError(f"{self.path}: ended early, expected {what}")
        item = self.items[self.i]
        self.i += 1
        return item

    def label(self, prefix: str) -> None:
        no, line = self.next(f"'{prefix}'")
        if not line.lower().startswith(prefix.lower()):
            raise DatasetError(f"{self.path}:{no}: expected '{prefix}', got {line!r}")

    def integer(self, what: str) -> int:
        no, line = self.next(what)
        try:
            return int(line)
        except ValueError:
            raise DatasetError(f"{self.path}:{no}: expected {what} (an integer), got {line!r}") from None

    def skip_until(self, prefix: str) -> None:
        while self.peek() is not None and not self.peek().lower().startswith(prefix.lower()):  # type: ignore[union-attr]
            self.i += 1


def parse_definition(path: str | Path) -> Definition:
    """Parse a BMS/FBMS ground-truth definition file (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: ground-truth definition file not found")
    lines = _Lines(path, path.read_text(encoding="utf-8", errors="replace"))
    lines.skip_until("Total number of regions")
    lines.label("Total number of regions")
    n = lines.integer("the number of regions")
    if n < 1:
        raise DatasetError(f"{path}: number of regions must be >= 1, got {n}")
    values = []
    for k in range(n):
        if (lines.peek() or "").lower().startswith("scale of region"):
            lines.label("Scale of region")
        values.append(lines.integer(f"the value of region {k}"))
    if len(set(values)) != len(values):
        raise DatasetError(f"{path}: two regions share one value ({values})")
    penalty = None
    if (lines.peek() or "").lower().startswith("confusion penality matrix"):
        lines.label("Confusion penality matrix")
        rows = []
        for _ in range(n):
            no, line = lines.next(f"a row of the {n}x{n} confusion penalty matrix")
            try:
                row = [float(v) for v in line.split()]
            except ValueError:
                raise DatasetError(f"{path}:{no}: expected {n} numbers (confusion penalty row), got {line!r}") from None
            if len(row) != n:
                raise DatasetError(f"{path}:{no}: expected {n} numbers (confusion penalty row), got {len(row)}")
            rows.append(row)
        penalty = np.asarray(rows)
    lines.label("Total number of frames in this shot")
    total = lines.integer("the number of frames")
    lines.label("Total number of labeled frames for this shot")
    m = lines.integer("the number of labelled frames")
    labelled = []
    for _ in range(m):
        lines.label("Frame number")
        number = lines.integer("a frame number")
        if not 0 <= number < max(total, 1):
            raise DatasetError(f"{path}: frame number {number} outside 0..{total - 1}")
        lines.label("File name")
        name_line, file_name = lines.next("a marked-frame file name")
        _refuse_outside(path, name_line, file_name)
        input_name = None
        if (lines.peek() or "").lower().startswith("input file name"):
            lines.label("Input file name")
            _, input_name = lines.next("an input file name")
        labelled.append(LabelledFrame(number, file_name, input_name, name_line))
    return Definition(path, tuple(values), penalty, total, tuple(labelled))


def read_marked_values(path: str | Path) -> tuple[np.ndarray, bool]:
    """A marked frame -> (HxW int64 values, grey): the grey level (.pgm / grey PNG, grey True)
    or R*65536+G*256+B (colour, grey False)."""
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: marked frame not found")
    try:
        with Image.open(path) as img:
            img.load()
            if img.mode in ("L", "I", "I;16", "I;16B", "1"):
                return np.asarray(img).astype(np.int64), True
            arr = np.asarray(img.convert("RGB")).astype(np.int64)
    except Exception as exc:
        raise DatasetError(f"{path}: cannot decode marked frame ({exc}); expected a complete PGM/PPM/PNG") from exc
    return arr[:, :, 0] * RGB_WEIGHTS[0] + arr[:, :, 1] * RGB_WEIGHTS[1] + arr[:, :, 2] * RGB_WEIGHTS[2], False


def read_marked_frame(path: str | Path) -> np.ndarray:
    """A marked frame -> HxW int64 values: grey level (.pgm / grey PNG) or R*65536+G*256+B (colour)."""
    return read_marked_values(path)[0]


def _refuse_outside(index: Path, line: int, name: str) -> None:
    """A DatasetError when a file name the .dat or .bmf gives points outside the dataset
    (:func:`sfmbench.data.layouts.outside_problem`)."""
    problem = layouts.outside_problem(index, line, name, "the dataset folder",
                                      "a file name relative to the folder of this file")
    if problem:
        raise DatasetError(problem)


def values_to_regions(values: np.ndarray, region_values: tuple[int, ...]) -> np.ndarray:
    """HxW marked values -> HxW int32 region index; values not in ``region_values`` -> 0
    (background, as MoSegEval; :func:`unknown_values` finds them first)."""
    values = np.asarray(values)
    out = np.zeros(values.shape, dtype=np.int32)
    for k, v in enumerate(region_values):
        out[values == v] = k
    return out


def unknown_values(values: np.ndarray, region_values: tuple[int, ...]) -> dict[int, int]:
    """HxW marked values -> {value not in ``region_values``: its pixel count}, most pixels first."""
    found, counts = np.unique(np.asarray(values), return_counts=True)
    out = {int(v): int(c) for v, c in zip(found, counts) if int(v) not in set(region_values)}
    return dict(sorted(out.items(), key=lambda vc: (-vc[1], vc[0])))


def _value_text(value: int, grey: bool) -> str:
    if grey:
        return f"grey {value}"
    r, g, b = value // RGB_WEIGHTS[0], value // RGB_WEIGHTS[1] % 256, value % 256
    return f"{value} (RGB {r}, {g}, {b})"


def unknown_values_problem(path: Path, values: np.ndarray, definition: Definition, grey: bool) -> str | None:
    """The error text for the marked values of ``path`` the .dat does not define (None = none)."""
    unknown = unknown_values(values, definition.region_values)
    if not unknown:
        return None
    listed = ", ".join(f"{_value_text(v, grey)}: {c} px" for v, c in list(unknown.items())[:MAX_LISTED_VALUES])
    more = f" and {len(unknown) - MAX_LISTED_VALUES} more values" if len(unknown) > MAX_LISTED_VALUES else ""
    return (f"{path}: {sum(unknown.values())} of {values.size} pixels have values that {definition.path.name} does "
            f"not define ({listed}{more}; it defines {list(definition.region_values)}); expected only the "
            f"regions' values (load with unknown_values='{UNKNOWN_BACKGROUND}' to count them as background, as "
            f"MoSegEval does; sfmbench run: --data-option moseg.unknown_values={UNKNOWN_BACKGROUND})")


def _natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def frame_paths(folder: Path) -> list[Path]:
    """The sequence's frames: the ``.bmf`` list when present, else image files in natural order."""
    bmf = folder / f"{folder.name}{BMF_SUFFIX}"
    if bmf.is_file():
        tokens = [(no, t) for no, line in enumerate(bmf.read_text(encoding="utf-8").splitlines(), start=1)
                  for t in line.split()]
        if len(tokens) < 2 or not tokens[0][1].isdigit():
            raise DatasetError(f"{bmf}: expected '<number of frames> <views>' then one file name a line")
        names = tokens[2:]
        if len(names) != int(tokens[0][1]):
            raise DatasetError(f"{bmf}: header says {tokens[0][1]} frames, lists {len(names)}")
        for no, name in names:
            _refuse_outside(bmf, no, name)
        return [folder / n for _, n in names]
    return sorted((p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in FRAME_SUFFIXES), key=_natural_key)


def definition_path(folder: Path) -> Path | None:
    gt = folder / GT_FOLDER
    if not gt.is_dir():
        return None
    preferred = gt / f"{folder.name}{DEF_SUFFIX}"
    if preferred.is_file():
        return preferred
    found = sorted(gt.glob("*.dat"))
    return found[0] if found else None


def find_sequences(root: Path) -> list[Path]:
    """Sequence folders: ``root`` itself when it has GroundTruth/, else its sub-folders that do."""
    if (root / GT_FOLDER).is_dir():
        return [root]
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and (p / GT_FOLDER).is_dir())


def _resolve_labels(folder: Path, definition: Definition, frames: list[Path]) -> dict[int, Path]:
    """Frame index -> marked-frame path; a missing file or frame raises DatasetError naming it."""
    stems = {p.stem: i for i, p in enumerate(frames)}
    out = {}
    for lab in definition.labelled:
        path = folder / GT_FOLDER / lab.file_name
        if not path.is_file():
            raise DatasetError(f"{definition.path}: frame {lab.frame_number} names {lab.file_name!r}, "
                               f"but {path} does not exist (expected the marked frame next to the .dat)")
        index = stems.get(Path(lab.input_name).stem) if lab.input_name else None
        if index is None:
            index = lab.frame_number
        if not 0 <= index < len(frames):
            raise DatasetError(f"{definition.path}: labelled frame {lab.frame_number} but {folder} has {len(frames)} frames")
        out[index] = path
    return out


def _sequence_problems(folder: Path) -> list[str]:
    dat = definition_path(folder)
    if dat is None:
        return [f"{folder / GT_FOLDER}: no <seq>{DEF_SUFFIX} definition file"]
    try:
        frames = frame_paths(folder)
        if not frames:
            return [f"{folder}: no frames ({'/'.join(FRAME_SUFFIXES)})"]
        missing = [p for p in frames if not p.is_file()]
        if missing:
            return [f"{missing[0]}: frame listed in the .bmf file not found"]
        _resolve_labels(folder, parse_definition(dat), frames)
    except DatasetError as exc:
        return [str(exc)]
    return []


def check(root: str | Path) -> list[str]:
    """Problems with the layout under ``root`` (empty list = OK)."""
    root = Path(root)
    return layouts.check_sequence_folders(root, find_sequences(root), f"no sequence folder with {GT_FOLDER}/ under {root}",
                                          _sequence_problems)


def _load_sequence(folder: Path, unknown: str) -> Sequence:
    dat = definition_path(folder)
    assert dat is not None
    definition = parse_definition(dat)
    frames = frame_paths(folder)
    labels = _resolve_labels(folder, definition, frames)
    width, height = layouts.image_size(frames[0])
    K = Intrinsics.from_normalized(width=width, height=height)

    def make_loader(i: int) -> Callable[[], Frame]:
        path = frames[i]
        label_path = labels.get(i)

        def load() -> Frame:
            image = layouts.read_frame_image(path, width, height)
            mask = None
            if label_path is not None:
                mask = read_regions(label_path, definition, (height, width), unknown, path.name)
            return Frame(image=image, name=path.stem, instance_mask=mask,
                         meta={"frame_index": i, "labelled": label_path is not None, "path": str(path)})
        return load

    files = [{Role.IMAGE: p, **({Role.MARKED: labels[i]} if i in labels else {})} for i, p in enumerate(frames)]
    notes = (f"marked values not in the .dat counted as background (unknown_values='{UNKNOWN_BACKGROUND}', as "
             "MoSegEval)",) if unknown == UNKNOWN_BACKGROUND else ()
    meta = {"source": str(folder), "definition": str(dat), "region_values": list(definition.region_values),
            "num_regions": len(definition.region_values), "labelled_frames": sorted(labels),
            "total_frames_in_dat": definition.total_frames, "unknown_values": unknown, "notes": notes,
            "marked_files": {int(i): str(p) for i, p in labels.items()}}
    return Sequence(name=folder.name, intrinsics=K, frames=LazyFrames([make_loader(i) for i in range(len(frames))],
                    [p.stem for p in frames], files), dataset=NAME, meta=meta)


def read_regions(path: Path, definition: Definition, shape: tuple[int, int], unknown: str = UNKNOWN_ERROR,
                 frame: str | None = None) -> np.ndarray:
    """A marked frame -> HxW int32 region indices, checked to be ``shape`` (H, W) and, with
    ``unknown="error"``, to hold only values the .dat defines (DatasetError naming the file,
    the values and their pixel counts)."""
    values, grey = read_marked_values(path)
    if values.shape != tuple(shape):
        raise DatasetError(f"{path}: marked frame is {values.shape[1]}x{values.shape[0]}, "
                           f"{f'frame {frame} is' if frame else 'the frames are'} {shape[1]}x{shape[0]}")
    if unknown == UNKNOWN_ERROR:
        problem = unknown_values_problem(path, values, definition, grey)
        if problem:
            raise DatasetError(problem)
    return values_to_regions(values, definition.region_values)


def preflight_sequence(seq: Sequence) -> list[str]:
    """The pre-flight check MoSeg adds (``sfmbench.data.preflight``): every marked frame decoded
    (they are few, and they are the ground truth) and its values checked against the .dat."""
    if "definition" not in seq.meta or seq.meta.get("unknown_values", UNKNOWN_ERROR) != UNKNOWN_ERROR:
        return []   # sequences given in code (no files), or unknown values asked to be background
    definition = parse_definition(seq.meta["definition"])
    shape = (int(seq.intrinsics.height), int(seq.intrinsics.width))
    n = len(seq.frames)
    problems = []
    for i, path in sorted(seq.meta.get("marked_files", {}).items()):
        if i >= n or file_problem(Role.MARKED, path, shape[1], shape[0]):  # beyond a truncated sequence,
            continue                                                         # or reported from its header
        try:
            read_regions(Path(path), definition, shape)
        except DatasetError as exc:
            problems.append(str(exc))
    return problems


def _check_unknown(unknown: str) -> None:
    if unknown not in UNKNOWN_VALUES:
        raise DatasetError(f"{NAME}: unknown_values must be one of {', '.join(UNKNOWN_VALUES)}, got {unknown!r}")


def load(root: str | Path, split: str | Path | None = None, *, unknown_values: str = UNKNOWN_ERROR) -> list[Sequence]:
    """Load every sequence under ``root`` (or those a split names: file of names or comma list);
    ``unknown_values``: ``"error"`` (default) or ``"background"`` (see the module docstring)."""
    _check_unknown(unknown_values)
    root = Path(root)
    folders = find_sequences(root)
    folders = layouts.select_sequences(folders, split, root=root)
    problems = layouts.root_problems(root) or ([] if folders else [f"no sequence folder with {GT_FOLDER}/ under {root}"])
    for folder in folders:
        problems += _sequence_problems(folder)
    layouts.raise_if_problems(NAME, root, problems, EXPECTED_LAYOUT)
    return [_load_sequence(f, unknown_values) for f in folders]
