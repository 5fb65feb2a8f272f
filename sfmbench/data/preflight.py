"""Pre-flight checks of a loaded dataset's files: what a run must know before it computes.

The loaders give each frame's files by role (``LazyFrames.files``: role -> path, see
:class:`Role`); :func:`sequence_problems` checks them from their headers only
(:func:`sfmbench.io.headers.read_image_header`: size, channels, bits, a complete file),
nothing decoded:

* every frame image readable, complete and of the sequence's size (one camera, one size;
  the loaders take it from the first frame), the stereo partner's too;
* ground-truth depth and disparity PNGs single-channel 16-bit (an 8-bit map would decode to
  wrong metres silently) and of the image's size; KITTI flow PNGs 3-channel 16-bit;
* label maps (KITTI ``obj_map``) single-channel, MoSeg marked frames grey or colour, each of
  the image's size;
* KITTI raw projected depth ``.npz`` (its zip directory and array header) and Velodyne
  ``.bin`` files (whole float32 records).

A format may add checks of its own (``preflight_sequence(seq) -> list[str]`` in its module,
e.g. MoSeg's marked colours against the ``.dat``). :func:`sfmbench.data.preflight` runs it all
for a dataset root; ``sfmbench run`` for its test datasets before any row runs.
"""
from __future__ import annotations

import enum
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DatasetError
from ..io.headers import ImageHeader, read_image_header
from ..types import LazyFrames, Sequence

#: A run's error lists this many problems, then how many more there are.
MAX_LISTED_PROBLEMS = 20
SIXTEEN_BITS = 8 * np.dtype(np.uint16).itemsize
VELODYNE_RECORD_BYTES = 4 * np.dtype(np.float32).itemsize   # x, y, z, reflectance
NPZ_DEPTH_KEY = "velodyne_depth"


class Role(str, enum.Enum):
    """What a frame reads a file for (the keys of ``LazyFrames.files``)."""

    IMAGE = "image"                      # the frame (8-bit grey, colour or palette), the sequence's size
    DEPTH_PNG16 = "depth_png16"          # ground-truth depth, single-channel 16-bit PNG (TUM / 5000, KITTI / 256)
    DISPARITY_PNG16 = "disparity_png16"  # KITTI ground-truth disparity, single-channel 16-bit PNG / 256
    FLOW_PNG16 = "flow_png16"            # KITTI flow, 3-channel 16-bit PNG
    LABEL = "label"                      # KITTI obj_map, single-channel label PNG
    MARKED = "marked"                    # MoSeg marked frame (grey level or colour per region)
    DEPTH_NPZ = "depth_npz"              # KITTI raw projected depth, .npz key velodyne_depth (HxW metres)
    VELODYNE_BIN = "velodyne_bin"        # KITTI raw Velodyne scan, float32 (x, y, z, r) records


_WHAT = {
    Role.DEPTH_PNG16: "ground-truth depth",
    Role.DISPARITY_PNG16: "ground-truth disparity (value / 256)",
    Role.FLOW_PNG16: "ground-truth flow (KITTI encoding)",
    Role.LABEL: "label map",
    Role.MARKED: "marked frame",
}


def _size_problem(path: Path, header: ImageHeader, width: int, height: int, what: str) -> str | None:
    if header.size != (width, height):
        return (f"{path}: {what} is {header.width}x{header.height}, expected {width}x{height} "
                "(the size of the sequence's frames)")
    return None


def _npz_problem(path: Path, width: int, height: int) -> str | None:
    try:
        with zipfile.ZipFile(path) as z:
            member = f"{NPZ_DEPTH_KEY}.npy"
            if member not in z.namelist():
                return f"{path}: no array {NPZ_DEPTH_KEY!r} (found {', '.join(z.namelist()) or 'none'})"
            with z.open(member) as f:
                version = np.lib.format.read_magic(f)
                read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                shape, _, dtype = read(f)  # the array header only
    except Exception as exc:  # BadZipFile for a truncated file, ValueError for a damaged header
        return f"{path}: cannot read npz ({exc}); expected a complete .npz with {NPZ_DEPTH_KEY!r}"
    if tuple(shape) != (height, width):
        return f"{path}: depth map is {shape}, expected the image's {(height, width)}"
    if dtype.hasobject:
        return f"{path}: {NPZ_DEPTH_KEY!r} holds objects (dtype {dtype}); expected float metres"
    return None


def file_problem(role: Role | str, path: str | Path, width: int, height: int) -> str | None:
    """The problem with one file of a frame (None = fine), from its header only; ``width`` x
    ``height`` is the size the file must have (the sequence's frames)."""
    role, path = Role(role), Path(path)
    if not path.is_file():
        return f"{path}: not found"
    if role is Role.DEPTH_NPZ:
        return _npz_problem(path, width, height)
    if role is Role.VELODYNE_BIN:
        size = path.stat().st_size
        if size % VELODYNE_RECORD_BYTES:
            return f"{path}: {size} bytes, not whole {VELODYNE_RECORD_BYTES}-byte (x, y, z, r) float32 records (truncated?)"
        return None
    try:
        header = read_image_header(path)
    except DatasetError as exc:
        return str(exc)
    if role is Role.IMAGE:
        if header.channels == 1 and not header.palette and header.bit_depth > 8:
            return f"{path}: a {header.bit_depth}-bit grey image, expected an 8-bit grey or colour frame"
        return _size_problem(path, header, width, height, "image")
    what = _WHAT[role]
    if role in (Role.DEPTH_PNG16, Role.DISPARITY_PNG16):
        if header.kind != "png" or header.channels != 1 or header.palette or header.bit_depth != SIXTEEN_BITS:
            return (f"{path}: {what} must be a single-channel {SIXTEEN_BITS}-bit PNG, got {_describe(header)} "
                    "(an 8-bit or colour map cannot hold the ground truth's values)")
    elif role is Role.FLOW_PNG16:
        if header.kind != "png" or header.channels != 3 or header.bit_depth != SIXTEEN_BITS:
            return f"{path}: {what} must be a 3-channel {SIXTEEN_BITS}-bit PNG, got {_describe(header)}"
    elif role is Role.LABEL:
        if header.channels != 1:
            return f"{path}: {what} must be single-channel (grey or palette), got {_describe(header)}"
    elif role is Role.MARKED:
        if header.channels not in (1, 3) or header.bit_depth > SIXTEEN_BITS:
            return f"{path}: {what} must be grey or RGB, got {_describe(header)}"
    return _size_problem(path, header, width, height, what)


def _describe(header: ImageHeader) -> str:
    kind = "palette" if header.palette else {1: "grey", 2: "grey+alpha", 3: "RGB", 4: "RGBA"}.get(header.channels, "?")
    return f"a {header.bit_depth}-bit {kind} {header.kind.upper()}"


def _frames_problems(frames: Any, width: int, height: int, seen: set[Path]) -> Iterable[str]:
    files = frames.files if isinstance(frames, LazyFrames) else None
    for roles in files or ():
        for role, path in roles.items():
            path = Path(path)
            if path in seen:   # a file two frames share (a KITTI _10 disparity) is checked once
                continue
            seen.add(path)
            problem = file_problem(role, path, width, height)
            if problem:
                yield problem


def sequence_problems(seq: Sequence) -> list[str]:
    """Every file problem of a loaded sequence (its frames and stereo partner), headers only;
    a sequence whose frames carry no file map (given in code) has none."""
    width, height = int(seq.intrinsics.width), int(seq.intrinsics.height)
    seen: set[Path] = set()
    problems = list(_frames_problems(seq.frames, width, height, seen))
    if seq.right_frames is not None:
        problems += _frames_problems(seq.right_frames, width, height, seen)
    return problems


def listing(problems: list[str], limit: int = MAX_LISTED_PROBLEMS) -> str:
    """The problems one a line (``  - ...``), the first ``limit`` and how many more."""
    lines = [f"  - {p}" for p in problems[:limit]]
    if len(problems) > limit:
        lines.append(f"  ... and {len(problems) - limit} more")
    return "\n".join(lines)
