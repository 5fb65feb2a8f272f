"""Reading depth maps and motion masks from the files people already have.

Depth files (ground truth or prediction), metres:

* ``.png``: 16-bit, depth = value / 256, 0 = invalid (KITTI depth/disparity-style). An 8-bit
  PNG is refused (its scale is unknowable).
* ``.npy``: an HxW (or 1xHxW / HxWx1) float array, read with ``allow_pickle=False``.
* ``.npz``: the array named ``depth``, else ``velodyne_depth`` (KITTI raw projected LiDAR as
  packed by PackNet-SfM), else the only array in the file.

Motion-mask files for one frame: ``<frame>.npy`` holding KxHxW (or HxW for K = 1) values in
[0, 1], or PNGs ``<frame>_<k>.png`` (k = 0 .. K-1, 8-bit, value / 255; 16-bit value / 65535).

Folders are indexed by the file's path relative to the folder, without the suffix, with
``/`` separators (so ``pred/0000000005.npy`` is frame ``0000000005`` and
``pred/<drive>/0000000005.npy`` is ``<drive>/0000000005``). Two files for one frame (e.g.
``5.npy`` and ``5.png``) are an error.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InputError

DEPTH_SUFFIXES = (".png", ".npy", ".npz")
KITTI_DEPTH_PNG_SCALE = 256.0
NPZ_DEPTH_KEYS = ("depth", "velodyne_depth")
PNG8_MAX = 255.0
PNG16_MAX = 65535.0
MAX_LISTED = 5


def _listing(names: list[str]) -> str:
    shown = ", ".join(sorted(names)[:MAX_LISTED])
    return shown + (f" (and {len(names) - MAX_LISTED} more)" if len(names) > MAX_LISTED else "")


def index_folder(folder: str | Path, suffixes: tuple[str, ...] = DEPTH_SUFFIXES) -> dict[str, Path]:
    """Frame key -> file for every file under ``folder`` (recursively) with one of ``suffixes``."""
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"{root}: not a folder")
    out: dict[str, Path] = {}
    for path in sorted(root.rglob("*")):
        if path.is_file() and path.suffix.lower() in suffixes:
            key = path.relative_to(root).with_suffix("").as_posix()
            if key in out:
                raise InputError(f"{root}: two files for frame {key!r}: {out[key].name} and {path.name}")
            out[key] = path
    return out


def _squeeze_2d(arr: np.ndarray, path: Path) -> np.ndarray:
    a = np.asarray(arr)
    if a.ndim == 3 and 1 in (a.shape[0], a.shape[-1]):
        a = a.reshape(a.shape[1:] if a.shape[0] == 1 else a.shape[:-1])
    if a.ndim != 2:
        raise InputError(f"{path}: expected an HxW depth map, got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.number):
        raise InputError(f"{path}: expected numbers, got dtype {a.dtype}")
    return a.astype(np.float32, copy=False)


def read_depth_file(path: str | Path) -> np.ndarray:
    """HxW float32 depth in metres from a .png (uint16 / 256), .npy or .npz file (see module doc)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".png":
        from PIL import Image

        try:
            with Image.open(p) as img:
                mode = img.mode
                arr = np.asarray(img)
        except Exception as exc:
            raise InputError(f"{p}: cannot decode PNG ({exc})") from exc
        if mode not in ("I;16", "I;16B", "I;16L", "I") or arr.dtype.itemsize < 2:
            raise InputError(f"{p}: expected a 16-bit PNG (depth = value / 256), got mode {mode}")
        return _squeeze_2d(arr.astype(np.float32) / KITTI_DEPTH_PNG_SCALE, p)
    try:
        if suffix == ".npy":
            return _squeeze_2d(np.load(p, allow_pickle=False), p)
        if suffix == ".npz":
            with np.load(p, allow_pickle=False) as z:
                keys = list(z.keys())
                key = next((k for k in NPZ_DEPTH_KEYS if k in keys), keys[0] if len(keys) == 1 else None)
                if key is None:
                    raise InputError(f"{p}: .npz has arrays {keys}; expected one named "
                                     f"{' or '.join(NPZ_DEPTH_KEYS)} or a single array")
                return _squeeze_2d(z[key], p)
    except InputError:
        raise
    except Exception as exc:  # corrupt file, pickled object arrays, ...
        raise InputError(f"{p}: cannot read ({exc})") from exc
    raise InputError(f"{p}: unsupported depth file type {suffix!r}; expected {', '.join(DEPTH_SUFFIXES)}")


def _checked_masks(arr: np.ndarray, where: str, frame: str, shape: tuple[int, int] | None) -> np.ndarray:
    """KxHxW masks checked to be finite, in [0, 1] and (when ``shape`` is given) of the frame's
    ``shape`` (H, W), exactly: masks are not resized. ``where`` names the file(s)."""
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{where}: {int(np.sum(~np.isfinite(arr)))} mask values are NaN or infinite "
                         "(expected values in [0, 1])")
    if arr.size and (arr.min() < 0 or arr.max() > 1):
        raise InputError(f"{where}: mask values lie in [{arr.min():.6g}, {arr.max():.6g}], expected [0, 1] "
                         "(probabilities, or 8-bit PNGs / 255)")
    if shape is not None and arr.shape[1:] != tuple(shape):
        transposed = " (transposed)" if arr.shape[1:] == tuple(shape)[::-1] else ""
        raise InputError(f"{where}: masks of {frame} are {arr.shape[2]}x{arr.shape[1]}{transposed}, the frame is "
                         f"{shape[1]}x{shape[0]} (WxH; masks are scored pixel for pixel, not resized)")
    return arr


def read_mask_set(folder: str | Path, frame: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """KxHxW float64 masks in [0, 1] of ``frame`` from ``folder`` (``<frame>.npy`` or
    ``<frame>_<k>.png``); values outside [0, 1], NaN, or (with ``shape`` = the frame's (H, W))
    another size are an InputError naming the file."""
    root = Path(folder)
    npy = root / f"{frame}.npy"
    pattern = re.compile(re.escape(Path(frame).name) + r"_(\d+)\.png$", re.IGNORECASE)
    parent = (root / frame).parent
    pngs = sorted(((int(m.group(1)), p) for p in parent.glob("*.png") if (m := pattern.match(p.name))),
                  key=lambda kp: kp[0]) if parent.is_dir() else []
    if npy.is_file() and pngs:
        raise InputError(f"{root}: frame {frame!r} has both {npy.name} and {pngs[0][1].name}; keep one")
    if npy.is_file():
        try:
            arr = np.load(npy, allow_pickle=False)
        except Exception as exc:
            raise InputError(f"{npy}: cannot read ({exc})") from exc
        arr = np.asarray(arr, dtype=np.float64)
        if arr.ndim == 2:
            arr = arr[None]
        if arr.ndim != 3:
            raise InputError(f"{npy}: expected KxHxW masks, got shape {arr.shape}")
        return _checked_masks(arr, str(npy), frame, shape)
    if not pngs:
        raise InputError(f"{root}: no masks for frame {frame!r} (expected {frame}.npy or {frame}_0.png, ...)")
    ks = [k for k, _ in pngs]
    if ks != list(range(len(ks))):
        raise InputError(f"{root}: masks of frame {frame!r} are numbered {ks}; expected 0..{len(ks) - 1}")
    from PIL import Image

    out = []
    for _, p in pngs:
        try:
            with Image.open(p) as img:
                mode = img.mode
                a = np.asarray(img.convert("L") if mode not in ("L", "I;16", "I;16B", "I;16L", "I") else img)
        except Exception as exc:
            raise InputError(f"{p}: cannot decode PNG ({exc})") from exc
        if a.ndim != 2:
            raise InputError(f"{p}: expected a single-channel mask, got shape {a.shape}")
        scale = PNG8_MAX if a.dtype == np.uint8 else PNG16_MAX
        out.append(a.astype(np.float64) / scale)
    shapes = {a.shape for a in out}
    if len(shapes) != 1:
        raise InputError(f"{root}: masks of frame {frame!r} differ in size: {sorted(shapes)}")
    return _checked_masks(np.stack(out), str(pngs[0][1]), frame, shape)


def match_names(gt_keys: list[str], pred_keys: list[str], *, subset: bool, gt_source: str, pred_source: str) -> list[str]:
    """The keys to score, in ground-truth order; InputError naming the mismatches.

    Every prediction must name a ground-truth frame. Every ground-truth frame needs a
    prediction unless ``subset`` (then only predicted frames are scored).
    """
    gt_set, pred_set = set(gt_keys), set(pred_keys)
    extra = sorted(pred_set - gt_set)
    if extra:
        raise InputError(f"{pred_source}: {len(extra)} predictions name no ground-truth frame in {gt_source}: "
                         f"{_listing(extra)} (ground truth has e.g. {_listing(list(gt_keys))})")
    missing = [k for k in gt_keys if k not in pred_set]
    if missing and not subset:
        raise InputError(f"{pred_source}: no prediction for {len(missing)} of {len(gt_keys)} ground-truth frames: "
                         f"{_listing(missing)} (pass --subset to score only the predicted frames)")
    keys = [k for k in gt_keys if k in pred_set]
    if not keys:
        raise InputError(f"{pred_source}: no prediction matches a ground-truth frame of {gt_source}")
    return keys
