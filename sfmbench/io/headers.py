"""Image headers and completeness without decoding pixels (the pre-flight checks of a dataset).

:func:`read_image_header` reads what a run must know before it computes anything: the size,
the channels and the bits per sample of an image file, and whether the file is complete.

* PNG: the signature and the ``IHDR`` chunk (its CRC checked) from the first 33 bytes, and
  the ``IEND`` chunk among the last :data:`TAIL_BYTES` bytes (a truncated file has none).
  Colour types 0 (grey), 2 (RGB), 3 (palette), 4 (grey + alpha), 6 (RGBA).
* JPEG: Pillow's header parse (up to the frame header), and the end-of-image marker
  ``FF D9`` among the last :data:`TAIL_BYTES` bytes (in entropy-coded data ``FF`` is always
  followed by ``00`` or a restart marker, so ``FF D9`` near the end is the end marker).
* Binary PGM / PPM (P5 / P6): Pillow's header parse, and the file at least as long as the
  header plus ``width * height * channels * bytes per sample``.
* Any other format Pillow reads: its header only (no completeness check).

A damaged pixel stream inside a complete file is not detected here (that needs a decode);
Pillow's ``Image.verify()`` would CRC every PNG chunk, at the cost of reading the whole file.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

from ..errors import DatasetError, SfmbenchError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_IEND_CHUNK = b"IEND\xaeB`\x82"          # chunk type and CRC of the (empty) IEND chunk
PNG_HEADER_BYTES = 33                       # signature (8) + IHDR length, type, 13 data bytes, CRC
PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}  # colour type -> samples per pixel (palette: 1 index)
PNG_PALETTE = 3
JPEG_SOI = b"\xff\xd8"
JPEG_EOI = b"\xff\xd9"
#: How far from the end of a file its end marker may sit (writers that pad after it).
TAIL_BYTES = 1024
PNM_RAW_MODES = {"L": 1, "RGB": 3, "I": 1, "I;16": 1, "I;16B": 1, "1": 1}


@dataclass(frozen=True)
class ImageHeader:
    """What a file's header says: ``width``, ``height`` (pixels), ``channels`` (samples per
    pixel; a palette image has 1, its index), ``bit_depth`` (bits per sample), ``kind``
    (``png``, ``jpeg``, ``pnm`` or Pillow's format name), ``palette``."""

    path: Path
    kind: str
    width: int
    height: int
    channels: int
    bit_depth: int
    palette: bool = False

    @property
    def size(self) -> tuple[int, int]:
        """(width, height)."""
        return self.width, self.height


def _tail(path: Path, size: int) -> bytes:
    with open(path, "rb") as f:
        f.seek(max(0, size - TAIL_BYTES))
        return f.read()


def _png_header(path: Path, head: bytes, size: int, error: type[SfmbenchError]) -> ImageHeader:
    if len(head) < PNG_HEADER_BYTES or head[12:16] != b"IHDR":
        raise error(f"{path}: truncated PNG: no complete IHDR header ({size} bytes)")
    length, = struct.unpack(">I", head[8:12])
    crc, = struct.unpack(">I", head[29:33])
    if length != 13 or zlib.crc32(head[12:29]) != crc:
        raise error(f"{path}: damaged PNG header (IHDR length or CRC wrong)")
    width, height, bit_depth, colour = struct.unpack(">IIBB", head[16:26])
    if colour not in PNG_CHANNELS or width == 0 or height == 0:
        raise error(f"{path}: damaged PNG header (colour type {colour}, size {width}x{height})")
    if PNG_IEND_CHUNK not in _tail(path, size):
        raise error(f"{path}: truncated PNG: no IEND chunk at the end of its {size} bytes "
                    "(an interrupted download or copy); expected a complete PNG file")
    return ImageHeader(path, "png", width, height, PNG_CHANNELS[colour], bit_depth, colour == PNG_PALETTE)


def _pillow_header(path: Path, size: int, error: type[SfmbenchError]) -> ImageHeader:
    from PIL import Image

    try:
        with Image.open(path) as img:
            fmt, mode, (width, height) = img.format or "", img.mode, img.size
            offset = img.tile[0][2] if img.tile else None
            bands = len(img.getbands())
    except Exception as exc:  # PIL raises several types for damaged headers
        raise error(f"{path}: cannot read image header ({exc}); expected a PNG/JPEG/PPM/PGM image") from exc
    bits = 16 if mode in ("I;16", "I;16B", "I;16L", "I") else 1 if mode == "1" else 8
    if fmt == "JPEG":
        if JPEG_EOI not in _tail(path, size):
            raise error(f"{path}: truncated JPEG: no end-of-image marker in its last bytes ({size} bytes); "
                        "expected a complete JPEG file")
        return ImageHeader(path, "jpeg", width, height, bands, bits)
    if fmt == "PPM" and mode in PNM_RAW_MODES and isinstance(offset, int):
        sample_bytes = 2 if bits == 16 else 1
        need = offset + width * height * PNM_RAW_MODES[mode] * sample_bytes
        if mode != "1" and size < need:
            raise error(f"{path}: truncated PGM/PPM: {size} bytes, its header ({width}x{height}, {mode}) "
                        f"needs {need}")
        return ImageHeader(path, "pnm", width, height, bands, bits)
    return ImageHeader(path, fmt.lower() or "image", width, height, bands, bits)


def read_image_header(path: str | Path, error: type[SfmbenchError] = DatasetError) -> ImageHeader:
    """The header of an image file and a check that the file is complete (see the module doc);
    ``error`` (default DatasetError) names the file when it is missing, unreadable or truncated."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(PNG_HEADER_BYTES)
    except FileNotFoundError:
        raise error(f"{path}: image file not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc})") from exc
    if head.startswith(PNG_SIGNATURE):
        return _png_header(path, head, size, error)
    if size == 0:
        raise error(f"{path}: empty file (0 bytes); expected an image")
    return _pillow_header(path, size, error)
