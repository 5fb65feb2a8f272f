"""From cached predictions and ground truth to long-form records, through sfmbench.metrics only.

The harness computes no metric itself: every number comes from a function of
``sfmbench.metrics`` (depth, pose, segmentation, flow). This module only picks the frames, builds
the protocol objects from the suite preset, and names the records.
"""
from __future__ import annotations

from collections.abc import Callable
from collections.abc import Sequence as SequenceABC

import numpy as np

from ..data.kitti_stereo import DISPARITY_META_KEY, FLOW_NOC_META_KEY
from ..errors import DatasetError
from ..report import records as R
from ..report.records import Record
from ..scale import ScaleProtocol
from ..suites.spec import Association, MethodSpec, Suite, Task
from ..types import Prediction, Sequence

# Depth: sfmbench.metrics.depth names -> long-form names.
DEPTH_METRICS = {"si_log": "si_log_rmse", "abs_rel": "abs_rel", "sq_rel": "sq_rel", "rmse": "rmse",
                 "rmse_log": "rmse_log", "a1": "delta_1.25", "a2": "delta_1.25^2", "a3": "delta_1.25^3"}
MOVING_SUFFIX = "_moving"
STATIC_SUFFIX = "_static"
# D1 (sfmbench.metrics.disparity) per frame: percent, and the counts the table pools.
D1_ALL = "d1_all"
D1_BAD_PX = "d1_bad_px"
D1_GT_PX = "d1_gt_px"
D1_DENSITY = "d1_density"
# Flow (sfmbench.metrics.flow) per frame: ``flow_epe_<region>`` (px) and, for the pooled Fl,
# ``fl_<region>_bad_px`` / ``fl_<region>_gt_px`` with ``fl_<region>`` (percent) beside them.
FLOW_EPE = "flow_epe_{}"
FL = "fl_{}"
FL_BAD_PX = "fl_{}_bad_px"
FL_GT_PX = "fl_{}_gt_px"

#: A function giving the moving-object pixel mask (HxW bool) of frame i, or None where the
#: data does not mark moving objects.
MovingMaskFn = Callable[[Sequence, int], "np.ndarray | None"]


def depth_protocol(suite: Suite, spec: MethodSpec):
    """The sfmbench.metrics.depth protocol of one table row."""
    from ..metrics import depth as mdepth

    scaling = mdepth.Scaling.MEDIAN if spec.scale is ScaleProtocol.MEDIAN else mdepth.Scaling.NONE
    return mdepth.DepthProtocol(
        name=f"{suite.name}:{spec.scale.value}", min_depth=suite.depth.min_depth, max_depth=suite.depth.max_depth,
        crop=suite.depth.crop, scaling=scaling, clamp_prediction=suite.depth.clamp_prediction,
        invalid_prediction=mdepth.InvalidPrediction.EXCLUDE,
    )


def default_moving_mask(seq: Sequence, i: int) -> np.ndarray | None:
    """Moving-object pixels from the frame's instance mask (KITTI 2015 obj_map, built-in data)."""
    mask = seq.frames[i].instance_mask
    if mask is None:
        return None
    return np.asarray(mask) > 0


#: The generator's folder of exact extra ground truth (sfmbench.data.synth: GT_FOLDER).
SYNTH_GT_FOLDER = "sfmbench_gt"


def moving_mask_for(root) -> MovingMaskFn:
    """Moving-object pixels: the frame's instance mask where the loader gives one, else (built-in
    data) ``<root>/sfmbench_gt/<sequence>/<frame>.npz`` key ``instance_mask`` > 0, else None."""
    from pathlib import Path

    base = None if root is None else Path(root) / SYNTH_GT_FOLDER

    def fn(seq: Sequence, i: int) -> np.ndarray | None:
        mask = default_moving_mask(seq, i)
        if mask is not None or base is None:
            return mask
        path = base / seq.name / f"{seq.frames[i].name}.npz"
        if not path.is_file():
            return None
        with np.load(path, allow_pickle=False) as data:
            return np.asarray(data["instance_mask"]) > 0 if "instance_mask" in data.files else None

    return fn


def score_depth(suite: Suite, spec: MethodSpec, dataset: str, seq: Sequence, preds: SequenceABC[Prediction],
                moving_mask: MovingMaskFn = default_moving_mask) -> list[Record]:
    """Per-frame depth records: the Eigen set and SI log RMSE (all valid pixels), SI log RMSE and
    abs_rel of the moving-object pixels and of the static pixels (at the whole image's scale),
    and ``coverage`` = scored pixels / valid ground-truth pixels (the fraction a sparse method
    covers). Frames without ground-truth depth are not scored.

    D1 (``sfmbench.metrics.disparity``, KITTI 2015's outlier rate with the devkit's hole fill)
    for rows whose scale protocol is metric, on frames whose loader kept the raw ground-truth
    disparity (``Frame.meta["disparity"]``) of a rectified pair (``seq.baseline_m``): the
    predicted depth becomes disparity through the same ``fx * B`` that made the ground truth's
    depth; over every pixel with ground-truth disparity (no depth caps, no crop: the devkit's
    region). Records ``d1_all`` (percent), ``d1_bad_px`` and ``d1_gt_px`` (the counts the table
    pools) and ``d1_density``. A frame without a depth prediction is scored as an empty map.
    Median-scaled rows get none: they have no metric disparity.

    A frame whose data cannot be read (the loader's DatasetError) or whose ground truth has no
    valid pixel (an all-zero disparity map) is not scored and gets an ``@input_error`` record
    naming it (its file where the loader says which), never dropped silently."""
    from ..metrics import depth as mdepth
    from ..metrics import disparity as mdisp

    protocol = depth_protocol(suite, spec)
    out: list[Record] = []
    d1_rows = spec.scale is ScaleProtocol.METRIC and seq.baseline_m is not None

    def rec(frame: str, metric: str, value: float) -> None:
        out.append(Record(suite.name, dataset, spec.model, spec.variant, seq.name, frame, metric, float(value)))

    def input_error(frame: str, message: str) -> None:
        out.append(Record(suite.name, dataset, spec.model, spec.variant, seq.name, frame, R.INPUT_ERROR, message))

    names = getattr(seq.frames, "names", None)
    for i, pred in enumerate(preds):
        try:
            frame = seq.frames[i]
        except DatasetError as exc:
            input_error(names[i] if names else str(i), " ".join(str(exc).split()))
            continue
        if frame.depth is None:
            continue
        gt = np.asarray(frame.depth, dtype=np.float64)
        if not mdepth.valid_gt_mask(gt, protocol).any():
            crop = "" if protocol.crop.value == "none" else f" inside the {protocol.crop.value} crop"
            input_error(frame.name, f"{_ground_truth_file(frame, seq)}: no valid ground-truth depth (no pixel "
                                    f"finite and within {protocol.min_depth:g}..{protocol.max_depth:g} m{crop}; "
                                    "an all-zero disparity map?): not scored")
            continue
        gt_disparity = frame.meta.get(DISPARITY_META_KEY) if d1_rows else None
        if gt_disparity is not None:
            depth = np.zeros(gt.shape) if pred.depth is None else pred.depth
            d1 = mdisp.d1_image_from_depth(depth, gt_disparity, seq.intrinsics.fx * seq.baseline_m, name=frame.name)
            if d1.n_gt:
                rec(frame.name, D1_ALL, d1.d1)
                rec(frame.name, D1_BAD_PX, d1.n_bad)
                rec(frame.name, D1_GT_PX, d1.n_gt)
                rec(frame.name, D1_DENSITY, d1.density)
        if pred.depth is None:  # no estimate for this frame: zero coverage, nothing else
            rec(frame.name, "coverage", 0.0)
            continue
        res = mdepth.evaluate_depth_image(pred.depth, gt, protocol, name=frame.name)
        n_gt = res.n_valid + res.n_invalid_pred
        if n_gt == 0:
            continue
        rec(frame.name, "coverage", res.n_valid / n_gt)
        rec(frame.name, "n_valid_px", res.n_valid)
        if res.n_valid == 0:
            continue
        rec(frame.name, "scale", res.scale)
        for name, value in res.metrics.items():
            rec(frame.name, DEPTH_METRICS.get(name, name), value)
        moving = moving_mask(seq, i)
        if moving is not None and moving.any():
            for sub, suffix in ((moving, MOVING_SUFFIX), (~moving, STATIC_SUFFIX)):
                # at the whole image's scale: a median-scaled row is scaled once per image, and a
                # scale fitted on the subset alone would hide the subset's own scale error
                r = mdepth.evaluate_depth_image(pred.depth, gt, protocol, mask=sub, name=frame.name,
                                                scale=res.scale)
                if r.n_valid:
                    rec(frame.name, "si_log_rmse" + suffix, r.metrics["si_log"])
                    rec(frame.name, "abs_rel" + suffix, r.metrics["abs_rel"])
    return out


def _ground_truth_file(frame, seq: Sequence) -> str:
    """The file of a frame's ground truth where the loader says (``meta["depth_path"]``), else
    its image (``meta["path"]``), else ``<sequence>/<frame>``."""
    return str(frame.meta.get("depth_path") or frame.meta.get("path") or f"{seq.name}/{frame.name}")


def score(suite: Suite, spec: MethodSpec, dataset: str, seq: Sequence, preds: SequenceABC[Prediction],
          moving_mask: MovingMaskFn = default_moving_mask) -> list[Record]:
    """Records of one (row, sequence) for the suite's task."""
    if suite.task is Task.DEPTH:
        return score_depth(suite, spec, dataset, seq, preds, moving_mask)
    if suite.task is Task.POSE:
        return score_pose(suite, spec, dataset, seq, preds)
    if suite.task is Task.MASKS:
        return score_masks(suite, spec, dataset, seq, preds)
    if suite.task is Task.FLOW:
        return score_flow(suite, spec, dataset, seq, preds)
    raise ValueError(f"unknown task {suite.task}")


def _pose_scale(spec: MethodSpec):
    from ..metrics import pose as mpose

    return {ScaleProtocol.GT_PAIR_NORM: mpose.ScaleProtocol.PER_PAIR_GT_NORM,
            ScaleProtocol.SIM3: mpose.ScaleProtocol.SIM3}.get(spec.scale, mpose.ScaleProtocol.METRIC)


def _runs(available: SequenceABC[bool]) -> list[tuple[int, int]]:
    """Maximal runs [a, b) of consecutive True entries."""
    out, start = [], None
    for i, ok in enumerate([*available, False]):
        if ok and start is None:
            start = i
        elif not ok and start is not None:
            out.append((start, i))
            start = None
    return out


def score_pose(suite: Suite, spec: MethodSpec, dataset: str, seq: Sequence,
               preds: SequenceABC[Prediction]) -> list[Record]:
    """Frame-to-frame relative pose error (``sfmbench.metrics.pose.relative_pose_error_indexed``).

    A pair i -> i+1 is scored when the method estimated it and both frames have ground truth.
    The error form follows ``suite.pose.association``: ``TUM`` computes each pair's error as
    the TUM benchmark's ``evaluate_rpe.py`` does (``E = B A^-1``, ``ErrorForm.TUM_SCRIPT``),
    ``EVO`` as evo and Sturm et al.'s eq. 2 write it (``E = A^-1 B``, ``ErrorForm.PAPER``); the
    rotation errors are the same, the translations differ by the estimated rotation acting on
    the true step. Every consecutive pair counts (the loader has associated the frames; the
    script's rule that the last pose ends no pair does not apply to per-pair estimates).
    Pairs without an estimate are counted (``rpe_pairs_missing``), never dropped silently; the
    scored pairs form runs of consecutive frames, each chained into a trajectory and passed to
    the metric; the statistics (``metrics.pose.Stats``) are over all scored pairs. KITTI devkit
    errors (pose suites that ask for them) need an estimate for every pair; rows that are not
    metric are Sim(3)-aligned first (the devkit takes metric or Sim(3) only).
    """
    from ..geometry.transforms import se3_inverse
    from ..metrics import pose as mpose

    delta = suite.pose.delta
    form = mpose.ErrorForm.TUM_SCRIPT if suite.pose.association is Association.TUM else mpose.ErrorForm.PAPER
    if delta != 1:
        raise ValueError("the harness scores frame-to-frame RPE (delta 1) from per-pair predictions")
    n = len(seq.frames)
    gt, names = [], []
    for frame in seq.frames:   # one pass; images are not kept
        gt.append(frame.world_from_cam)
        names.append(frame.name)
    have_gt = [g is not None for g in gt]
    pair_ok = [have_gt[i] and have_gt[i + 1] for i in range(n - 1)]
    est_ok = [preds[i].cam1_from_cam0 is not None for i in range(n - 1)]
    scale = _pose_scale(spec)
    out: list[Record] = []

    def rec(frame: str, metric: str, value: float) -> None:
        out.append(Record(suite.name, dataset, spec.model, spec.variant, seq.name, frame, metric, float(value)))

    trans, rot = [], []
    scorable = [a and b for a, b in zip(pair_ok, est_ok)]
    for a, b in _runs(scorable):       # pairs a..b-1, frames a..b
        est = [np.eye(4)]
        for i in range(a, b):
            est.append(est[-1] @ se3_inverse(preds[i].cam1_from_cam0))
        res = mpose.relative_pose_error_indexed(np.stack([gt[i] for i in range(a, b + 1)]), np.stack(est),
                                                delta=1, scale=scale, error_form=form)
        for k, i in enumerate(range(a, b)):
            rec(names[i], "rpe_trans_m", res.translation_m[k])
            rec(names[i], "rpe_rot_deg", res.rotation_deg[k])
        trans.append(res.translation_m)
        rot.append(res.rotation_deg)
    n_gt_pairs = sum(pair_ok)
    rec("", "rpe_pairs", sum(scorable))
    rec("", "rpe_pairs_missing", sum(1 for p, e in zip(pair_ok, est_ok) if p and not e))
    if n_gt_pairs == 0:
        return out
    t_stats = mpose.Stats.of(np.concatenate(trans) if trans else np.zeros(0))
    r_stats = mpose.Stats.of(np.concatenate(rot) if rot else np.zeros(0))
    for stat in ("rmse", "mean", "median"):
        rec("", f"rpe_trans_m_{stat}", getattr(t_stats, stat))
        rec("", f"rpe_rot_deg_{stat}", getattr(r_stats, stat))
    if suite.pose.kitti_devkit and all(scorable) and n > 1:
        est = [np.eye(4)]
        for i in range(n - 1):
            est.append(est[-1] @ se3_inverse(preds[i].cam1_from_cam0))
        kscale = mpose.ScaleProtocol.METRIC if spec.scale is ScaleProtocol.METRIC else mpose.ScaleProtocol.SIM3
        k = mpose.kitti_odometry_errors(np.stack(gt), np.stack(est), scale=kscale)
        rec("", "kitti_segments", k.n_segments)
        if k.n_segments:
            rec("", "kitti_t_err_pct", k.translation_pct)
            rec("", "kitti_r_err_deg_per_100m", k.rotation_deg_per_100m)
    return out


def score_masks(suite: Suite, spec: MethodSpec, dataset: str, seq: Sequence,
                preds: SequenceABC[Prediction]) -> list[Record]:
    """Best-match IoU with complements (``sfmbench.metrics.segmentation.evaluate_sequence``) over
    the labelled frames; one record per (frame, object) as ``<frame>:<object id>``. A labelled
    frame without predicted masks (the last frame of a sequence has no pair) is counted in
    ``labelled_frames_without_masks`` and not scored."""
    from ..metrics import segmentation as mseg

    labelled = [i for i in range(len(seq.frames)) if seq.frames[i].instance_mask is not None]
    scored = [i for i in labelled if preds[i].masks is not None]
    out: list[Record] = []

    def rec(frame: str, metric: str, value: float) -> None:
        out.append(Record(suite.name, dataset, spec.model, spec.variant, seq.name, frame, metric, float(value)))

    rec("", "labelled_frames", len(labelled))
    rec("", "labelled_frames_without_masks", len(labelled) - len(scored))
    if not scored:
        return out
    frames = [seq.frames[i] for i in scored]
    res = mseg.evaluate_sequence([f.instance_mask for f in frames], [preds[i].masks for i in scored],
                                 names=[f.name for f in frames], threshold=suite.masks.threshold)
    for m in res.matches:
        rec(f"{m.frame}:{m.object_id}", "best_match_iou", m.iou)
    rec("", "best_match_iou_sequence", res.mean_iou)
    rec("", "n_objects", res.n_objects)
    return out


def score_flow(suite: Suite, spec: MethodSpec, dataset: str, seq: Sequence,
               preds: SequenceABC[Prediction]) -> list[Record]:
    """Per-frame optical-flow records (``sfmbench.metrics.flow``) of every frame that starts a pair.

    The ground truth is the frame's ``flow`` (NaN = no ground truth: KITTI's ``flow_occ``), its
    non-occluded pixels ``meta["flow_noc_valid"]`` (``flow_noc``) and its ``instance_mask``
    (``obj_map``: 0 background, > 0 objects) where the loader gives them. For each region the
    metric defines for that ground truth, with a pixel in it: ``flow_epe_<region>`` (the frame's
    mean end-point error, px; the table averages frames, as the KITTI 2012 devkit averages
    images) and ``fl_<region>`` (%) with the counts ``fl_<region>_bad_px`` / ``fl_<region>_gt_px``
    that the table pools (as the 2015 devkit pools its images). A prediction must give a finite
    flow at every pixel with ground truth (``sfmbench.runner.validate``).

    Not scored, and named: a frame whose data cannot be read or that has no ground-truth flow or
    no valid pixel in it, a sequence of one frame (``@input_error``); a pair the method gave no
    flow for (``@error``: the row has the flow capability)."""
    from ..metrics import flow as mflow

    out: list[Record] = []

    def rec(frame: str, metric: str, value) -> None:
        out.append(Record(suite.name, dataset, spec.model, spec.variant, seq.name, frame, metric,
                          value if isinstance(value, str) else float(value)))

    names = getattr(seq.frames, "names", None)
    n = len(seq.frames)
    for i in range(max(1, n - 1)):
        try:
            frame = seq.frames[i]
        except DatasetError as exc:
            rec(names[i] if names else str(i), R.INPUT_ERROR, " ".join(str(exc).split()))
            continue
        where = str(frame.meta.get("flow_path") or frame.meta.get("path") or f"{seq.name}/{frame.name}")
        if n < 2:
            rec(frame.name, R.INPUT_ERROR, f"{where}: no next frame to pair with (a KITTI image id needs its _10 "
                                           "and _11 images): not scored")
            continue
        if frame.flow is None:
            rec(frame.name, R.INPUT_ERROR, f"{where}: no ground-truth flow for this frame (KITTI: flow_occ/"
                                           f"{frame.name}.png): not scored")
            continue
        gt = np.asarray(frame.flow, dtype=np.float64)
        valid_occ = np.isfinite(gt).all(axis=-1)
        if not valid_occ.any():
            rec(frame.name, R.INPUT_ERROR, f"{where}: no valid ground-truth flow (every pixel marked invalid): "
                                           "not scored")
            continue
        if preds[i].flow is None:
            nxt = names[i + 1] if names else seq.frames[i + 1].name   # (a lazy sequence has its names)
            rec(frame.name, R.ERROR, f"no flow predicted for the pair {frame.name} -> {nxt}")
            continue
        res = mflow.flow_image_errors(preds[i].flow, gt, valid_occ, frame.meta.get(FLOW_NOC_META_KEY),
                                      frame.instance_mask, name=f"{seq.name}/{frame.name}")
        for region, r in res.items():
            if not r.n_valid:
                continue
            rec(frame.name, FLOW_EPE.format(region), r.epe)
            rec(frame.name, FL.format(region), r.fl)
            rec(frame.name, FL_BAD_PX.format(region), r.n_outliers)
            rec(frame.name, FL_GT_PX.format(region), r.n_valid)
    return out
