"""``sfmbench evaluate depth``: a ground-truth folder or dataset root + a prediction folder
-> :class:`sfmbench.metrics.depth.DepthEvaluation`.

Ground truth is either

* a folder of depth files (KITTI-style uint16 PNG / 256, or .npy / .npz; see
  :mod:`sfmbench.evaluate.prediction_io`), frame key = path relative to the folder without
  suffix; or
* a dataset root one of the loaders reads (``sfmbench.data``: kitti_raw, kitti_stereo_2015,
  kitti_stereo_2012, tum_rgbd), frames with ground-truth depth only (the loaders'
  ``Sequence.meta["frames_with_depth"]``: a KITTI stereo pair's ``_11`` frame has none, so the
  folder ``sfmbench run`` exports scores without ``--subset``); frame key = the frame name when
  names are unique across sequences, else ``<sequence>/<frame>``.

``gt_format="auto"`` takes the folder form when the folder holds depth files at any depth
and no loader recognises it, else the first loader whose layout check passes.
Maps are read lazily, one at a time.

A prediction must have the ground truth's shape or an integer fraction or multiple of it with
the same aspect (:func:`sfmbench.metrics.depth.integer_scale`; a half-size map is resized by the
protocol): any other shape, a transposed map included, is an InputError naming the file and
both shapes, unless ``any_size`` (``--any-size``) asks for the resize of any shape, which the
result reports (``extra["resized_any_size"]``: the frames it resized).

On a KITTI stereo root with a protocol that does not rescale (``kitti_metric``, ``none``: metric
predictions), KITTI's D1 is computed too (:func:`d1_of_files`: the devkit's hole fill, pooled
counts, over every pixel with ground-truth disparity, the predicted depth turned into disparity
with the root's own fx * B), as ``sfmbench run`` scores a metric row; it lands in
``DepthEvaluation.extra``.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..data.kitti_stereo import DISPARITY_META_KEY
from ..errors import InputError
from ..metrics import depth as dm
from .prediction_io import index_folder, match_names, read_depth_file

DEPTH_DATASET_FORMATS = ("kitti_raw", "kitti_stereo_2015", "kitti_stereo_2012", "tum_rgbd")
#: Roots whose loader keeps the raw ground-truth disparity (Frame.meta["disparity"]) and a baseline.
DISPARITY_FORMATS = ("kitti_stereo_2015", "kitti_stereo_2012")
FOLDER = "folder"


class _Lazy(Sequence):
    """An indexable sequence whose items are produced on access; the last item is kept, so that
    a prediction's check can see its ground truth's shape without reading it again."""

    def __init__(self, loaders: list[Callable[[], Any]]):
        self._loaders = loaders
        self._last: tuple[int, Any] | None = None

    def __len__(self) -> int:
        return len(self._loaders)

    def __getitem__(self, i):  # type: ignore[override]
        if self._last is None or self._last[0] != i:
            self._last = (i, self._loaders[i]())
        return self._last[1]


def _checked_prediction(path: Path, key: str, gts: _Lazy, i: int, any_size: bool,
                        resized: list[str]) -> Callable[[], np.ndarray]:
    """A loader of the prediction ``path`` for ground truth ``gts[i]`` (frame ``key``) that
    refuses a shape without an integer factor to the ground truth's (see the module docstring)."""
    def load() -> np.ndarray:
        pred = read_depth_file(path)
        gt_shape = np.shape(gts[i])[:2]
        if pred.shape != gt_shape and dm.integer_scale(pred.shape, gt_shape) is None:
            if not any_size:
                transposed = " (a transposed map)" if pred.shape == gt_shape[::-1] else ""
                raise InputError(f"{path}: prediction is {pred.shape[0]}x{pred.shape[1]} (HxW){transposed}, the ground "
                                 f"truth of {key} is {gt_shape[0]}x{gt_shape[1]}: expected that size, or an integer "
                                 "fraction or multiple of it with the same aspect (e.g. half size); --any-size "
                                 "resizes any shape to the ground truth's, and says so")
            if key not in resized:
                resized.append(key)
        return pred
    return load


def _dataset_frames(root: Path, fmt: str) -> dict[str, tuple[Any, int, str]]:
    """Frame key -> (sequence, frame index, frame name) of the frames of a dataset root that have
    ground-truth depth (nothing decoded: the loaders' ``Sequence.meta["frames_with_depth"]``),
    keyed over all frames as ``sfmbench run`` names its exports."""
    from ..data import load_dataset

    entries = []
    for seq in load_dataset(fmt, root):
        names = seq.frames.names or [f"{i:06d}" for i in range(len(seq.frames))]
        entries += [(seq, i, name) for i, name in enumerate(names)]
    unique = len({n for _, _, n in entries}) == len(entries)
    return {(n if unique else f"{seq.name}/{n}"): (seq, i, n) for seq, i, n in entries
            if n in seq.meta.get("frames_with_depth", (n,))}


def _dataset_depth(root: Path, fmt: str) -> dict[str, Callable[[], np.ndarray]]:
    def loader(seq, i: int, name: str) -> Callable[[], np.ndarray]:
        def load() -> np.ndarray:
            frame = seq.frames[i]
            if frame.depth is None:
                raise InputError(f"{root}: frame {seq.name}/{name} has no ground-truth depth")
            return np.asarray(frame.depth, dtype=np.float32)
        return load

    return {key: loader(*entry) for key, entry in _dataset_frames(root, fmt).items()}


def ground_truth_disparity(root: str | Path, fmt: str) -> dict[str, Callable[[], tuple[np.ndarray | None, float]]]:
    """Frame key -> loader of (the raw ground-truth disparity HxW pixels, 0 = none, or None for a
    frame without; fx * B of its rectified pair, pixels * metres), for a KITTI stereo root."""
    if fmt not in DISPARITY_FORMATS:
        raise InputError(f"ground-truth disparity comes with {', '.join(DISPARITY_FORMATS)} roots, not {fmt!r}")

    def loader(seq, i: int) -> Callable[[], tuple[np.ndarray | None, float]]:
        return lambda: (seq.frames[i].meta.get(DISPARITY_META_KEY), seq.intrinsics.fx * seq.baseline_m)

    return {key: loader(seq, i) for key, (seq, i, _) in _dataset_frames(Path(root), fmt).items()}


def d1_of_files(gt_disparity: dict[str, Callable[[], tuple[np.ndarray | None, float]]],
                pred_files: dict[str, Path], keys: Sequence[str]) -> dict[str, Any]:
    """KITTI D1 (``sfmbench.metrics.disparity``) of metric depth files against ground-truth
    disparity, pooled over the frames that have it: ``d1_all`` (percent), ``d1_bad_px``,
    ``d1_gt_px``, ``d1_density``, ``d1_images``; or ``d1_skipped`` with the reason (a prediction
    not of the ground truth's size: the devkit compares pixel for pixel and resizes nothing)."""
    from ..metrics import disparity as mdisp

    total, n_images = mdisp.D1Result(0, 0, 0), 0
    for key in keys:
        disparity, focal_baseline = gt_disparity[key]()
        if disparity is None:
            continue
        pred = read_depth_file(pred_files[key])
        if pred.shape != np.shape(disparity):
            return {"d1_skipped": f"{key}: prediction {pred.shape[1]}x{pred.shape[0]} is not the ground truth's "
                                  f"{np.shape(disparity)[1]}x{np.shape(disparity)[0]} (D1 resizes nothing)"}
        total = total + mdisp.d1_image_from_depth(pred, disparity, focal_baseline, name=key)
        n_images += 1
    return {"d1_all": None if total.n_gt == 0 else total.d1, "d1_bad_px": total.n_bad, "d1_gt_px": total.n_gt,
            "d1_density": None if total.n_gt == 0 else total.density, "d1_images": n_images}


def _detect(root: Path) -> str:
    from ..data import check_dataset

    for fmt in DEPTH_DATASET_FORMATS:
        try:
            if check_dataset(fmt, root, files=False).ok:
                return fmt
        except Exception:  # a loader that chokes on a foreign layout simply does not match
            continue
    if index_folder(root):
        return FOLDER
    raise InputError(f"{root}: neither a folder of depth files ({', '.join(('.png', '.npy', '.npz'))}) nor a "
                     f"dataset root of {', '.join(DEPTH_DATASET_FORMATS)}")


def ground_truth_depth(root: str | Path, gt_format: str = "auto") -> tuple[str, dict[str, Callable[[], np.ndarray]]]:
    """(format used, frame key -> loader of the HxW ground-truth depth in metres)."""
    root = Path(root)
    if not root.exists():
        raise InputError(f"{root}: ground truth not found")
    fmt = _detect(root) if gt_format == "auto" else gt_format
    if fmt == FOLDER:
        files = index_folder(root)
        if not files:
            raise InputError(f"{root}: no depth files (.png uint16/256, .npy, .npz)")
        return fmt, {k: (lambda p=p: read_depth_file(p)) for k, p in files.items()}
    if fmt not in DEPTH_DATASET_FORMATS:
        raise InputError(f"unknown ground-truth format {fmt!r}; expected auto, {FOLDER} or "
                         f"{', '.join(DEPTH_DATASET_FORMATS)}")
    return fmt, _dataset_depth(root, fmt)


def evaluate_depth_folders(
    gt: str | Path,
    pred: str | Path,
    protocol: dm.DepthProtocol | str = "kitti",
    *,
    gt_format: str = "auto",
    subset: bool = False,
    strict: bool = False,
    any_size: bool = False,
) -> tuple[dm.DepthEvaluation, str]:
    """Score every prediction file against the ground truth of the same frame.

    ``protocol``: a DepthProtocol or a name in ``sfmbench.metrics.depth.PROTOCOLS``.
    ``strict``: NaN/inf/non-positive predictions raise instead of being counted and excluded.
    ``any_size``: resize a prediction of any shape (default: only integer factors, see the
    module docstring); the frames it resized are in ``extra["resized_any_size"]``.
    Returns (evaluation, ground-truth format used).
    """
    if isinstance(protocol, str):
        if protocol not in dm.PROTOCOLS:
            raise InputError(f"unknown depth protocol {protocol!r}; expected one of {', '.join(dm.PROTOCOLS)}")
        protocol = dm.PROTOCOLS[protocol]
    if strict:
        from dataclasses import replace

        protocol = replace(protocol, invalid_prediction=dm.InvalidPrediction.RAISE)
    fmt, gts = ground_truth_depth(gt, gt_format)
    preds = index_folder(pred)
    if not preds:
        raise InputError(f"{pred}: no prediction files (.npy, .npz, .png uint16/256)")
    keys = match_names(list(gts), list(preds), subset=subset, gt_source=str(gt), pred_source=str(pred))

    gt_maps = _Lazy([gts[k] for k in keys])
    resized: list[str] = []
    pred_loaders = [_checked_prediction(preds[k], k, gt_maps, i, any_size, resized) for i, k in enumerate(keys)]
    evaluation = dm.evaluate_depth(_Lazy(pred_loaders), gt_maps, protocol, names=keys)
    if any_size:
        from dataclasses import replace as _replace

        evaluation = _replace(evaluation, extra={**evaluation.extra, "resized_any_size": list(resized)})
    if fmt in DISPARITY_FORMATS and protocol.scaling is dm.Scaling.NONE:
        from dataclasses import replace as _replace

        evaluation = _replace(evaluation, extra={**evaluation.extra,
                                                 **d1_of_files(ground_truth_disparity(gt, fmt), preds, keys)})
    return evaluation, fmt
