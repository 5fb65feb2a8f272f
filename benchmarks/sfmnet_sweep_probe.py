"""Does a depth sweep find the moving objects? An offline probe of a checkpoint, with no label in the rule.

benchmarks/sfmnet_epipolar_probe.py found, from the true flow, that two thirds of the moving
pixels of the built-in streets move along their epipolar lines: two frames see them as static
points at a median of 7 x their true depth. A trained network puts them much nearer than that
(1.3 x too far), because it learns their depth from the rest of the scene. So the gap between a
pixel's *best static depth* and the network's depth could flag the moving objects, where the
claims of competing motions (benchmarks/sfmnet_claims_probe.py) could not: those compared
warps at the network's depth, whose errors on the static scene are as large as what a motion
wins on a moving pixel.

For each training pair of the first 12 training drives of the built-in KITTI-format data (or a
--data-root with sfmbench_gt), in order and without augmentation, it warps frame t+1 to frame t
at the networks' resolution under the camera motion alone, with the checkpoint's depth (frame t)
multiplied by each factor s of a sweep (exp of -1.5 .. 3 in steps of 0.25, and 1e4 for the
point at infinity), and takes per pixel the factor s* of the lowest photometric error (the
loss's own: :func:`sfmbench.models.sfmnet.losses.static_depth_sweep`). A pixel is
*flagged* where log s* > T (its best static explanation is more than e^T times farther than
the network says) and that error is below (1 - margin) times the error at s = 1. Against the
true moving objects it prints, for each T and margin, the flagged share of the valid pixels,
the flagged pixels' share on moving objects (precision) and the moving pixels' share flagged
(recall); and the median log s* on moving and on static pixels.

The rule uses no label: the camera motion is the checkpoint's own (``--true-camera``: the
true motion, with the depth scaled to the true depth's median; ``--true-depth``: the true
depth and motion, the ceiling). The true masks only score it. It also prints which share of
the static pixels it flags (at log factor > 1, margin 0.2: the rule of
:func:`sfmbench.models.sfmnet.losses.farther_static_pixels`) lie 40 m or more away.

Measured on the preset's fully self-supervised ``seq_nomasks`` seed 0 (1500 steps, SI log RMSE
0.262 as in the README's table; 84 pairs, moving objects 14 % of the valid pixels): the best
static factor's median is +0.50 on the moving pixels (21 % at infinity) and 0.00 on the static
ones, but 11 % of the static pixels also prefer a depth more than e times farther. At log factor
> 1, margin 0.2, the rule flags 13 % of the pixels with precision 0.38 and recall 0.35 (0.33-0.40
and 0.29-0.46 over the nine rules): no purer than the pixels auto-masking drops (0.35 / 0.46,
benchmarks/sfmnet_contact_probe.py --regions), on which the contact prior ruined the static
scene. 28 % of its static flags lie at 40 m or more (12 % of the static pixels do), where the
network's depth is too near. With the true camera motion: 0.52 / 0.37 (0.40-0.58 / 0.31-0.48);
with the true depth too, the ceiling: 0.71 / 0.40 (0.59-0.73 / 0.34-0.51). So a farther static
look-alike is a cue to the moving objects, but with the network's own motion and depth 62 % of
what it flags is static.

With ``--under-ground`` it also scores :func:`sfmbench.models.sfmnet.losses.under_ground_static_pixels`
(the pixels flagged as above, log factor > 1, margin 0.2, whose best static depth moreover lies under
the ground of their row: behind the ground a static point there would occlude) at parallax floors
of 0, 0.5 and 1 px. Under the same checkpoint: 6 % of the pixels flagged, precision 0.63, recall 0.28
(floor 0); 0.62 / 0.25 and 0.61 / 0.21 with the floors. The ground is the network's own, held at the
focus of expansion of its camera motion. Most of those pixels auto-masking drops already: of the
moving pixels that auto-masking against frame t+1 keeps (51 %), it flags 14 %.

With ``--stride K`` the pairs are K frames apart (with the true camera motion over the gap: the
checkpoint's motion network knows consecutive frames only). A longer baseline does not sharpen
the cue; it blurs it, even with the true depth. Under the same checkpoint, under the ground
(floor 0), precision / recall: the true depth and motion 0.82 / 0.34 (K = 1) and 0.69 / 0.30
(K = 3); the checkpoint's depth with the true motion 0.67 / 0.30 and 0.51 / 0.30 (flagged: 7 %
and 10 % of the valid pixels). The recall stays where it was; what grows is the static share of
the flags. Which static pixels those are was not measured.

    python benchmarks/sfmnet_sweep_probe.py --data-root runs/sfmnet_learning/data/kitti_raw \\
        --checkpoint runs/sfmnet_learning/checkpoints/sfmnet_seq_nomasks_<hash>/checkpoint.pt \\
        [--under-ground] [--true-camera | --true-depth] [--stride K]
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sfmnet_claims_probe import _share  # noqa: E402
from sfmnet_contact_probe import training_batches  # noqa: E402

THRESHOLDS = (0.5, 1.0, 1.5)
MARGINS = (0.0, 0.1, 0.2)
#: ``--under-ground``: the parallax floors (pixels per unit of log depth) it scores
UNDER_GROUND_PARALLAX_PX = (0.0, 0.5, 1.0)
#: static flags are split by true depth (for the rule of losses.farther_static_pixels) from here on
FAR_M = 40.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", required=True, help="kitti_raw root with splits/train.txt and sfmbench_gt")
    ap.add_argument("--checkpoint", required=True, help="any sequence variant's SfM-Net checkpoint.pt")
    ap.add_argument("--drives", type=int, default=12)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--true-camera", action="store_true",
                    help="the true camera motion, the checkpoint's depth scaled to the true median")
    ap.add_argument("--true-depth", action="store_true", help="the true camera motion and the true depth")
    ap.add_argument("--under-ground", action="store_true",
                    help="also score losses.under_ground_static_pixels at several parallax floors")
    ap.add_argument("--stride", type=int, default=1,
                    help="pairs of frames this many apart (t, t+stride); above 1 only with --true-camera or "
                         "--true-depth: the motion network was trained on consecutive frames")
    args = ap.parse_args(argv)
    if args.stride < 1:
        ap.error(f"--stride must be >= 1, got {args.stride}")
    if args.stride > 1 and not (args.true_camera or args.true_depth):
        ap.error("--stride above 1 needs --true-camera or --true-depth: the checkpoint's motion network predicts "
                 "the motion of consecutive frames")

    import torch

    from sfmbench.models.sfmnet import losses as L
    from sfmbench.models.sfmnet.train import load_model

    infinity = math.log(L.DEPTH_SWEEP_INFINITY)
    report_rule = (L.FARTHER_STATIC_LOG, L.FARTHER_STATIC_MARGIN)  # the rule the contact regions use

    torch.set_num_threads(args.threads)
    model, cfg, _ = load_model(args.checkpoint)
    if cfg.variant.value == "stereo":
        raise SystemExit(f"{args.checkpoint}: a stereo checkpoint has no camera motion; give a sequence variant's")
    known = args.true_camera or args.true_depth
    n_valid = n_moving = n_pairs = 0
    flagged = {(t, m): [0, 0] for t in THRESHOLDS for m in MARGINS}  # (flagged, flagged on moving)
    best_log = {"moving": [], "static": []}
    static_far = [0, 0, 0]  # static pixels >= FAR_M true depth: all, flagged by the report rule; static flagged
    under = {px: [0, 0] for px in UNDER_GROUND_PARALLAX_PX} if args.under_ground else {}
    kept_moving = [0, 0]  # moving pixels auto-masking (against t+1) keeps; of them flagged at floor 0
    for batch in training_batches(Path(args.data_root), cfg, args.drives, stride=args.stride):
        gt = batch["depth_t"]
        has = (gt > 0) & torch.isfinite(gt)
        if known:
            keep = (batch["cam_valid"] > 0) & has.flatten(1).any(dim=1)
            if not bool(keep.any()):
                continue
            batch = {name: v[keep] for name, v in batch.items() if torch.is_tensor(v) and len(v) == len(keep)}
            gt, has = gt[keep], has[keep]
        n_pairs += len(batch["image_t"])
        with torch.no_grad():
            depths, motion = model(batch["image_t"], batch["image_t1"], batch["intr_n"], cfg.steps, False,
                                   batch["image_tm1"], None)[:2]
            depth = depths[0]
            if args.true_depth:
                depth = torch.where(has, gt, torch.full_like(gt, 1e3))
            elif known:
                ratio = torch.stack([(gt[b][has[b]] / depth[b][has[b]]).median() for b in range(len(gt))])
                depth = depth * ratio.view(-1, 1, 1, 1)
            camera = None if known else L.camera_only(motion, tuple(depth.shape[-2:]))
            lg, best, err1 = L.static_depth_sweep(depth, batch["image_t"], batch["image_t1"], batch["intr_n"], cfg,
                                                  camera, batch["cam1_from_cam0"] if known else None)
            cam4 = batch["cam1_from_cam0"] if known else motion.cam1_from_cam0(cfg.pivot_mode)
            flags = {px: L.under_ground_static_pixels(depth, batch["image_t"], batch["image_t1"], batch["intr_n"], cfg,
                                                      cam4, camera, min_parallax_px=px, sweep=(lg, best, err1))
                     for px in under}
        valid = torch.isfinite(err1) & torch.isfinite(best)
        if known:
            valid &= has[:, 0]
        moving = (batch["masks_t"].amax(dim=1) > 0) & valid
        static = valid & ~moving
        n_valid += int(valid.sum())
        n_moving += int(moving.sum())
        best_log["moving"].append(lg[moving])
        best_log["static"].append(lg[static])
        far = (gt[:, 0] >= FAR_M) & has[:, 0]
        for px, count in under.items():
            count[0] += int((flags[px] & valid).sum())
            count[1] += int((flags[px] & moving).sum())
        if under:
            ident = L.photometric_error(batch["image_t"], batch["image_t1"], cfg.ssim, cfg.ssim_alpha)[:, 0]
            kept = moving & (err1 < ident)
            kept_moving[0] += int(kept.sum())
            kept_moving[1] += int((kept & flags[0.0]).sum())
        for (t, m), count in flagged.items():
            f = valid & (lg > t) & (best < (1.0 - m) * err1)
            count[0] += int(f.sum())
            count[1] += int((f & moving).sum())
            if (t, m) == report_rule:
                static_far[0] += int((static & far).sum())
                static_far[1] += int((f & static & far).sum())
                static_far[2] += int((f & static).sum())
    source = ("the true depth and camera motion" if args.true_depth else
              "the true camera motion, the checkpoint's depth at the true median" if known else
              "the checkpoint's depth and camera motion")
    gap = "" if args.stride == 1 else f", frames {args.stride} apart"
    print(f"{n_pairs} training pairs of {args.drives} drives{gap}, {source}; {n_valid} valid pixels, "
          f"{n_moving} on moving objects ({_share(n_moving, n_valid)})")
    for name, parts in best_log.items():
        lg = torch.cat(parts) if parts else torch.zeros(0)
        if len(lg):
            at_inf = (lg >= infinity).double().mean().item()
            print(f"{name} pixels: best log factor median {lg.median().item():+.2f}, share > 1: "
                  f"{(lg > 1).double().mean().item():.2f}, at infinity {at_inf:.2f}")
    for (t, m), (f, fm) in flagged.items():
        print(f"log factor > {t:g}, margin {m:g}: flagged {_share(f, n_valid)} of the valid pixels, "
              f"precision {_share(fm, f)}, recall {_share(fm, n_moving)}")
    for px, (f, fm) in under.items():
        print(f"under the ground (losses.under_ground_static_pixels), parallax floor {px:g} px: flagged "
              f"{_share(f, n_valid)}, precision {_share(fm, f)}, recall {_share(fm, n_moving)}")
    if under:
        print(f"auto-masking against frame t+1 keeps {_share(kept_moving[0], n_moving)} of the moving pixels; "
              f"of those, floor 0 flags {_share(kept_moving[1], kept_moving[0])}")
    n_static = n_valid - n_moving
    print(f"static pixels at >= {FAR_M:g} m true depth: {_share(static_far[0], n_static)} of the static pixels, "
          f"{_share(static_far[1], static_far[2])} of those flagged at log factor > {report_rule[0]:g}, "
          f"margin {report_rule[1]:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
