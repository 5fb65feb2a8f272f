"""``sfmbench evaluate masks``: a MoSeg sequence folder (FBMS-59 / BMS-26 layout, read by
``sfmbench.data``'s moseg loader) + a folder of predicted masks -> best-match IoU.

Only the labelled frames are scored; each needs predicted masks in the folder
(``<frame>.npy`` KxHxW, or ``<frame>_<k>.png``; see :mod:`sfmbench.evaluate.prediction_io`).
Every region of the sequence's definition file except the background (region 0) is an
object in every labelled frame, so a region absent from a frame counts as an empty object.
Given a root with several sequences, each is scored and the results pooled, with the
per-sequence results kept.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..metrics import segmentation as sm
from .prediction_io import read_mask_set


def _evaluate_one(seq, pred_root: Path) -> sm.SegmentationResult:
    labelled = list(seq.meta.get("labelled_frames", []))
    if not labelled:
        raise InputError(f"{seq.meta.get('source', seq.name)}: no labelled frames in the definition file")
    names = seq.frames.names or []
    gts, masks, frame_names = [], [], []
    missing = []
    for i in labelled:
        name = names[i]
        shape = (int(seq.intrinsics.height), int(seq.intrinsics.width))
        try:
            m = read_mask_set(pred_root, name, shape)
        except InputError as exc:
            if "no masks for frame" in str(exc):
                missing.append(name)
                continue
            raise
        frame = seq.frames[i]
        if frame.instance_mask is None:
            raise InputError(f"{seq.name}: labelled frame {name} has no instance mask")
        gts.append(frame.instance_mask)
        masks.append(m)
        frame_names.append(name)
    if missing:
        raise InputError(f"{pred_root}: no predicted masks for {len(missing)} labelled frames of {seq.name}: "
                         f"{', '.join(missing[:5])} (expected <frame>.npy or <frame>_0.png, ...)")
    n_regions = int(seq.meta.get("num_regions", 0))
    object_ids = range(1, n_regions) if n_regions else None
    return sm.evaluate_sequence(gts, masks, names=frame_names, object_ids=object_ids)


def evaluate_mask_folder(gt: str | Path, pred: str | Path) -> sm.SegmentationResult:
    """Best-match IoU of the predicted masks under ``pred`` against the MoSeg ground truth ``gt``.

    ``gt``: one sequence folder (with GroundTruth/) or a root of several; for several,
    predictions are looked up in ``pred/<sequence>/`` when that folder exists, else in ``pred``.
    """
    from ..data import load_dataset

    gt, pred = Path(gt), Path(pred)
    if not pred.is_dir():
        raise InputError(f"{pred}: prediction folder not found")
    seqs = load_dataset("moseg", gt)
    if len(seqs) == 1:
        return _evaluate_one(seqs[0], pred)
    results = {}
    for seq in seqs:
        sub = pred / seq.name
        results[seq.name] = _evaluate_one(seq, sub if sub.is_dir() else pred)
    return sm.combine_sequences(results)
