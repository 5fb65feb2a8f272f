"""Reading and writing images with errors that name the file.

PNG decoding goes through Pillow, which raises on truncated files (OpenCV returns a partial
image or None without saying why).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import DatasetError
from .atomic import atomic_path


def _open(path: Path):
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: image file not found")
    try:
        img = Image.open(path)
        img.load()
    except Exception as exc:  # PIL raises OSError, SyntaxError, ValueError ... depending on damage
        raise DatasetError(f"{path}: cannot decode image ({exc}); expected a complete PNG/JPEG/PPM/PGM file") from exc
    return img


def read_rgb(path: str | Path) -> np.ndarray:
    """Read an image as HxWx3 uint8 RGB (greyscale is replicated to three channels)."""
    img = _open(Path(path))
    if img.mode in ("I;16", "I;16B", "I", "F"):
        raise DatasetError(f"{path}: expected an 8-bit colour or grey image, got mode {img.mode}")
    return np.asarray(img.convert("RGB"), dtype=np.uint8).copy()


def read_gray_or_color(path: str | Path) -> np.ndarray:
    """Read an 8-bit image as stored: HxW uint8 (grey) or HxWx3 uint8 (colour, palette expanded)."""
    img = _open(Path(path))
    if img.mode in ("L", "1"):
        return np.asarray(img.convert("L"), dtype=np.uint8).copy()
    if img.mode in ("I;16", "I;16B", "I", "F"):
        raise DatasetError(f"{path}: expected an 8-bit image, got mode {img.mode}")
    return np.asarray(img.convert("RGB"), dtype=np.uint8).copy()


#: OpenCV's channel order of a colour image: B, G, R.
BGR_BLUE = 0


def read_png_u16_bgr(path: str | Path, error: type[Exception] = DatasetError) -> np.ndarray:
    """A 3-channel 16-bit PNG (KITTI flow) -> HxWx3 uint16 in OpenCV's order (B, G, R). Pillow does
    not decode 16-bit RGB, so it goes through OpenCV, which says nothing about damage: the file's
    bytes are checked first, and ``error`` (DatasetError for a dataset, InputError for a user's
    prediction) says what the file is instead (missing, not a PNG, truncated, 8-bit, another
    channel count)."""
    import cv2

    from .headers import PNG_IEND_CHUNK, PNG_SIGNATURE

    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: image file not found")
    data = path.read_bytes()
    if not data.startswith(PNG_SIGNATURE):
        raise error(f"{path}: not a PNG file (no PNG signature); expected a 3-channel 16-bit PNG (KITTI flow encoding)")
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None:
        why = "truncated: no IEND chunk at its end" if not data.endswith(PNG_IEND_CHUNK) else "damaged"
        raise error(f"{path}: cannot decode the PNG ({why}); expected a complete 3-channel 16-bit PNG "
                    "(KITTI flow encoding)")
    channels = 1 if arr.ndim == 2 else arr.shape[2]
    if channels != 3 or arr.dtype != np.uint16:
        raise error(f"{path}: expected a 3-channel 16-bit PNG (KITTI flow encoding), got a {channels}-channel "
                    f"{8 * arr.dtype.itemsize}-bit image")
    return arr


def read_png_u16(path: str | Path, channels: int = 1) -> np.ndarray:
    """Read a 16-bit PNG as uint16: HxW for ``channels=1``, HxWx3 (file channel order R,G,B) for 3
    (:func:`read_png_u16_bgr`).

    Used for KITTI disparity/depth (value / 256), TUM depth (value / 5000) and KITTI flow
    (3-channel 16-bit).
    """
    path = Path(path)
    if channels == 3:
        return read_png_u16_bgr(path)[:, :, ::-1].copy()
    img = _open(path)
    arr = np.asarray(img)
    if arr.ndim != 2 or arr.dtype not in (np.uint16, np.int32, np.uint8):
        raise DatasetError(f"{path}: expected a single-channel 16-bit PNG, got mode {img.mode} shape {arr.shape}")
    if arr.dtype == np.int32 and (arr.min() < 0 or arr.max() > 65535):
        raise DatasetError(f"{path}: values outside the 16-bit range")
    return arr.astype(np.uint16)


def write_rgb(path: str | Path, image: np.ndarray) -> None:
    """Write HxWx3 uint8 RGB (PNG/PPM by suffix), or HxW uint8 grey (PGM/PNG), atomically."""
    from PIL import Image

    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f"write_rgb expects HxWx3 or HxW uint8, got {image.dtype} {image.shape}")
    with atomic_path(path) as tmp:
        Image.fromarray(image).save(tmp, format=_pil_format(Path(path)))


#: zlib level of :func:`write_png` unless a caller asks for another (OpenCV's default).
PNG_DEFAULT_COMPRESS_LEVEL = 3


def write_png(path: str | Path, image: np.ndarray, compress_level: int = PNG_DEFAULT_COMPRESS_LEVEL) -> None:
    """Write HxW or HxWx3 (R,G,B) uint8 or uint16 as a PNG, atomically.

    ``compress_level`` (0..9) trades file size for speed; the decoded pixels are the same.
    """
    import cv2

    arr = np.asarray(image)
    if arr.dtype not in (np.uint8, np.uint16) or arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise ValueError(f"write_png expects HxW or HxWx3 uint8/uint16, got {arr.dtype} {arr.shape}")
    if not 0 <= int(compress_level) <= 9:
        raise ValueError(f"compress_level must be in 0..9, got {compress_level}")
    if arr.ndim == 3:
        arr = arr[:, :, ::-1]  # OpenCV encodes BGR
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr), [cv2.IMWRITE_PNG_COMPRESSION, int(compress_level)])
    if not ok:
        raise OSError(f"{path}: OpenCV could not encode the PNG")
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(buf.tobytes())


def write_png_u16(path: str | Path, values: np.ndarray) -> None:
    """Write HxW uint16 (grey) or HxWx3 uint16 (R,G,B) as a 16-bit PNG, atomically."""
    values = np.asarray(values)
    if values.dtype != np.uint16 or values.ndim not in (2, 3) or (values.ndim == 3 and values.shape[2] != 3):
        raise ValueError(f"write_png_u16 expects HxW or HxWx3 uint16, got {values.dtype} {values.shape}")
    write_png(path, values)


def _pil_format(path: Path) -> str:
    suffix = path.suffix.lower()
    return {".png": "PNG", ".ppm": "PPM", ".pgm": "PPM", ".jpg": "JPEG", ".jpeg": "JPEG"}.get(suffix, "PNG")
