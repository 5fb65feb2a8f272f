"""Checks on what a method returned, with errors that say what was expected.

A method's ``predict`` must return one :class:`~sfmbench.types.Prediction` per frame.
Depth must have the frame's size (H, W) and be non-negative; NaN and 0 mean "no estimate"
(sparse methods), +-inf is an error. Masks must be KxHxW in [0, 1]; flow HxWx2 and finite.
A pose of the last frame is ignored (there is no next frame). Anything else raises
:class:`~sfmbench.errors.PluginError` naming the method, sequence and frame.
"""
from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from typing import Any

import numpy as np

from ..errors import PluginError
from ..types import Capability, Prediction, Sequence


def validate_predictions(method: str, sequence: Sequence, predictions: Any,
                         required: frozenset[Capability], every_frame: bool = False) -> list[Prediction]:
    """Return ``predictions`` as a list after checking it against ``sequence``.

    ``required`` are the capabilities the suite scores: e.g. a depth suite needs at least
    one frame with depth (an all-empty answer is a plugin bug, not a zero-coverage result).
    ``every_frame`` (``Method.predicts_every_frame``): each frame with ground-truth depth needs a
    depth, each labelled frame but the last masks, each pair a motion; a prediction's
    ``info["missing"]`` names what was looked for.
    """
    where = f"model {method!r} on sequence {sequence.name!r}"
    if isinstance(predictions, Prediction) or not isinstance(predictions, SequenceABC):
        raise PluginError(f"{where}: predict must return a list of Prediction (one per frame), "
                          f"got {type(predictions).__name__}")
    preds = list(predictions)
    n = len(sequence.frames)
    if len(preds) != n:
        raise PluginError(f"{where}: predict returned {len(preds)} predictions for {n} frames")
    h, w = sequence.intrinsics.height, sequence.intrinsics.width
    names = _frame_names(sequence)
    for i, p in enumerate(preds):
        at = f"{where}, frame {i} ({names[i]})"
        if not isinstance(p, Prediction):
            raise PluginError(f"{at}: expected a Prediction, got {type(p).__name__}")
        if p.depth is not None:
            d = np.asarray(p.depth)
            if d.shape != (h, w):
                raise PluginError(f"{at}: depth has shape {d.shape}, expected {(h, w)} (the frame's HxW); "
                                  "resize to the input size before returning")
            if not np.issubdtype(d.dtype, np.floating) and not np.issubdtype(d.dtype, np.integer):
                raise PluginError(f"{at}: depth dtype {d.dtype} is not numeric")
            if np.isinf(d).any():
                raise PluginError(f"{at}: depth contains {int(np.isinf(d).sum())} inf values "
                                  "(use 0 or NaN for 'no estimate')")
            if (np.nan_to_num(d, nan=0.0) < 0).any():
                raise PluginError(f"{at}: depth contains negative values (min {np.nanmin(d):.3g} m)")
        if p.masks is not None:
            m = np.asarray(p.masks)
            if m.shape[1:] != (h, w):
                raise PluginError(f"{at}: masks have shape {m.shape}, expected Kx{h}x{w}")
            if not np.isfinite(m).all():
                raise PluginError(f"{at}: masks contain NaN or inf")
            if m.size and (m.min() < 0 or m.max() > 1):
                raise PluginError(f"{at}: masks must lie in [0, 1], got [{m.min():.3g}, {m.max():.3g}]")
        if p.flow is not None:
            f = np.asarray(p.flow)
            if f.shape != (h, w, 2):
                raise PluginError(f"{at}: flow has shape {f.shape}, expected {(h, w, 2)}")
            if not np.isfinite(f).all():
                raise PluginError(f"{at}: flow contains NaN or inf")
    if every_frame:
        _check_every_frame(where, sequence, preds, required, names)
    if Capability.DEPTH in required and not any(p.depth is not None for p in preds):
        raise PluginError(f"{where}: the suite scores depth but no prediction has depth")
    if Capability.POSE in required and n > 1 and not any(p.cam1_from_cam0 is not None for p in preds[:-1]):
        raise PluginError(f"{where}: the suite scores camera motion but no pair has cam1_from_cam0")
    if Capability.MASKS in required and n > 1 and not any(p.masks is not None for p in preds):
        raise PluginError(f"{where}: the suite scores motion masks but no prediction has masks")
    if Capability.FLOW in required and n > 1 and not any(p.flow is not None for p in preds):
        raise PluginError(f"{where}: the suite scores optical flow but no pair has flow")
    return preds


def _frame_names(sequence: Sequence) -> list[str]:
    frames = sequence.frames
    names = getattr(frames, "names", None)
    if names is not None:
        return list(names)
    return [getattr(f, "name", str(i)) for i, f in enumerate(frames)]


def _check_every_frame(where: str, sequence: Sequence, preds: list[Prediction], required: frozenset[Capability],
                       names: list[str]) -> None:
    """PluginError at the first frame the suite scores without an answer. Frames are decoded only
    where the ground truth must be looked at: the labels of a masks suite, the depth of frames
    whose loader does not list the frames with depth (``Sequence.meta["frames_with_depth"]``)."""
    n = len(preds)
    with_depth = sequence.meta.get("frames_with_depth")
    decode = Capability.MASKS in required or (Capability.DEPTH in required and with_depth is None)
    frames = iter(sequence.frames) if decode else iter([None] * len(names))   # one frame at a time
    for i, frame in enumerate(frames):
        p = preds[i]
        gaps = []
        if Capability.DEPTH in required and p.depth is None and (
                names[i] in with_depth if with_depth is not None else frame.depth is not None):
            gaps.append("depth (the frame has ground-truth depth)")
        if Capability.MASKS in required and frame.instance_mask is not None and p.masks is None and i < n - 1:
            gaps.append("masks (the frame is labelled)")
        if Capability.POSE in required and i < n - 1 and p.cam1_from_cam0 is None:
            gaps.append("the motion to the next frame")
        if Capability.FLOW in required and i < n - 1 and p.flow is None:
            gaps.append("flow to the next frame")
        if gaps:
            looked = f"; looked for {p.info['missing']}" if p.info.get("missing") else ""
            raise PluginError(f"{where}, frame {i} ({names[i]}): no {' and no '.join(gaps)}{looked}")
