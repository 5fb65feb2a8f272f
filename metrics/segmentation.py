"""Motion segmentation: MoSeg best-match IoU with complement proposals (SfM-Net, Sec. 4.3).

For one labelled frame with ground-truth instance mask ``gt`` (HxW int, 0 = background,
k > 0 = object k) and K predicted motion masks ``masks`` (KxHxW, values in [0, 1]):

* proposals: the 2K binary masks ``M_k = masks[k] > threshold`` (threshold 0.5, strict) and
  their complements ``~M_k``;
* for each ground-truth object O (the pixels with ``gt == k``):
  ``best_iou(O) = max over the 2K proposals M of |O & M| / |O | M|``.

Defined cases (all tested):

* an **empty proposal** (a mask below the threshold everywhere) is an ordinary proposal: its
  IoU with a non-empty object is 0 and its complement is the full image, with IoU
  ``|O| / (H W)``;
* an **empty ground-truth object** (an id the caller lists in ``object_ids`` that has no pixel
  in this frame) has no IoU: it is skipped and counted in ``n_empty_objects``;
* a **frame without objects** (only background) contributes no (frame, object) pair and is
  counted in ``n_frames_without_objects``;
* the background (id 0) is not an object unless ``include_background=True``;
* pixels with a negative id (``-1`` = not labelled, as ``sfmbench.types.Frame``) are ignored:
  they count in neither intersection nor union.

Averages: ``mean_iou`` is the mean over all scored (frame, object) pairs (the headline,
"averaged over frames and objects"); ``mean_iou_frames`` is the mean over frames of each
frame's mean over its objects. Both are NaN when nothing was scored.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sfmbench.errors import InputError

#: Motion masks are thresholded at this value (strictly greater is foreground).
MASK_THRESHOLD = 0.5
BACKGROUND_ID = 0


@dataclass(frozen=True)
class ObjectMatch:
    frame: str
    object_id: int
    iou: float
    proposal: int  # index into the 2K proposals: k for mask k, K + k for its complement
    n_pixels: int


@dataclass(frozen=True)
class SegmentationResult:
    """Best-match IoU over a set of frames (a sequence, or several sequences)."""

    matches: tuple[ObjectMatch, ...]
    n_frames: int
    n_frames_without_objects: int
    n_empty_objects: int
    n_proposals: int
    per_sequence: dict[str, "SegmentationResult"] = field(default_factory=dict)

    @property
    def n_objects(self) -> int:
        return len(self.matches)

    @property
    def mean_iou(self) -> float:
        return float(np.mean([m.iou for m in self.matches])) if self.matches else math.nan

    @property
    def mean_iou_frames(self) -> float:
        by_frame: dict[str, list[float]] = {}
        for m in self.matches:
            by_frame.setdefault(m.frame, []).append(m.iou)
        return float(np.mean([np.mean(v) for v in by_frame.values()])) if by_frame else math.nan

    def to_dict(self) -> dict[str, Any]:
        def f(x: float) -> float | None:
            return None if math.isnan(x) else x

        out: dict[str, Any] = {
            "mean_iou": f(self.mean_iou),
            "mean_iou_frames": f(self.mean_iou_frames),
            "n_objects": self.n_objects,
            "n_frames": self.n_frames,
            "n_frames_without_objects": self.n_frames_without_objects,
            "n_empty_objects": self.n_empty_objects,
            "n_proposals": self.n_proposals,
        }
        if self.per_sequence:
            out["per_sequence"] = {k: v.to_dict() for k, v in self.per_sequence.items()}
        return out


def _check(gt: Any, masks: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    g = np.asarray(gt)
    if g.ndim != 2 or not np.issubdtype(g.dtype, np.integer):
        raise InputError(f"{name}: ground truth must be an HxW integer instance mask, got {g.dtype} {g.shape}")
    m = np.asarray(masks)
    if m.ndim == 2:
        m = m[None]
    if m.ndim != 3 or m.shape[1:] != g.shape or m.shape[0] < 1:
        raise InputError(f"{name}: masks must be KxHxW with HxW = {g.shape}, got shape {m.shape}")
    m = m.astype(np.float64, copy=False)
    if not np.all(np.isfinite(m)):
        raise InputError(f"{name}: masks contain NaN or inf")
    if m.min() < 0 or m.max() > 1:
        raise InputError(f"{name}: mask values must lie in [0, 1], got [{m.min()}, {m.max()}]")
    return g, m


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """|a & b| / |a | b| of two boolean arrays; NaN when both are empty (undefined)."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    union = int(np.count_nonzero(a | b))
    return math.nan if union == 0 else int(np.count_nonzero(a & b)) / union


def proposals(masks: np.ndarray, threshold: float = MASK_THRESHOLD) -> np.ndarray:
    """(2K, H, W) bool: the K thresholded masks, then their K complements."""
    m = np.asarray(masks, dtype=np.float64)
    if m.ndim == 2:
        m = m[None]
    fg = m > threshold
    return np.concatenate([fg, ~fg], axis=0)


def frame_best_matches(
    gt: Any,
    masks: Any,
    *,
    frame: str = "frame",
    object_ids: Iterable[int] | None = None,
    include_background: bool = False,
    threshold: float = MASK_THRESHOLD,
) -> tuple[list[ObjectMatch], int]:
    """Best-match IoU of each ground-truth object of one frame. Returns (matches, n_empty_objects).

    gt: HxW integer ids; masks: KxHxW (or HxW for K = 1) in [0, 1]. ``object_ids``: the ids to
    score (default: the ids present in ``gt``, without the unlabelled negative ones and without 0
    unless ``include_background``; a negative id asked for is an error).
    """
    g, m = _check(gt, masks, frame)
    props = proposals(m, threshold)
    if object_ids is None:  # the ids present, without the unlabelled (negative) ones
        ids = sorted(i for i in set(np.unique(g).tolist()) if i >= 0)
    else:
        ids = sorted(set(int(i) for i in object_ids))
        if ids and ids[0] < 0:
            raise InputError(f"{frame}: object_ids {[i for i in ids if i < 0]} are negative; negative ids mark "
                             "unlabelled pixels, not objects")
    if not include_background:
        ids = [i for i in ids if i != BACKGROUND_ID]
    gflat = g.ravel()
    known = gflat >= 0
    flat = props.reshape(props.shape[0], -1)
    if not known.all():
        flat, gflat = flat[:, known], gflat[known]
    out, n_empty = [], 0
    for oid in ids:
        obj = gflat == oid
        n = int(np.count_nonzero(obj))
        if n == 0:
            n_empty += 1
            continue
        inter = np.count_nonzero(flat & obj, axis=1)
        union = np.count_nonzero(flat | obj, axis=1)  # >= n > 0
        ious = inter / union
        k = int(np.argmax(ious))
        out.append(ObjectMatch(frame, int(oid), float(ious[k]), k, n))
    return out, n_empty


def evaluate_sequence(
    gts: Sequence[Any],
    masks: Sequence[Any],
    *,
    names: Sequence[str] | None = None,
    object_ids: Iterable[int] | None = None,
    include_background: bool = False,
    threshold: float = MASK_THRESHOLD,
) -> SegmentationResult:
    """Best-match IoU over the labelled frames of one sequence.

    gts: N HxW integer instance masks (only labelled frames); masks: N KxHxW predictions with
    the same K for every frame. ``object_ids``: ids to score in every frame (e.g. all regions
    of the sequence's .dat), so that an object absent from a frame is counted as empty.
    """
    if len(gts) != len(masks):
        raise InputError(f"{len(gts)} labelled frames but {len(masks)} predicted mask sets")
    names = [str(x) for x in names] if names is not None else [f"{i:06d}" for i in range(len(gts))]
    if len(names) != len(gts):
        raise InputError(f"{len(names)} names for {len(gts)} frames")
    ids = None if object_ids is None else list(object_ids)
    matches: list[ObjectMatch] = []
    n_empty = n_without = 0
    n_props = None
    for name, g, m in zip(names, gts, masks):
        mm = np.asarray(m)
        k = 1 if mm.ndim == 2 else mm.shape[0]
        if n_props is None:
            n_props = 2 * k
        elif n_props != 2 * k:
            raise InputError(f"{name}: {k} masks, but earlier frames had {n_props // 2}")
        got, empty = frame_best_matches(g, m, frame=name, object_ids=ids, include_background=include_background,
                                        threshold=threshold)
        matches += got
        n_empty += empty
        if not got:
            n_without += 1
    return SegmentationResult(tuple(matches), len(gts), n_without, n_empty, n_props or 0)


def combine_sequences(results: dict[str, SegmentationResult]) -> SegmentationResult:
    """Pool sequences: matches of all (frame names prefixed by the sequence), per_sequence kept."""
    matches = tuple(
        ObjectMatch(f"{seq}/{m.frame}", m.object_id, m.iou, m.proposal, m.n_pixels)
        for seq, r in results.items() for m in r.matches
    )
    props = {r.n_proposals for r in results.values()}
    return SegmentationResult(
        matches=matches,
        n_frames=sum(r.n_frames for r in results.values()),
        n_frames_without_objects=sum(r.n_frames_without_objects for r in results.values()),
        n_empty_objects=sum(r.n_empty_objects for r in results.values()),
        n_proposals=props.pop() if len(props) == 1 else -1,
        per_sequence=dict(results),
    )
