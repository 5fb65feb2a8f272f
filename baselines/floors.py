"""Trivial floors that use no learning from the images: every table carries them.

* :class:`ConstDepth` (``const_depth``): the median training depth at every pixel.
* :class:`LayoutPrior` (``layout_prior``): per pixel, ``exp(mean(log depth))`` over the
  training frames (the geometric mean), resized to the test frame's size. It uses no test
  image: on street scenes (road below, sky above) it is far stronger than a constant.
* :class:`IdentityPose` (``identity_pose``): no motion, ``cam1_from_cam0 = I``.
* :class:`FullMask` (``full_mask``): one motion mask covering the whole frame.
* :class:`ZeroFlow` (``zero_flow``): zero optical flow for every pair.

Frame sizes for predictions come from ``sequence.intrinsics`` (width, height), so the floors
never decode a test image. Lens distortion (``Intrinsics.distortion``) is not needed: no floor
projects a pixel.

The two floors that fit (``const_depth``, ``layout_prior``) save what they fitted as
``<work_dir>/floor.npz`` (:data:`FLOOR_FILE`) and load it instead of fitting when given
``checkpoint=PATH``: the runner ships and finds such fits as it does SfM-Net's weights.
"""
from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from typing import Any

import numpy as np

from ..errors import DatasetError, InputError, PluginError
from ..io.atomic import atomic_path
from ..io.hashing import file_sha256
from ..models.base import FitContext, Method
from ..scale import Scale
from ..types import Capability, Prediction, Sequence, Supervision

#: Depths at or below this (metres) are treated as invalid when taking training statistics.
DEFAULT_MIN_DEPTH_M = 1e-3
#: At most this many training frames are read (evenly spaced over all training frames).
DEFAULT_MAX_TRAIN_FRAMES = 2000


def _valid_depth(depth: np.ndarray | None, min_depth: float, max_depth: float | None) -> np.ndarray | None:
    """HxW boolean mask of usable depth pixels (finite, > min_depth, <= max_depth), or None."""
    if depth is None:
        return None
    d = np.asarray(depth, dtype=np.float64)
    ok = np.isfinite(d) & (d > min_depth)
    if max_depth is not None:
        ok &= d <= max_depth
    return ok


def _training_frames(train: SequenceABC[Sequence], max_frames: int):
    """Yield (sequence, frame) for at most ``max_frames`` frames, evenly spaced over the split.

    Deterministic: the same split gives the same frames.
    """
    index = [(si, fi) for si, seq in enumerate(train) for fi in range(len(seq.frames))]
    if not index:
        return
    if len(index) > max_frames:
        pick = np.unique(np.linspace(0, len(index) - 1, max_frames).round().astype(int))
        index = [index[i] for i in pick]
    for si, fi in index:
        yield train[si], train[si].frames[fi]


#: the file a fitted floor is saved in, in its fit's work folder
FLOOR_FILE = "floor.npz"


def _save_fit(ctx: FitContext, name: str, **arrays: np.ndarray) -> str | None:
    """Save a floor's fitted ``arrays`` to ``ctx.work_dir/floor.npz`` (atomically); its path, or
    None without a work folder."""
    if not ctx.work_dir:
        return None
    from pathlib import Path

    path = Path(ctx.work_dir) / FLOOR_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, name=np.asarray(name), **arrays)
    return str(path)


def _load_fit(path: str, name: str, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The arrays ``keys`` of a floor's saved fit, checked to be ``name``'s."""
    try:
        with np.load(path) as z:
            if str(z["name"]) != name or any(k not in z for k in keys):
                raise InputError(f"{path}: not a fit of {name} (expected the arrays {', '.join(keys)})")
            return {k: np.asarray(z[k]) for k in keys}
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: not a readable fit of {name} ({type(exc).__name__}: {exc})") from exc


class _FittedFloor(Method):
    """A floor whose fit is saved (:func:`_save_fit`) and can be loaded from ``checkpoint``."""

    def _init_checkpoint(self, checkpoint: str | None) -> None:
        self.checkpoint = checkpoint
        self.checkpoint_path: str | None = checkpoint
        self._checkpoint_sha256: str | None = None   # read once, on the first config()

    def _checkpoint_config(self) -> dict[str, str]:
        """The checkpoint's content hash for ``config()`` (nothing without a checkpoint)."""
        if not self.checkpoint:
            return {}
        if self._checkpoint_sha256 is None:
            self._checkpoint_sha256 = file_sha256(self.checkpoint)
        return {"checkpoint_sha256": self._checkpoint_sha256}


def _pair_predictions(n: int, make_pair) -> list[Prediction]:
    """Predictions for an n-frame sequence where pair outputs exist for i < n - 1 only."""
    return [make_pair(i) if i < n - 1 else Prediction() for i in range(n)]


class ConstDepth(_FittedFloor):
    """Median training depth everywhere (metres).

    Config: ``value`` (metres) fixes the constant and makes ``fit`` a no-op; otherwise ``fit``
    takes the median over all valid depth pixels of up to ``max_train_frames`` training frames
    (depth in (``min_depth``, ``max_depth``]).
    """

    name = "const_depth"
    capabilities = frozenset({Capability.DEPTH})
    supervision = frozenset({Supervision.DEPTH})
    pose_scale = Scale.NONE
    depth_scale = Scale.METRIC
    learns = True
    threads_change_results = False   # numpy statistics of the training depth

    def __init__(self, value: float | None = None, min_depth: float = DEFAULT_MIN_DEPTH_M,
                 max_depth: float | None = None, max_train_frames: int = DEFAULT_MAX_TRAIN_FRAMES,
                 checkpoint: str | None = None):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise ValueError(f"const_depth: value must be a positive depth in metres, got {value}")
        if max_train_frames < 1:
            raise ValueError(f"const_depth: max_train_frames must be >= 1, got {max_train_frames}")
        self.value = None if value is None else float(value)
        self.min_depth = float(min_depth)
        self.max_depth = None if max_depth is None else float(max_depth)
        self.max_train_frames = int(max_train_frames)
        self.depth_m: float | None = self.value
        self.n_train_pixels = 0
        self._init_checkpoint(checkpoint)

    def config(self) -> dict[str, Any]:
        out = {"name": self.name, "value": self.value, "min_depth": self.min_depth,
               "max_depth": self.max_depth, "max_train_frames": self.max_train_frames}
        return out | self._checkpoint_config()

    def fit(self, train: SequenceABC[Sequence], ctx: FitContext) -> None:
        if self.value is not None:
            return
        if self.checkpoint:
            fitted = _load_fit(self.checkpoint, self.name, ("depth_m", "n_train_pixels"))
            self.depth_m, self.n_train_pixels = float(fitted["depth_m"]), int(fitted["n_train_pixels"])
            return
        chunks = []
        for _seq, frame in _training_frames(train, self.max_train_frames):
            ok = _valid_depth(frame.depth, self.min_depth, self.max_depth)
            if ok is not None and ok.any():
                chunks.append(np.asarray(frame.depth, dtype=np.float64)[ok])
        if not chunks:
            names = ", ".join(s.name for s in train) or "no sequences"
            raise DatasetError(f"const_depth: the training split ({names}) has no frame with valid depth; "
                               "it needs Frame.depth (metres, 0/NaN invalid) or a fixed value=...")
        values = np.concatenate(chunks)
        self.n_train_pixels = int(values.size)
        self.depth_m = float(np.median(values))
        self.checkpoint_path = _save_fit(ctx, self.name, depth_m=np.float64(self.depth_m),
                                         n_train_pixels=np.int64(self.n_train_pixels))

    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        if self.depth_m is None:
            raise PluginError("const_depth: predict called before fit (and no fixed value given)")
        h, w = sequence.intrinsics.height, sequence.intrinsics.width
        info = {"depth_m": self.depth_m, "n_train_pixels": self.n_train_pixels}
        return [Prediction(depth=np.full((h, w), self.depth_m, dtype=np.float32), info=info)
                for _ in range(len(sequence.frames))]


class LayoutPrior(_FittedFloor):
    """Per-pixel geometric mean of training depth, ``exp(mean(log d))``, on a reference grid.

    ``fit`` accumulates log depth on the grid of the first training frame (or ``grid=(H, W)``);
    frames of another size are mapped to it pixel-centre to pixel-centre (nearest grid pixel
    of ``(u + 0.5) * s - 0.5``). Grid pixels no training frame covers (above the LiDAR's field
    of view on KITTI) take the value of the nearest covered pixel. ``predict`` resizes the
    log-depth prior bilinearly to the test frame size and exponentiates.
    """

    name = "layout_prior"
    capabilities = frozenset({Capability.DEPTH})
    supervision = frozenset({Supervision.DEPTH})
    pose_scale = Scale.NONE
    depth_scale = Scale.METRIC
    learns = True
    threads_change_results = False   # numpy statistics of the training depth

    def __init__(self, grid: tuple[int, int] | None = None, min_depth: float = DEFAULT_MIN_DEPTH_M,
                 max_depth: float | None = None, max_train_frames: int = DEFAULT_MAX_TRAIN_FRAMES,
                 checkpoint: str | None = None):
        if grid is not None:
            grid = (int(grid[0]), int(grid[1]))
            if min(grid) < 1:
                raise ValueError(f"layout_prior: grid must be (H, W) positive, got {grid}")
        if max_train_frames < 1:
            raise ValueError(f"layout_prior: max_train_frames must be >= 1, got {max_train_frames}")
        self.grid = grid
        self.min_depth = float(min_depth)
        self.max_depth = None if max_depth is None else float(max_depth)
        self.max_train_frames = int(max_train_frames)
        self.log_prior: np.ndarray | None = None   # HxW float64 mean log depth on the grid
        self.coverage: np.ndarray | None = None    # HxW int64 number of training samples
        self._init_checkpoint(checkpoint)

    def config(self) -> dict[str, Any]:
        out = {"name": self.name, "grid": None if self.grid is None else list(self.grid),
               "min_depth": self.min_depth, "max_depth": self.max_depth,
               "max_train_frames": self.max_train_frames}
        return out | self._checkpoint_config()

    def fit(self, train: SequenceABC[Sequence], ctx: FitContext) -> None:
        if self.checkpoint:
            fitted = _load_fit(self.checkpoint, self.name, ("log_prior", "coverage"))
            self.log_prior, self.coverage = fitted["log_prior"].astype(np.float64), fitted["coverage"].astype(np.int64)
            return
        grid = self.grid
        total = count = None
        for _seq, frame in _training_frames(train, self.max_train_frames):
            ok = _valid_depth(frame.depth, self.min_depth, self.max_depth)
            if ok is None or not ok.any():
                continue
            depth = np.asarray(frame.depth, dtype=np.float64)
            if grid is None:
                grid = depth.shape
            if total is None:
                total = np.zeros(grid[0] * grid[1])
                count = np.zeros(grid[0] * grid[1], dtype=np.int64)
            v, u = np.nonzero(ok)
            gh, gw = grid
            h, w = depth.shape
            gu = np.clip(np.rint((u + 0.5) * (gw / w) - 0.5), 0, gw - 1).astype(np.int64)
            gv = np.clip(np.rint((v + 0.5) * (gh / h) - 0.5), 0, gh - 1).astype(np.int64)
            flat = gv * gw + gu
            total += np.bincount(flat, weights=np.log(depth[v, u]), minlength=gh * gw)
            count += np.bincount(flat, minlength=gh * gw)
        if total is None:
            names = ", ".join(s.name for s in train) or "no sequences"
            raise DatasetError(f"layout_prior: the training split ({names}) has no frame with valid depth; "
                               "it needs Frame.depth (metres, 0/NaN invalid)")
        from scipy.ndimage import distance_transform_edt

        total = total.reshape(grid)
        count = count.reshape(grid)
        covered = count > 0
        mean_log = np.where(covered, total / np.maximum(count, 1), 0.0)
        if not covered.all():
            _, (iv, iu) = distance_transform_edt(~covered, return_indices=True)
            mean_log = mean_log[iv, iu]
        self.log_prior = mean_log
        self.coverage = count
        self.checkpoint_path = _save_fit(ctx, self.name, log_prior=self.log_prior, coverage=self.coverage)

    def prior_depth(self, height: int, width: int) -> np.ndarray:
        """HxW float32 prior depth (metres) for a frame of the given size."""
        if self.log_prior is None:
            raise PluginError("layout_prior: predict called before fit")
        log_prior = self.log_prior
        if log_prior.shape != (height, width):
            import cv2

            log_prior = cv2.resize(log_prior.astype(np.float32), (int(width), int(height)),
                                   interpolation=cv2.INTER_LINEAR)
        return np.exp(log_prior).astype(np.float32)

    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        depth = self.prior_depth(sequence.intrinsics.height, sequence.intrinsics.width)
        info = {"grid": list(self.log_prior.shape), "covered_fraction": float((self.coverage > 0).mean())}
        return [Prediction(depth=depth.copy(), info=info) for _ in range(len(sequence.frames))]


class _PairFloor(Method):
    """A floor with one fixed answer for every pair (:meth:`pair`, of the frame size); nothing for
    the last frame."""

    supervision = frozenset({Supervision.NONE})
    pose_scale = Scale.NONE
    depth_scale = Scale.NONE

    def config(self) -> dict[str, Any]:
        return {"name": self.name}

    def pair(self, height: int, width: int) -> Prediction:
        raise NotImplementedError

    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        h, w = sequence.intrinsics.height, sequence.intrinsics.width
        return _pair_predictions(len(sequence.frames), lambda i: self.pair(h, w))


class IdentityPose(_PairFloor):
    """No motion: ``cam1_from_cam0`` is the 4x4 identity for every pair (metric: zero translation)."""

    name = "identity_pose"
    capabilities = frozenset({Capability.POSE})
    pose_scale = Scale.METRIC

    def pair(self, height: int, width: int) -> Prediction:
        return Prediction(cam1_from_cam0=np.eye(4))


class FullMask(_PairFloor):
    """One motion mask of ones covering the frame (1xHxW float32) for every pair."""

    name = "full_mask"
    capabilities = frozenset({Capability.MASKS})

    def pair(self, height: int, width: int) -> Prediction:
        return Prediction(masks=np.ones((1, height, width), dtype=np.float32))


class ZeroFlow(_PairFloor):
    """No motion: zero optical flow (HxWx2 float32) for every pair, the flow floor."""

    name = "zero_flow"
    capabilities = frozenset({Capability.FLOW})

    def pair(self, height: int, width: int) -> Prediction:
        return Prediction(flow=np.zeros((height, width, 2), dtype=np.float32))
