"""Optical-flow files: KITTI 16-bit PNG, Middlebury ``.flo`` and ``.npy``, read and written with
errors that name the file and what was expected.

Every reader returns ``(flow, valid)``: flow HxWx2 float32 (u, v) in pixels, NaN where a pixel
has no flow; valid HxW bool. The format is chosen by the suffix (:data:`FLOW_SUFFIXES`):

* ``.png``: KITTI's 3-channel 16-bit PNG (devkit ``io_flow.h``; the codec is
  :mod:`sfmbench.data.kitti_flow`): ``u = (R - 2^15) / 64``, ``v = (G - 2^15) / 64``,
  missing where ``B = 0``. Writing rounds to 1/64 px (exact to 1/128 px inside +-512 px) and
  clips beyond.
* ``.flo``: Middlebury (Baker et al. 2007, ``flowIO.cpp``), little-endian: float32 magic
  202021.25, int32 width, int32 height, then H*W*2 float32 u, v interleaved row by row. A pixel
  is missing ("unknown flow") where |u| or |v| exceeds 1e9 or either is NaN; missing pixels are
  written as 1e10, the reference code's ``UNKNOWN_FLOW``.
* ``.npy``: an HxWx2 float array (read with ``allow_pickle=False``); NaN or inf marks a missing
  pixel; written as float32 with NaN there.

Writes are atomic (:mod:`sfmbench.io.atomic`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .atomic import atomic_path, write_npy
from .images import BGR_BLUE, read_png_u16_bgr

PNG_SUFFIX, FLO_SUFFIX, NPY_SUFFIX = ".png", ".flo", ".npy"
FLOW_SUFFIXES = (PNG_SUFFIX, FLO_SUFFIX, NPY_SUFFIX)
#: Middlebury's tag: the float32 whose bytes spell "PIEH".
FLO_MAGIC = np.float32(202021.25)
FLO_HEADER_BYTES = 12            # magic (float32), width (int32), height (int32)
FLO_HEADER = np.dtype([("magic", "<f4"), ("width", "<i4"), ("height", "<i4")])
#: flowIO.cpp's UNKNOWN_FLOW_THRESH: |u| or |v| above it is a missing pixel.
FLO_UNKNOWN_THRESHOLD = 1e9
#: flowIO.cpp's UNKNOWN_FLOW, written at missing pixels.
FLO_UNKNOWN_VALUE = np.float32(1e10)
#: A header's width or height above this is refused as damaged before anything is allocated
#: (KITTI images are 1242 px wide; the largest flow benchmarks a few thousand).
MAX_FLOW_SIDE = 1 << 16
FLOW_CHANNELS = 2


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FLOW_SUFFIXES:
        raise InputError(f"{path}: unsupported flow file suffix {path.suffix!r}; supported: "
                         f"{', '.join(FLOW_SUFFIXES)} (KITTI 16-bit PNG, Middlebury .flo, numpy HxWx2)")
    return suffix


def _read_bytes(path: Path) -> bytes:
    if not path.is_file():
        raise InputError(f"{path}: flow file not found")
    return path.read_bytes()


def read_flow(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(flow HxWx2 float32 px with NaN where missing, valid HxW bool)`` from a ``.png`` (KITTI),
    ``.flo`` (Middlebury) or ``.npy`` file, by its suffix (see the module doc)."""
    path = Path(path)
    suffix = _suffix(path)
    if suffix == PNG_SUFFIX:
        return read_kitti_flow(path)
    if suffix == FLO_SUFFIX:
        return read_flo(path)
    return read_flow_npy(path)


def write_flow(path: str | Path, flow: Any, valid: Any | None = None) -> None:
    """Write HxWx2 flow (px) to ``path`` atomically, the format by its suffix; ``valid`` HxW bool
    (default: the pixels finite in both components) marks the pixels that have flow."""
    path = Path(path)
    suffix = _suffix(path)
    f, v = _flow_and_valid(flow, valid)
    if suffix == PNG_SUFFIX:
        from ..data.kitti_flow import encode_flow
        from .images import write_png_u16

        write_png_u16(path, encode_flow(f, v))
    elif suffix == FLO_SUFFIX:
        data = np.where(v[..., None], f, FLO_UNKNOWN_VALUE).astype("<f4")
        header = np.array([(FLO_MAGIC, f.shape[1], f.shape[0])], dtype=FLO_HEADER)
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(header.tobytes() + data.tobytes())
    else:
        write_npy(path, np.where(v[..., None], f, np.nan).astype(np.float32))


def _flow_and_valid(flow: Any, valid: Any | None) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(flow)
    if f.ndim != 3 or f.shape[2] != FLOW_CHANNELS or not np.issubdtype(f.dtype, np.number):
        raise ValueError(f"flow must be an HxWx2 numeric array, got {f.dtype} {f.shape}")
    f = f.astype(np.float32, copy=False)
    finite = np.isfinite(f).all(axis=2)
    if valid is None:
        return f, finite
    v = np.asarray(valid)
    if v.shape != f.shape[:2]:
        raise ValueError(f"valid must be HxW {f.shape[:2]}, got {v.shape}")
    return f, v.astype(bool) & finite


# --- KITTI PNG ------------------------------------------------------------------------------------
def read_kitti_flow(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """KITTI flow PNG -> ``(flow HxWx2 float32 px, NaN where B = 0; valid HxW bool)``."""
    from ..data.kitti_flow import decode_flow

    return decode_flow(read_png_u16_bgr(path, InputError)[:, :, ::-1])


def read_kitti_flow_valid(path: str | Path) -> np.ndarray:
    """Only the validity (B > 0) of a KITTI flow PNG, HxW bool (e.g. ``flow_noc``'s)."""
    return read_png_u16_bgr(path, InputError)[:, :, BGR_BLUE] > 0


# --- Middlebury .flo ----------------------------------------------------------------------------
def decode_flo(data: bytes, name: str = "<bytes>") -> tuple[np.ndarray, np.ndarray]:
    """The bytes of a ``.flo`` file -> ``(flow HxWx2 float32 px, NaN where unknown; valid HxW bool)``.
    ``name`` is the file named in errors."""
    if len(data) < FLO_HEADER_BYTES:
        raise InputError(f"{name}: truncated .flo file: {len(data)} bytes, shorter than its {FLO_HEADER_BYTES}-byte "
                         "header (float32 magic 202021.25, int32 width, int32 height)")
    header = np.frombuffer(data, FLO_HEADER, count=1)[0]
    magic, width, height = header["magic"], int(header["width"]), int(header["height"])
    if magic != FLO_MAGIC:
        raise InputError(f"{name}: not a Middlebury .flo file: magic number {float(magic)!r} "
                         f"(bytes {data[:4]!r}), expected {float(FLO_MAGIC)} (bytes b'PIEH', little-endian)")
    if not (0 < width <= MAX_FLOW_SIDE and 0 < height <= MAX_FLOW_SIDE):
        raise InputError(f"{name}: .flo header gives an impossible size {width}x{height} (width x height); expected "
                         f"1..{MAX_FLOW_SIDE} each: a damaged file")
    expected = FLO_HEADER_BYTES + 4 * FLOW_CHANNELS * width * height
    if len(data) != expected:
        what = "truncated" if len(data) < expected else "longer than its header says"
        raise InputError(f"{name}: .flo file {what}: {len(data)} bytes, but its header's {width}x{height} needs "
                         f"{expected} ({FLO_HEADER_BYTES} header + {width}*{height}*2 float32)")
    flow = np.frombuffer(data, "<f4", offset=FLO_HEADER_BYTES).reshape(height, width, FLOW_CHANNELS)
    flow = flow.astype(np.float32)             # native order, writable
    with np.errstate(invalid="ignore"):
        valid = ~(np.isnan(flow).any(axis=2) | (np.abs(flow) > FLO_UNKNOWN_THRESHOLD).any(axis=2))
    flow[~valid] = np.nan
    return flow, valid


def read_flo(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Middlebury ``.flo`` file -> ``(flow HxWx2 float32 px, NaN where unknown; valid HxW bool)``."""
    path = Path(path)
    return decode_flo(_read_bytes(path), str(path))


# --- .npy ---------------------------------------------------------------------------------------
def read_flow_npy(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``.npy`` holding HxWx2 numbers -> ``(flow HxWx2 float32 px, NaN where not finite; valid HxW bool)``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: flow file not found")
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as exc:  # ValueError (pickled objects, bad header), EOFError, OSError
        raise InputError(f"{path}: cannot read the .npy file ({exc}); expected an HxWx2 float array") from exc
    if arr.ndim != 3 or arr.shape[2] != FLOW_CHANNELS:
        raise InputError(f"{path}: expected an HxWx2 flow array (u, v last), got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise InputError(f"{path}: expected a float flow array, got dtype {arr.dtype}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InputError(f"{path}: empty flow array of shape {arr.shape}")
    flow = arr.astype(np.float32)
    valid = np.isfinite(flow).all(axis=2)
    flow[~valid] = np.nan
    return flow, valid
