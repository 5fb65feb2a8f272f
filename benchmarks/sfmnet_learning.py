"""Does SfM-Net learn depth on the built-in street scenes? (a benchmark script, not a test)

Trains each SfM-Net variant through the registry (``create_model("sfmnet_<variant>",
profile=...)``) on the built-in KITTI-raw training split and scores depth on the test split
against the ``const_depth`` and ``layout_prior`` floors:

* ``si_log``: scale-invariant log RMSE per image (Eigen et al., lambda = 1), averaged over
  test frames; depth caps 1e-3..80 m on the ground truth.
* ``si_log_moving``: the same per-image log residual, with the image's mean log ratio removed
  over *all* valid pixels, but its RMS taken over moving-object pixels only (exact instance
  masks from ``sfmbench_gt``): how wrong the moving objects are relative to the scene.
* ``moving_log_bias``: the mean of that residual over the moving-object pixels (natural log;
  > 0: the moving objects are predicted too far relative to the scene, as monocular training
  puts a vehicle that moves with the camera; +0.69 is twice too far).
* ``si_log_static``: si_log over the pixels that are not on moving objects only (the image's
  scale taken from those pixels too): the depth of the rigid scene, which the camera motion
  alone explains.
* ``vs_layout``: si_log relative to the layout prior's (target: <= 0.70).
* ``static_log_slope`` and ``static_depth_bins`` (:func:`static_depth_bins`): the static
  pixels' error by true depth (its bias, RMS and share of the squared error per bin) and the
  slope of centred log prediction on centred log truth (below 1: the depth range is compressed).
* ``mask_any_frac`` (runs with motion masks): fraction of test pixels where some mask is above
  0.5; near 0 means the masks collapsed and the variant ran as ``seq_nomasks`` does, unless
  ``mask_mean`` (the mean mask value) is well above 0 with a small ``mask_spatial_sd`` (the
  per-image standard deviation of each mask, averaged): masks spread evenly over the image add
  one more global motion instead of segmenting.
  ``mask_on_moving`` / ``mask_on_static``: the same fraction over the moving-object pixels and
  over the rest (masks that found the moving objects have the first far above the second).
* ``rot_err_deg``, ``t_dir_err_deg`` (runs that predict camera motion): mean rotation angle of
  ``inv(gt) est`` and mean angle between the estimated and ground-truth translation directions
  (``metrics.pose.translation_direction_error_deg``) over the test pairs; ``t_dir_y`` is the
  mean vertical component of the estimated unit translation (y down), ``t_dir_y_rmse`` the
  RMS of its difference from the ground truth's per pair. The built-in streets' cameras are
  pitched by up to 2.5 degrees, so the truth is not 0 (the 6 test drives' mean is printed with
  the floors): a network that explains the road's depth gradient by tilting its heading, or
  that never learns the pitch, shows it here. The floors printed beside them: the identity
  rotation's error and a constant straight-ahead heading's (:func:`pose_floors`).

Usage::

    python benchmarks/sfmnet_learning.py [--data-root DIR] [--profile default] [--steps N]
        [--runs stereo,seq_nomasks,seq_masks,seq_masks_stereo_loss,...] [--seed 0 | --seeds 0,1,2] [--work DIR]
        [--json OUT.json] [--data-preset default|more_train]

Without ``--data-root`` the built-in scenes (``--data-preset``, ``default`` unless told, seed 0)
are written to ``--work``/data (``--work``/data_PRESET for another preset). ``more_train`` has
the same test frames and four times the training drives. Runs (name -> variant, overrides,
what the table row must say) are listed in :data:`RUNS`.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

MIN_DEPTH_M, MAX_DEPTH_M = 1e-3, 80.0
TARGET_RATIO = 0.70

#: no street motion prior: what "fully self-supervised" means for a sequence run
_NO_PRIOR = {"translation_prior_m": [0.0, 0.0, 0.0]}
#: stereo pairs in the loss beside the temporal pair (monodepth2's "MS"): no motion prior
_STEREO_LOSS = {**_NO_PRIOR, "weights": {"photometric_stereo": 1.0}}
_STEREO_LOSS_USES = "stereo pairs in the loss (known baseline)"


def _ablation(variant: str, what: str, **overrides) -> tuple[str, dict, str]:
    """A fully self-supervised run of ``sfmnet_<variant>`` (no motion prior) with ``overrides``;
    its table row says "none; <what>"."""
    return f"sfmnet_{variant}", {"overrides": {**_NO_PRIOR, **overrides}}, f"none; {what}"


def _stereo(what: str, **overrides) -> tuple[str, dict, str]:
    """A run of ``sfmnet_stereo`` with ``overrides``; its row says "stereo baseline (known); <what>"."""
    return "sfmnet_stereo", {"overrides": overrides}, f"stereo baseline (known); {what}"


#: name -> (registry model, config, what it uses beyond the images): the README's five rows, then
#: each of the CPU preset's choices switched back one at a time (docs/sfmnet_learning.md's first table)
RUNS: dict[str, tuple[str, dict, str]] = {
    "stereo": ("sfmnet_stereo", {}, "stereo baseline (known)"),
    "seq_masks_stereo_loss": ("sfmnet_seq_masks", {"overrides": _STEREO_LOSS}, _STEREO_LOSS_USES),
    "seq_nomasks_stereo_loss": ("sfmnet_seq_nomasks", {"overrides": _STEREO_LOSS}, _STEREO_LOSS_USES),
    "seq_masks": ("sfmnet_seq_masks", {"overrides": _NO_PRIOR}, "none (fully self-supervised)"),
    "seq_nomasks": ("sfmnet_seq_nomasks", {"overrides": _NO_PRIOR}, "none (fully self-supervised)"),
    "stereo_relu_head": _stereo("the paper's ReLU depth head", depth_head="paper_relu"),
    "seq_nomasks_relu_head": _ablation("seq_nomasks", "the paper's ReLU depth head", depth_head="paper_relu"),
    "stereo_no_ssim": _stereo("plain L1 photometric error", ssim=False),
    "seq_nomasks_no_ssim": _ablation("seq_nomasks", "plain L1 photometric error", ssim=False),
    "seq_masks_no_ssim": _ablation("seq_masks", "plain L1 photometric error", ssim=False),
    "stereo_no_smooth": _stereo("no disparity smoothness", weights={"smooth_disp_edge": 0.0}),
    "seq_nomasks_no_smooth": _ablation("seq_nomasks", "no disparity smoothness", weights={"smooth_disp_edge": 0.0}),
    "seq_nomasks_scales1": _ablation("seq_nomasks", "photometric term at the input scale only", num_scales=1),
    "seq_nomasks_scales2": _ablation("seq_nomasks", "photometric terms at 2 scales", num_scales=2),
    "seq_nomasks_one_source": _ablation("seq_nomasks", "frame t+1 as the only source", min_reprojection=False),
    "seq_nomasks_no_automask": _ablation("seq_nomasks", "auto-masking off", auto_mask=False),
    "seq_nomasks_no_normdisp": _ablation("seq_nomasks", "disparity not normalised", normalize_disparity=False),
    "stereo_no_flip": _stereo("plain prediction (no flip average at test time)", test_flip_average=False),
    "seq_nomasks_no_lr_decay": _ablation("seq_nomasks", "constant learning rate", lr_decay_at=0.0),
}


def mask_stats(masks: list[np.ndarray | None], movings: list[np.ndarray | None]) -> dict[str, float]:
    """What the predicted motion masks cover (empty for a method without masks).

    masks: per image (K, H, W) in [0, 1] or None; movings: per image (H, W) bool or None.
    Averaged over the images with masks: ``mask_any_frac`` (share of pixels where some mask is
    above 0.5: collapsed masks make a masks-vs-no-masks difference meaningless), ``mask_mean``
    (mean mask value) and ``mask_spatial_sd`` (each mask's standard deviation over the image,
    averaged over the K masks): masks below 0.5 everywhere may still be on, and spread evenly
    they act as one more global motion rather than as a segmentation. Over the images that
    also mark moving pixels: ``mask_on_moving`` / ``mask_on_static``, the share of the moving /
    the other pixels where some mask is above 0.5 (NaN without such images).
    """
    with_masks = [(m, mv) for m, mv in zip(masks, movings) if m is not None]
    if not with_masks:
        return {}
    on = [((m > 0.5).any(axis=0), mv) for m, mv in with_masks if mv is not None and mv.any()]
    return {"mask_any_frac": float(np.mean([(m > 0.5).any(axis=0).mean() for m, _ in with_masks])),
            "mask_mean": float(np.mean([m.mean() for m, _ in with_masks])),
            "mask_spatial_sd": float(np.mean([m.reshape(m.shape[0], -1).std(axis=1).mean() for m, _ in with_masks])),
            "mask_on_moving": float(np.mean([a[mv].mean() for a, mv in on])) if on else math.nan,
            "mask_on_static": float(np.mean([a[~mv].mean() for a, mv in on])) if on else math.nan}


def _moving_truth(root: Path, seq_name: str, frame_names: list[str]) -> list[np.ndarray | None]:
    """Per frame, from sfmbench_gt: the moving-object pixels (H, W) bool (the generator's
    ``instance_mask`` > 0: :func:`sfmbench.data.synth.gt.instance_mask`), None without a file."""
    from sfmbench.runner.scoring import SYNTH_GT_FOLDER

    out = []
    for name in frame_names:
        path = root / SYNTH_GT_FOLDER / seq_name / f"{name}.npz"
        if not path.is_file():
            out.append(None)
            continue
        with np.load(path) as z:
            out.append(z["instance_mask"] > 0)
    return out


def _valid(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels scored (ground truth within the caps, a positive finite prediction)."""
    return np.isfinite(gt) & (gt > MIN_DEPTH_M) & (gt < MAX_DEPTH_M) & np.isfinite(pred) & (pred > 0)


def _log_residual(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W) log pred - log gt minus its mean over ``valid`` (non-empty); 0 elsewhere."""
    r = np.zeros(gt.shape)
    r[valid] = np.log(pred[valid]) - np.log(gt[valid])
    r[valid] -= r[valid].mean()
    return r


def score(preds: list[np.ndarray], gts: list[np.ndarray], movings: list[np.ndarray | None]) -> dict[str, float]:
    """Per-image si-log and moving-pixel residual RMS, averaged (see module docstring)."""
    from sfmbench.metrics.depth import si_log_rmse

    si, si_static, mov, bias, n_mov = [], [], [], [], 0
    for pred, gt, moving in zip(preds, gts, movings):
        if pred.shape != gt.shape:
            raise ValueError(f"prediction {pred.shape} vs ground truth {gt.shape}")
        valid = _valid(pred, gt)
        if not valid.any():
            continue
        si.append(si_log_rmse(gt[valid], pred[valid]))
        static = valid & ~moving if moving is not None else valid
        if static.any():
            si_static.append(si_log_rmse(gt[static], pred[static]))
        if moving is not None and (moving & valid).any():
            resid = _log_residual(pred, gt, valid)[moving & valid]
            mov.append(float(np.sqrt(np.mean(resid ** 2))))
            bias.append(float(resid.mean()))
            n_mov += int((moving & valid).sum())
    return {"si_log": float(np.mean(si)), "si_log_static": float(np.mean(si_static)) if si_static else math.nan,
            "si_log_moving": float(np.mean(mov)) if mov else math.nan,
            "moving_log_bias": float(np.mean(bias)) if bias else math.nan, "n_images": len(si), "n_moving_pixels": n_mov}


#: edges (metres) of the true-depth bins of :func:`static_depth_bins`
DEPTH_BINS_M = (0.0, 3.0, 5.0, 10.0, 20.0, 40.0, MAX_DEPTH_M)


def static_depth_bins(preds: list[np.ndarray], gts: list[np.ndarray], movings: list[np.ndarray | None],
                      edges: tuple[float, ...] = DEPTH_BINS_M) -> dict:
    """Where the static scene's error sits, by true depth.

    preds, gts: per image (H, W) depth in metres; movings: per image (H, W) bool or None. Per
    image the log residual r = log pred - log gt over its static valid pixels (as for
    ``si_log_static``), minus its mean over them; then pooled over all images' pixels:

    * ``bins``: per true-depth bin [lo, hi) of ``edges``: ``frac`` (share of the pooled
      pixels), ``bias`` (mean r: < 0 predicted too near relative to the scene), ``rms``
      and ``share`` (of the pooled sum of r^2, so the shares add up to 1);
    * ``log_slope``: least-squares slope of the centred log prediction on the centred log truth
      (sum x y / sum x^2, x and y centred per image): 1 for a depth map right up to scale,
      below 1 when the predicted depth range is compressed (near too far, far too near).
    """
    if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])):
        raise ValueError(f"edges must be increasing with at least two entries, got {edges}")
    res, depths, xs = [], [], []
    for pred, gt, moving in zip(preds, gts, movings):
        if pred.shape != gt.shape:
            raise ValueError(f"prediction {pred.shape} vs ground truth {gt.shape}")
        ok = _valid(pred, gt)
        if moving is not None:
            ok &= ~moving
        if not ok.any():
            continue
        lp, lg = np.log(pred[ok]), np.log(gt[ok])
        r = lp - lg
        res.append(r - r.mean())
        depths.append(gt[ok])
        xs.append(lg - lg.mean())
    if not res:
        return {"bins": [], "log_slope": math.nan}
    r, d, x = np.concatenate(res), np.concatenate(depths), np.concatenate(xs)
    total = float((r ** 2).sum())
    bins = []
    for lo, hi in zip(edges, edges[1:]):
        sel = (d >= lo) & (d < hi)
        n = int(sel.sum())
        bins.append({"lo_m": lo, "hi_m": hi, "frac": n / len(r),
                     "bias": float(r[sel].mean()) if n else math.nan,
                     "rms": float(np.sqrt((r[sel] ** 2).mean())) if n else math.nan,
                     "share": float((r[sel] ** 2).sum() / total) if n and total > 0 else math.nan})
    y = x + r  # centred log prediction
    xx = float((x ** 2).sum())
    return {"bins": bins, "log_slope": float((x * y).sum() / xx) if xx > 0 else math.nan}


def _test_pairs(test):
    """(sequence index, frame index i, ground-truth cam1_from_cam0 of (i, i+1)) for every
    consecutive test pair whose frames have poses."""
    from sfmbench.models.sfmnet.data import consecutive_pairs, relative_pose

    for k, seq in enumerate(test):
        for i, j in consecutive_pairs(seq):
            motion = relative_pose(seq.frames[i], seq.frames[j])
            if motion is not None:
                yield k, i, motion


def pose_floors(test) -> dict[str, float]:
    """The camera-motion errors of guessing without images: the identity rotation, and a
    constant straight-ahead heading (translation along -z, the street prior's direction); with
    the ground truth's mean vertical unit translation (``gt_t_dir_y``)."""
    from sfmbench.metrics.pose import rotation_angle_deg, translation_direction_error_deg

    gt = np.array([m for _, _, m in _test_pairs(test)])
    if not len(gt):
        return {}
    ahead = np.tile([0.0, 0.0, -1.0], (len(gt), 1))
    return {"identity_rot_err_deg": float(rotation_angle_deg(gt[:, :3, :3]).mean()),
            "straight_ahead_t_dir_err_deg": float(np.nanmean(translation_direction_error_deg(gt[:, :3, 3], ahead))),
            "gt_t_dir_y": float(_unit(gt[:, :3, 3])[:, 1].mean())}


def _unit(t: np.ndarray) -> np.ndarray:
    """(N, 3) translations -> unit vectors (a zero translation stays zero)."""
    return t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)


def motion_errors(gt: np.ndarray, est: np.ndarray) -> dict[str, float]:
    """rot_err_deg, t_dir_err_deg, t_dir_y and t_dir_y_rmse (see the module docstring) of
    (N, 4, 4) estimated against ground-truth cam1_from_cam0; the heading error is NaN when every
    estimated translation is zero."""
    from sfmbench.metrics.pose import rotation_angle_deg, translation_direction_error_deg

    rot = rotation_angle_deg(np.linalg.inv(gt)[:, :3, :3] @ est[:, :3, :3])
    t_dir = translation_direction_error_deg(gt, est)  # NaN per pair with a zero translation
    unit, unit_gt = _unit(est[:, :3, 3]), _unit(gt[:, :3, 3])
    return {"rot_err_deg": float(rot.mean()),
            "t_dir_err_deg": float(np.nanmean(t_dir)) if np.isfinite(t_dir).any() else math.nan,
            "t_dir_y": float(unit[:, 1].mean()),
            "t_dir_y_rmse": float(np.sqrt(((unit[:, 1] - unit_gt[:, 1]) ** 2).mean()))}


def pose_diagnosis(test, per_seq_preds) -> dict[str, float]:
    """Camera-motion errors of the consecutive test pairs (:func:`motion_errors`); empty when
    the method predicts no camera motion or the frames have no ground-truth poses."""
    found = [(m, per_seq_preds[k][i].cam1_from_cam0) for k, i, m in _test_pairs(test)
             if per_seq_preds[k][i].cam1_from_cam0 is not None]
    if not found:
        return {}
    gt, est = np.stack([g for g, _ in found]), np.stack([e for _, e in found])
    return {**motion_errors(gt, est), "n_pairs": len(gt)}


def seed_summary(rows: list[dict], layout: float) -> list[list]:
    """Per method (in first-seen order): number of seeds, mean and [min, max] of si_log and of
    the moving-pixel error, mean / layout, and whether the mean meets the target."""
    out = []
    for method in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == method]
        si = np.array([r["si_log"] for r in rs])
        mv = np.array([r["si_log_moving"] for r in rs])
        out.append([method, len(rs), f"{si.mean():.3f}", f"{si.min():.3f}-{si.max():.3f}", f"{si.mean() / layout:.2f}",
                    f"{mv.mean():.3f}", f"{mv.min():.3f}-{mv.max():.3f}",
                    "met" if si.mean() <= TARGET_RATIO * layout else "missed"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", default=None, help="kitti_raw root with splits/train.txt and test.txt")
    ap.add_argument("--work", default="runs/sfmnet_learning", help="work folder (checkpoints, built-in data)")
    ap.add_argument("--data-preset", default="default",
                    help="built-in scene preset written when --data-root is not given (more_train: the "
                         "default's test frames with 4 x the training drives)")
    ap.add_argument("--profile", default="default", choices=("smoke", "default", "paper"))
    ap.add_argument("--steps", type=int, default=None, help="override the profile's steps")
    ap.add_argument("--runs", default="stereo,seq_masks_stereo_loss,seq_nomasks_stereo_loss,seq_masks,seq_nomasks",
                    help=f"comma list of: {', '.join(RUNS)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", default=None,
                    help="comma list of training seeds (overrides --seed): every run once per seed, then the "
                         "mean and range per run, the target judged on the mean")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None, help="write the table as JSON here")
    args = ap.parse_args(argv)

    import torch

    from sfmbench.data import load_dataset
    from sfmbench.models.base import FitContext
    from sfmbench.registry import create_model

    torch.set_num_threads(args.threads)
    work = Path(args.work)
    if args.data_root is None:
        from sfmbench.data.synth import write_all

        folder = "data" if args.data_preset == "default" else f"data_{args.data_preset}"
        root = write_all(work / folder, preset=args.data_preset, seed=0, formats=["kitti_raw"])["kitti_raw"]
    elif args.data_preset != "default":
        raise SystemExit("--data-preset chooses the built-in scenes; it cannot apply to --data-root")
    else:
        root = Path(args.data_root)
    train_stereo = load_dataset("kitti_raw", root, split="train")
    train_seq = load_dataset("kitti_raw", root, split="train", with_next=True)
    test = load_dataset("kitti_raw", root, split="test")
    gts, movings = [], []
    for seq in test:
        frames = list(seq.frames)
        gts += [f.depth for f in frames]
        movings += _moving_truth(root, seq.name, [f.name for f in frames])
    print(f"data: {root} | train {sum(len(s) for s in train_stereo)} frames / {len(train_stereo)} drives, "
          f"test {len(gts)} frames, moving-object pixels marked in {sum(m is not None and m.any() for m in movings)} frames")

    seeds = [int(x) for x in args.seeds.split(",")] if args.seeds else [args.seed]
    rows = []

    def run_method(label, model_name, config, uses, train_set, seed=seeds[0]):
        ctx = FitContext(seed=seed, device="cpu", work_dir=str(work / "checkpoints"), profile=args.profile)
        model = create_model(model_name, **config)
        t0 = time.perf_counter()
        model.fit(train_set, ctx)
        fit_s = time.perf_counter() - t0
        per_seq = [model.predict(seq, ctx) for seq in test]
        outs = [p for preds in per_seq for p in preds]
        bins = static_depth_bins([p.depth for p in outs], gts, movings)
        row = {"method": label, "uses": uses, "seed": seed, **score([p.depth for p in outs], gts, movings),
               "static_log_slope": bins["log_slope"], "static_depth_bins": bins["bins"],
               **pose_diagnosis(test, per_seq), "fit_s": round(fit_s, 1)}
        row |= mask_stats([p.masks for p in outs], movings)
        rows.append(row)
        print(json.dumps(row), flush=True)

    run_method("const_depth", "const_depth", {}, "median training depth", train_stereo)
    run_method("layout_prior", "layout_prior", {}, "per-pixel mean log training depth", train_stereo)
    for name in [r.strip() for r in args.runs.split(",") if r.strip()]:
        if name not in RUNS:
            raise SystemExit(f"unknown run {name!r}; known: {', '.join(RUNS)}")
        model_name, config, uses = RUNS[name]
        for seed in seeds:
            cfg = dict(config, profile=args.profile, seed=seed)
            if args.steps is not None:
                cfg["steps"] = args.steps
            train_set = train_stereo if name.startswith("stereo") else train_seq
            run_method(f"sfmnet_{name}", model_name, cfg, uses, train_set, seed)

    layout = next(r["si_log"] for r in rows if r["method"] == "layout_prior")
    for r in rows:
        r["vs_layout"] = r["si_log"] / layout
    from tabulate import tabulate

    print(tabulate([[r["method"], r["uses"], r["seed"], f"{r['si_log']:.3f}", f"{r['vs_layout']:.2f}", f"{r['si_log_static']:.3f}", f"{r['si_log_moving']:.3f}",
                     f"{r['moving_log_bias']:+.3f}",
                     f"{r['mask_any_frac']:.3f} ({r['mask_mean']:.2f} +- {r['mask_spatial_sd']:.2f})" if "mask_any_frac" in r else "",
                     f"{r['mask_on_moving']:.3f} / {r['mask_on_static']:.3f}" if "mask_on_moving" in r else "",
                     f"{r['rot_err_deg']:.2f} / {r['t_dir_err_deg']:.2f} / {r['t_dir_y']:+.3f} / "
                     f"{r['t_dir_y_rmse']:.3f}" if "rot_err_deg" in r else "",
                     r["fit_s"]] for r in rows],
                   headers=["method", "uses beyond images", "seed", "si_log", "/ layout", "si_log static px", "si_log moving px",
                            "moving px bias", "masked px (mean +- sd)", "masked moving / static", "rot / t dir err deg / t_y / t_y rmse", "fit s"],
                   tablefmt="github"))
    print(f"target: si_log <= {TARGET_RATIO:.2f} x layout_prior = {TARGET_RATIO * layout:.3f}")
    print("\nstatic pixels by true depth (pooled, each image's mean log ratio removed): "
          "share of pixels, bias / rms of the log residual, share of the squared residual")
    print(tabulate([[r["method"], r["seed"], f"{r['static_log_slope']:.2f}"]
                    + [f"{b['frac']:.3f}: {b['bias']:+.2f} / {b['rms']:.2f} / {b['share']:.2f}" if b["frac"] else "-"
                       for b in r["static_depth_bins"]] for r in rows],
                   headers=["method", "seed", "log slope"]
                   + [f"{b['lo_m']:g}-{b['hi_m']:g} m" for b in rows[0]["static_depth_bins"]], tablefmt="github"))
    floors = pose_floors(test)
    if floors:
        print(f"camera-motion floors (no image used): identity rotation {floors['identity_rot_err_deg']:.2f} deg, "
              f"straight-ahead heading {floors['straight_ahead_t_dir_err_deg']:.2f} deg; "
              f"true mean vertical unit translation t_y {floors['gt_t_dir_y']:+.3f}")
    if len(seeds) > 1:
        print(f"\nover seeds {seeds}:")
        print(tabulate(seed_summary(rows, layout), headers=["method", "seeds", "si_log mean", "si_log range", "/ layout",
                                                             "moving px mean", "moving px range", "target (mean)"],
                       tablefmt="github"))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
