"""``sfmbench evaluate flow``: KITTI flow ground truth + a folder of predicted flow files ->
:class:`sfmbench.metrics.flow.FlowEvaluation`, with the predictions' density.

Ground truth (KITTI 16-bit flow PNGs, :mod:`sfmbench.io.flow_files`) is either

* a KITTI flow 2015 / 2012 ``training`` folder, or the folder above it: ``flow_occ/<name>.png``
  (every pixel with ground truth), optionally ``flow_noc/<name>.png`` (its non-occluded subset;
  only its validity is read) and ``obj_map/<name>.png`` (2015: single-channel labels, 0 =
  background); every region of :mod:`sfmbench.metrics.flow` the files allow is scored; or
* a flat folder of flow PNGs (only the ``all`` region).

Predictions: one file per ground-truth image, ``<name>.png`` (KITTI), ``<name>.flo``
(Middlebury) or ``<name>.npy`` (HxWx2), directly in the prediction folder or in its ``flow/``
subfolder (a KITTI submission's layout). A missing prediction is an error listing the names; a
prediction file without ground truth is ignored and reported. Pixels a prediction marks as
missing are filled as the KITTI devkit does (:func:`sfmbench.metrics.flow.fill_missing`), and
the result reports the density: the fraction of ground-truth (``flow_occ``) pixels that had a
prediction, pooled over images, as the devkit reports it.

Images are read and scored in a thread pool (PNG decoding and numpy release the GIL); only the
per-image region counts are kept, so memory does not grow with the number of images.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..data.kitti_flow import decode_flow
from ..data.kitti_stereo import read_label_png
from ..errors import InputError
from ..io.flow_files import FLOW_SUFFIXES, PNG_SUFFIX, read_flow, read_kitti_flow_valid
from ..io.images import BGR_BLUE, read_png_u16_bgr
from ..metrics import flow as fm

KITTI_LAYOUT, FOLDER_LAYOUT = "kitti", "folder"
TRAINING_DIR = "training"
OCC_DIR, NOC_DIR, OBJ_DIR = "flow_occ", "flow_noc", "obj_map"
#: A KITTI submission keeps its flow fields in this subfolder.
SUBMISSION_FLOW_DIR = "flow"
#: Error messages list at most this many names.
MAX_LISTED = 5


def _listing(names: Sequence[str]) -> str:
    shown = ", ".join(sorted(names)[:MAX_LISTED])
    return shown + (f" (and {len(names) - MAX_LISTED} more)" if len(names) > MAX_LISTED else "")


@dataclass(frozen=True)
class FlowGroundTruth:
    """The files of one ground-truth image: ``occ`` (flow PNG), ``noc`` and ``obj`` (or None)."""

    name: str
    occ: Path
    noc: Path | None = None
    obj: Path | None = None


def _pngs(folder: Path) -> dict[str, Path]:
    return {p.stem: p for p in sorted(folder.iterdir()) if p.is_file() and p.suffix.lower() == PNG_SUFFIX}


def find_ground_truth(gt: str | Path) -> tuple[str, Path, list[FlowGroundTruth]]:
    """``(layout, folder, images)`` of a ground-truth folder (see the module doc), images sorted by name."""
    gt = Path(gt)
    if not gt.is_dir():
        raise InputError(f"{gt}: ground-truth folder not found")
    for base in (gt, gt / TRAINING_DIR):
        if (base / OCC_DIR).is_dir():
            break
    else:
        occ = _pngs(gt)
        if not occ:
            raise InputError(f"{gt}: no ground-truth flow: expected a KITTI flow training folder with {OCC_DIR}/ "
                             f"(or its parent), or a folder of KITTI 16-bit flow PNGs")
        return FOLDER_LAYOUT, gt, [FlowGroundTruth(name, path) for name, path in occ.items()]
    occ = _pngs(base / OCC_DIR)
    if not occ:
        raise InputError(f"{base / OCC_DIR}: no flow PNGs in the KITTI ground-truth folder")
    optional = {}
    for sub in (NOC_DIR, OBJ_DIR):
        if (base / sub).is_dir():
            files = _pngs(base / sub)
            lacking = [n for n in occ if n not in files]
            if lacking:
                raise InputError(f"{base / sub}: no file for {len(lacking)} of the {len(occ)} images of {OCC_DIR}/: "
                                 f"{_listing([n + PNG_SUFFIX for n in lacking])}")
            optional[sub] = files
    images = [FlowGroundTruth(n, p, optional.get(NOC_DIR, {}).get(n), optional.get(OBJ_DIR, {}).get(n))
              for n, p in occ.items()]
    return KITTI_LAYOUT, base, images


def _flow_files(folder: Path) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in FLOW_SUFFIXES:
            if p.stem in out:
                raise InputError(f"{folder}: two prediction files for {p.stem!r}: {out[p.stem].name} and {p.name}")
            out[p.stem] = p
    return out


def find_predictions(pred: str | Path, names: Sequence[str]) -> tuple[Path, dict[str, Path], list[str]]:
    """``(folder, name -> file, names of files without ground truth)`` for the ground-truth
    ``names``; the folder is ``pred`` or, when ``pred`` holds no flow file of those names, its
    ``flow/`` subfolder (a KITTI submission)."""
    pred = Path(pred)
    if not pred.is_dir():
        raise InputError(f"{pred}: prediction folder not found")
    folder, files = pred, _flow_files(pred)
    sub = pred / SUBMISSION_FLOW_DIR
    if not any(n in files for n in names) and sub.is_dir():
        folder, files = sub, _flow_files(sub)
    wanted = set(names)
    missing = [n for n in names if n not in files]
    if missing:
        raise InputError(f"{folder}: no prediction for {len(missing)} of the {len(names)} ground-truth images: "
                         f"{_listing(missing)} (expected <name>{', <name>'.join(FLOW_SUFFIXES)})")
    extra = sorted(n for n in files if n not in wanted)
    return folder, {n: files[n] for n in names}, extra


@dataclass(frozen=True)
class FlowImageScore:
    """One image's region counts, its ground-truth pixels and how many of them had a prediction."""

    regions: dict[str, fm.FlowRegionResult]
    n_gt_pixels: int
    n_predicted_pixels: int
    filled: bool


def _shape_check(what: Path, shape: tuple[int, ...], ref: Path, ref_shape: tuple[int, ...]) -> None:
    if tuple(shape[:2]) != tuple(ref_shape[:2]):
        raise InputError(f"{what} is {shape[1]}x{shape[0]} (WxH) but the ground truth {ref} is "
                         f"{ref_shape[1]}x{ref_shape[0]}: expected the ground truth's size")


def ground_truth_box(valid: np.ndarray) -> tuple[slice, slice]:
    """The rows and columns (slices) of HxW bool ``valid``'s bounding box, the whole image when
    nothing is valid. Every region lies inside it, and a crop keeps the pixels' row-major order,
    so the metric's counts and sums on the crop are those of the whole image, bit for bit, at a
    fraction of the work (KITTI's ground truth leaves the upper rows empty)."""
    rows, cols = np.flatnonzero(valid.any(axis=1)), np.flatnonzero(valid.any(axis=0))
    if rows.size == 0:
        return slice(None), slice(None)
    return slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)


def score_image(gt: FlowGroundTruth, pred_path: str | Path) -> FlowImageScore:
    """Read one ground-truth image and its prediction, fill the prediction's missing pixels
    (devkit rule) and count its regions with :func:`sfmbench.metrics.flow.flow_image_errors`."""
    pred_path = Path(pred_path)
    occ = read_png_u16_bgr(gt.occ, InputError)
    shape = occ.shape[:2]
    gt_valid = occ[:, :, BGR_BLUE] > 0
    box = ground_truth_box(gt_valid)
    gt_flow, _ = decode_flow(occ[box][:, :, ::-1])        # only the box is decoded: the metric sees no more
    noc = obj = None
    if gt.noc is not None:
        noc = read_kitti_flow_valid(gt.noc)
        _shape_check(gt.noc, noc.shape, gt.occ, shape)
        noc = noc[box]
    if gt.obj is not None:
        obj = read_label_png(gt.obj)
        _shape_check(gt.obj, obj.shape, gt.occ, shape)
        obj = obj[box]
    pred, pred_valid = read_flow(pred_path)
    _shape_check(pred_path, pred.shape, gt.occ, shape)
    filled = not pred_valid.all()
    if filled:          # on the whole image: the devkit's fill runs along whole rows and columns
        pred = fm.fill_missing(pred, pred_valid)
    regions = fm.flow_image_errors(pred[box], gt_flow, gt_valid[box], noc, obj, name=gt.name)
    return FlowImageScore(regions, int(np.count_nonzero(gt_valid)),
                          int(np.count_nonzero(gt_valid & pred_valid)), filled)


@dataclass(frozen=True)
class FlowFolderEvaluation:
    """The metric's :class:`FlowEvaluation` and what the files said beside it."""

    evaluation: fm.FlowEvaluation
    layout: str
    gt_root: str
    pred_root: str
    n_gt_pixels: int
    n_predicted_pixels: int
    filled_images: tuple[str, ...]
    ignored_predictions: tuple[str, ...]

    @property
    def density(self) -> float:
        """Fraction (0..1) of ground-truth pixels that had a prediction, pooled over images."""
        return self.n_predicted_pixels / self.n_gt_pixels if self.n_gt_pixels else float("nan")

    def to_dict(self) -> dict[str, Any]:
        out = self.evaluation.to_dict()
        out.update(layout=self.layout, gt=self.gt_root, pred=self.pred_root, density=self.density,
                   n_gt_pixels=self.n_gt_pixels, n_predicted_pixels=self.n_predicted_pixels,
                   n_images_filled=len(self.filled_images), filled_images=list(self.filled_images),
                   ignored_predictions=list(self.ignored_predictions))
        return out


def default_workers() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every system
        return os.cpu_count() or 1


def evaluate_flow_folders(gt: str | Path, pred: str | Path, workers: int | None = None) -> FlowFolderEvaluation:
    """Score the flow files under ``pred`` against the KITTI ground truth ``gt`` (module doc);
    ``workers`` threads read and score images (default :func:`default_workers`)."""
    layout, gt_root, images = find_ground_truth(gt)
    names = [g.name for g in images]
    pred_root, pred_files, extra = find_predictions(pred, names)
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise InputError(f"workers must be at least 1, got {workers}")
    jobs = [(g, pred_files[g.name]) for g in images]
    if workers == 1 or len(jobs) == 1:
        scores = [score_image(g, p) for g, p in jobs]
    else:
        pool = ThreadPoolExecutor(max_workers=min(workers, len(jobs)))
        try:
            scores = list(pool.map(lambda job: score_image(*job), jobs))
        finally:  # on the first error, drop the images not started yet
            pool.shutdown(wait=True, cancel_futures=True)
    evaluation = fm.FlowEvaluation(tuple(s.regions for s in scores), tuple(names))
    return FlowFolderEvaluation(
        evaluation, layout, str(gt_root), str(pred_root),
        n_gt_pixels=sum(s.n_gt_pixels for s in scores),
        n_predicted_pixels=sum(s.n_predicted_pixels for s in scores),
        filled_images=tuple(n for n, s in zip(names, scores) if s.filled),
        ignored_predictions=tuple(extra))
