"""``sfmbench evaluate``: score files you already have (no method, no cache).

    sfmbench evaluate pose  --gt GT --est EST [--format tum|kitti] [--times FILE] [--delta 1]
                            [--delta-unit f|s] [--association tum|evo] [--scale metric|...]
                            [--as-evaluate-rpe] [--allow-partial] [--json]
    sfmbench evaluate depth --gt DIR --pred DIR [--protocol kitti|kitti_metric|none] [--any-size] [--json]
    sfmbench evaluate masks --gt MOSEG_SEQ_DIR --pred DIR [--json]
    sfmbench evaluate flow  --gt KITTI_TRAINING_DIR --pred DIR [--workers N] [--json]

The metric definitions are in ``sfmbench.metrics`` (pose, depth, segmentation, flow); this module
only parses arguments, calls ``sfmbench.evaluate`` and prints.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

STAT_KEYS = ("rmse", "mean", "median", "std", "min", "max")
#: A warning about some frames lists this many of them.
MAX_LISTED_FRAMES = 5


def register(subparsers) -> None:
    parser = subparsers.add_parser("evaluate", help="score prediction files against ground truth",
                                   description="Score trajectories, depth maps, motion masks or optical flow from files.")
    sub = parser.add_subparsers(dest="evaluate_command", metavar="KIND")

    pose = sub.add_parser("pose", help="relative pose error of a trajectory file")
    pose.add_argument("--gt", required=True, help="ground-truth trajectory file")
    pose.add_argument("--est", required=True, help="estimated trajectory file")
    pose.add_argument("--format", default="tum", choices=("tum", "kitti"),
                      help="tum: 't tx ty tz qx qy qz qw' lines; kitti: 12 numbers (3x4 pose) a line")
    pose.add_argument("--times", default=None, help="KITTI times.txt (one stamp per pose); default frame indices")
    pose.add_argument("--delta", type=float, default=1.0, help="pair distance (default 1)")
    pose.add_argument("--delta-unit", default="f", choices=("f", "s"), help="frames or seconds (default f)")
    pose.add_argument("--association", default="tum", choices=("tum", "evo"),
                      help="tum: reproduce evaluate_rpe.py --fixed_delta; evo: evo's association and RPE")
    pose.add_argument("--scale", default="metric", choices=("metric", "per_pair_gt_norm", "sim3"),
                      help="scale protocol applied before scoring (default metric)")
    pose.add_argument("--max-pairs", type=int, default=0,
                      help="tum mode: subsample to this many pairs as the script (0 = all, default)")
    pose.add_argument("--as-evaluate-rpe", action="store_true",
                      help="read TUM stamps as evaluate_rpe.py does: sorted, a repeated stamp keeps its last pose "
                           "(default: a repeated or decreasing stamp is an error naming the file and line); "
                           "the output says what it changed")
    pose.add_argument("--allow-partial", action="store_true",
                      help="score an estimate that covers less than 75%% of the ground truth's time span on the "
                           "overlap (default: refused); the output says partial and the coverage")
    pose.add_argument("--kitti-odometry", action="store_true",
                      help="also the KITTI devkit errors (segments 100..800 m: translation %%, deg/100 m), "
                           "one pose per frame in both files")
    pose.add_argument("--json", action="store_true", help="print one JSON object")
    pose.set_defaults(func=run_pose)

    depth = sub.add_parser("depth", help="depth metrics of a folder of predicted depth maps")
    depth.add_argument("--gt", required=True, help="folder of GT depth (uint16 PNG / 256, .npy, .npz) or a dataset root")
    depth.add_argument("--pred", required=True, help="folder of predictions (.npy, .npz, uint16 PNG / 256) named like the GT")
    depth.add_argument("--protocol", default="kitti", choices=("kitti", "kitti_metric", "none"),
                       help="kitti: caps 1e-3..80 m, Garg crop, per-image median scaling, clamp; kitti_metric: "
                            "the same without scaling; none: metric, no crop, no caps (kitti_metric and none also give KITTI's "
                            "D1-all on a KITTI stereo root)")
    depth.add_argument("--gt-format", default="auto",
                       help="auto, folder, or a loader format (kitti_raw, kitti_stereo_2015, kitti_stereo_2012, tum_rgbd)")
    depth.add_argument("--subset", action="store_true", help="score only the frames that have a prediction")
    depth.add_argument("--strict", action="store_true", help="fail on NaN/inf/non-positive predictions (default: count and exclude)")
    depth.add_argument("--any-size", action="store_true",
                       help="resize a prediction of any shape to the ground truth's (default: only the ground "
                            "truth's shape or an integer fraction or multiple of it, e.g. half size); the output "
                            "says which frames were resized")
    depth.add_argument("--json", action="store_true", help="print one JSON object")
    depth.set_defaults(func=run_depth)

    masks = sub.add_parser("masks", help="MoSeg best-match IoU of predicted motion masks")
    masks.add_argument("--gt", required=True, help="MoSeg sequence folder (with GroundTruth/) or a root of several")
    masks.add_argument("--pred", required=True, help="folder with <frame>.npy (KxHxW) or <frame>_<k>.png masks")
    masks.add_argument("--json", action="store_true", help="print one JSON object")
    masks.set_defaults(func=run_masks)

    flow = sub.add_parser("flow", help="KITTI flow end-point error and Fl of predicted flow files")
    flow.add_argument("--gt", required=True,
                      help="KITTI flow 2015/2012 training folder (or its parent) with flow_occ/ [flow_noc/, obj_map/], "
                           "or a folder of KITTI 16-bit flow PNGs (then only the 'all' region)")
    flow.add_argument("--pred", required=True,
                      help="folder (or a KITTI submission with flow/) of <name>.png (KITTI 16-bit), .flo (Middlebury) "
                           "or .npy (HxWx2) files, one per ground-truth image")
    flow.add_argument("--workers", type=int, default=None,
                      help="threads that read and score images (default: the CPUs available)")
    flow.add_argument("--json", action="store_true", help="print one JSON object")
    flow.set_defaults(func=run_flow)

    parser.set_defaults(func=lambda args: (parser.print_help(), 0)[1])


def _clean(obj: Any) -> Any:
    """NaN/inf -> None so that the output is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _print_json(obj: dict[str, Any]) -> None:
    print(json.dumps(_clean(obj), indent=2, allow_nan=False))


def run_pose(args: argparse.Namespace) -> int:
    from ..evaluate import evaluate_pose_files

    result, notes = evaluate_pose_files(args.gt, args.est, fmt=args.format, times=args.times, delta=args.delta,
                                        delta_unit=args.delta_unit, association=args.association, scale=args.scale,
                                        max_pairs=args.max_pairs, as_evaluate_rpe=args.as_evaluate_rpe,
                                        allow_partial=args.allow_partial)
    out = result.to_dict()
    out["notes"] = notes
    for note in notes:
        print(f"sfmbench: note: {note}", file=sys.stderr)
    if args.kitti_odometry:
        from ..evaluate.pose_files import evaluate_kitti_odometry_files

        out["kitti_odometry"] = evaluate_kitti_odometry_files(args.gt, args.est, fmt=args.format, times=args.times,
                                                              scale=args.scale).to_dict()
    if args.json:
        _print_json(out)
        return 0
    print(f"RPE ({out['association']} association, delta {args.delta:g} {args.delta_unit}, "
          f"scale {out['scale_protocol']}, error form {out['error_form']}): {out['pairs']} pairs; the estimate "
          f"covers {100 * out['coverage']:.1f} % of the ground truth's time span" + (" (partial)" if out["partial"] else ""))
    for note in notes:
        print(f"  note: {note}")
    for label, key, unit in (("translation", "translation_m", "m"), ("rotation", "rotation_deg", "deg")):
        stats = out[key]
        print(f"  {label:<12}" + "  ".join(f"{k} {stats[k]:.6f}" for k in STAT_KEYS) + f"  [{unit}]")
    if "kitti_odometry" in out:
        k = out["kitti_odometry"]
        print(f"KITTI odometry ({k['segments']} segments): translation {k['translation_pct']} %, "
              f"rotation {k['rotation_deg_per_100m']} deg/100 m")
    return 0


def run_depth(args: argparse.Namespace) -> int:
    from ..evaluate import evaluate_depth_folders

    evaluation, fmt = evaluate_depth_folders(args.gt, args.pred, args.protocol, gt_format=args.gt_format,
                                             subset=args.subset, strict=args.strict, any_size=args.any_size)
    out = evaluation.to_dict()
    out.update(evaluation.extra)
    out["gt_format"] = fmt
    resized = out.get("resized_any_size") or []
    if resized:
        print(f"sfmbench: note: --any-size: {len(resized)} prediction(s) of a shape without an integer factor to "
              f"the ground truth's were resized to it (e.g. {resized[0]})", file=sys.stderr)
    if evaluation.n_invalid_pred:
        worst = sorted((r for r in evaluation.per_image if r.n_invalid_pred), key=lambda r: -r.n_invalid_pred)
        frames = ", ".join(f"{r.name} ({r.n_invalid_pred} px)" for r in worst[:MAX_LISTED_FRAMES])
        more = f" and {len(worst) - MAX_LISTED_FRAMES} more" if len(worst) > MAX_LISTED_FRAMES else ""
        print(f"sfmbench: warning: {evaluation.n_invalid_pred} scored pixels had NaN/inf/non-positive predicted "
              f"depth; they were excluded and are counted in n_invalid_pred (frames {frames}{more}; --strict "
              "refuses them)", file=sys.stderr)
    if args.json:
        _print_json(out)
        return 0
    print(f"depth ({args.protocol} protocol, ground truth: {fmt}): {out['n_images']} images "
          f"({out['n_images_empty']} without valid pixels), {out['n_valid_pixels']} valid pixels, "
          f"{out['n_invalid_pred']} invalid predictions")
    from ..metrics.depth import METRIC_NAMES

    print("  " + "  ".join(f"{k} {out[k]:.4f}" if out[k] is not None else f"{k} nan" for k in METRIC_NAMES))
    if out.get("d1_skipped"):
        print(f"  D1 not computed: {out['d1_skipped']}")
    elif out.get("d1_all") is not None:
        print(f"  D1-all {out['d1_all']:.4f} % over {out['d1_gt_px']} ground-truth disparity pixels of "
              f"{out['d1_images']} images (devkit hole fill; density {out['d1_density']:.4f})")
    return 0


def run_masks(args: argparse.Namespace) -> int:
    from ..evaluate import evaluate_mask_folder

    result = evaluate_mask_folder(args.gt, args.pred)
    out = result.to_dict()
    if args.json:
        _print_json(out)
        return 0
    fmt = lambda v: "nan" if v is None else f"{v:.4f}"  # noqa: E731
    print(f"MoSeg best-match IoU over {out['n_proposals']} proposals: {fmt(out['mean_iou'])} "
          f"({out['n_objects']} objects in {out['n_frames']} labelled frames; frame mean {fmt(out['mean_iou_frames'])}; "
          f"{out['n_empty_objects']} empty objects)")
    for name, seq in out.get("per_sequence", {}).items():
        print(f"  {name:<24} {fmt(seq['mean_iou'])}  ({seq['n_objects']} objects)")
    return 0


#: Row labels of ``evaluate flow``'s table: which ground-truth pixels each region holds.
FLOW_REGION_LABELS = {"all": "all (flow_occ)", "bg": "bg (obj_map 0)", "fg": "fg (obj_map > 0)", "noc": "noc (flow_noc)",
                      "noc_bg": "noc_bg", "noc_fg": "noc_fg", "occ": "occ (occluded only)"}


def run_flow(args: argparse.Namespace) -> int:
    from ..evaluate import evaluate_flow_folders

    result = evaluate_flow_folders(args.gt, args.pred, workers=args.workers)
    out = result.to_dict()
    ignored = out["ignored_predictions"]
    if ignored:
        print(f"sfmbench: note: {len(ignored)} prediction file(s) without ground truth ignored: "
              f"{', '.join(ignored[:MAX_LISTED_FRAMES])}" + (" ..." if len(ignored) > MAX_LISTED_FRAMES else ""),
              file=sys.stderr)
    if args.json:
        _print_json(out)
        return 0
    filled = out["n_images_filled"]
    print(f"flow ({out['layout']} ground truth {out['gt']}; predictions {out['pred']}): {out['n_images']} images, "
          f"density {100 * out['density']:.2f} % of {out['n_gt_pixels']} ground-truth pixels"
          + (f" ({filled} images with missing pixels, filled as the KITTI devkit does)" if filled else ""))
    print(f"  {'region':<20} {'EPE (px)':>9} {'Fl (%)':>8} {'pixels':>11} {'images':>7}")
    fmt = lambda v, spec: "nan" if v is None else format(v, spec)  # noqa: E731
    for region in result.evaluation.regions:
        r = out[region]
        print(f"  {FLOW_REGION_LABELS.get(region, region):<20} {fmt(r['epe'], '.4f'):>9} {fmt(r['fl'], '.4f'):>8} "
              f"{r['n_valid']:>11} {r['n_images']:>7}")
    print("  Fl: outliers (EPE > 3 px and > 5 % of |gt|), pooled over images (KITTI 2015 devkit); "
          "EPE: mean over images of each image's mean (KITTI 2012 devkit)")
    return 0
