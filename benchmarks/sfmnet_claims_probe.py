"""Do seq_masks' competing object motions find the moving objects? An offline probe of a checkpoint.

For a ``mask_competition`` checkpoint (or any seq_masks one: its object motions compete here as
they would in training), on the training pairs of the first 12 training drives of the built-in
KITTI-format data (or a --data-root with sfmbench_gt), in order and without augmentation, it
warps frame t+1 to frame t at the networks' resolution under the camera motion alone and under
the camera motion after each object motion (:func:`sfmbench.models.sfmnet.losses.competing_warps`,
the checkpoint's own depth and motions, its margin and depth scales unless
``--margin`` / ``--depth-scales`` / ``--window`` replace them) and prints, against the true moving objects:

* the claims: the share of the valid pixels claimed by some object, the claimed pixels' share
  on moving objects (precision), the moving pixels' share claimed (recall), and the same for
  each object motion k;
* the predicted masks above 0.5 (some mask): precision and recall the same way;
* each object motion's mean translation relative to the camera's: |t_k| / |t_c| (metres per metre;
  per-pixel translations: the mean of |t_k(x)|).

With ``--oracle`` it asks instead whether the claim rule could find the objects if the motions
were right: the camera hypothesis is the true camera motion, with the checkpoint's depth
scaled to the true depth's median (or with ``--oracle-true-depth`` the true depth itself), the
depth-rescaled static warps of the rule as configured, and a single "object" hypothesis warps
every pixel by its true flow (which explains a moving pixel exactly and a static one as well
as the true depth would). Its claims' precision and recall on the moving objects show what the
rule lets through with that depth, against the ceiling of the true depth.

    python benchmarks/sfmnet_claims_probe.py --data-root runs/sfmnet_learning/data/kitti_raw \\
        --checkpoint runs/sfmnet_learning/checkpoints/sfmnet_seq_masks_<hash>/checkpoint.pt
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sfmnet_contact_probe import training_batches  # noqa: E402


def _share(part: int, whole: int) -> str:
    return f"{part / whole:.2f}" if whole else "-"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", required=True, help="kitti_raw root with splits/train.txt and sfmbench_gt")
    ap.add_argument("--checkpoint", required=True, help="a seq_masks SfM-Net checkpoint.pt (any variant's with --oracle)")
    ap.add_argument("--drives", type=int, default=12)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--depth-scales", default=None,
                    help="comma-separated mask_competition_depth_scales in place of the checkpoint's (\"\" for none)")
    ap.add_argument("--margin", type=float, default=None, help="mask_competition_margin in place of the checkpoint's")
    ap.add_argument("--window", type=int, default=None, help="mask_competition_window in place of the checkpoint's")
    ap.add_argument("--oracle", action="store_true", help="the true camera motion and the true flow compete instead")
    ap.add_argument("--oracle-true-depth", action="store_true", help="with --oracle: the true depth, not the checkpoint's")
    args = ap.parse_args(argv)

    from dataclasses import replace

    import torch

    from sfmbench.models.sfmnet import losses as L
    from sfmbench.models.sfmnet.train import load_model

    torch.set_num_threads(args.threads)
    model, cfg, _ = load_model(args.checkpoint)
    if args.depth_scales is not None:
        scales = tuple(float(x) for x in args.depth_scales.split(",") if x.strip())
        cfg = replace(cfg, mask_competition_depth_scales=scales)
    if args.margin is not None:
        cfg = replace(cfg, mask_competition_margin=args.margin)
    if args.window is not None:
        cfg = replace(cfg, mask_competition_window=args.window)
    print(f"margin {cfg.mask_competition_margin:g}, depth scales {cfg.mask_competition_depth_scales or 'none'}, "
          f"window {cfg.mask_competition_window}")
    if args.oracle or args.oracle_true_depth:  # any variant's depth will do
        return oracle(Path(args.data_root), model, cfg, args.drives, args.oracle_true_depth)
    if cfg.k < 1:
        raise SystemExit(f"{args.checkpoint}: variant {cfg.variant.value} has no object motions")
    k = cfg.k
    n_valid = n_moving = n_pairs = 0
    claimed, claimed_on_moving = [0] * k, [0] * k
    masked = masked_on_moving = 0
    ratios = [[] for _ in range(k)]
    for batch in training_batches(Path(args.data_root), cfg, args.drives):
        n_pairs += len(batch["image_t"])
        with torch.no_grad():
            depths, motion, _, _ = model(batch["image_t"], batch["image_t1"], batch["intr_n"], cfg.steps, False,
                                         batch["image_tm1"], None)
            _, valid, _, claims = L.competing_warps(depths[0], batch["image_t"], batch["image_t1"], batch["intr_n"],
                                                    cfg, motion)
        valid = valid[:, 0] > 0
        moving = (batch["masks_t"].amax(dim=1) > 0) & valid
        n_valid += int(valid.sum())
        n_moving += int(moving.sum())
        for i in range(k):
            c = (claims[:, i] > 0) & valid
            claimed[i] += int(c.sum())
            claimed_on_moving[i] += int((c & moving).sum())
            t_k = motion.obj_trans[:, i].norm(dim=1)  # (B,), or (B, H, W) for translations per pixel
            ratios[i] += (t_k.flatten(1).mean(dim=1) if t_k.dim() > 1 else t_k).div(
                motion.cam_trans.norm(dim=1).clamp_min(1e-6)).tolist()
        m = (motion.masks.amax(dim=1) > 0.5) & valid
        masked += int(m.sum())
        masked_on_moving += int((m & moving).sum())
    print(f"{n_pairs} training pairs of {args.drives} drives; {n_valid} valid pixels, {n_moving} on moving objects "
          f"({_share(n_moving, n_valid)})")
    c, cm = sum(claimed), sum(claimed_on_moving)
    print(f"claimed by some object: {_share(c, n_valid)} of the valid pixels; precision {_share(cm, c)}, "
          f"recall {_share(cm, n_moving)}")
    for i in range(k):
        mean_ratio = sum(ratios[i]) / max(len(ratios[i]), 1)
        print(f"  object {i + 1}: {_share(claimed[i], n_valid)} of the valid pixels, precision "
              f"{_share(claimed_on_moving[i], claimed[i])}, recall {_share(claimed_on_moving[i], n_moving)}; "
              f"|t_k| / |t_c| {mean_ratio:.2f}")
    print(f"some mask above 0.5: {_share(masked, n_valid)} of the valid pixels; precision "
          f"{_share(masked_on_moving, masked)}, recall {_share(masked_on_moving, n_moving)}")
    return 0


def oracle(root: Path, model, cfg, drives: int, true_depth: bool) -> int:
    """Print the claims of the true flow against the true camera motion (module docstring)."""
    import torch

    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet import losses as L

    n_valid = n_moving = claimed = claimed_on_moving = n_pairs = 0
    for batch in training_batches(root, cfg, drives, with_flow=True):
        gt = batch["depth_t"]
        has = (gt > 0) & torch.isfinite(gt)
        flow_ok = torch.isfinite(batch["flow"]).all(dim=1, keepdim=True)
        keep = (batch["cam_valid"] > 0) & has.flatten(1).any(dim=1)
        if not bool(keep.any()):
            continue
        batch = {name: v[keep] for name, v in batch.items() if torch.is_tensor(v) and len(v) == len(keep)}
        has, flow_ok, gt = has[keep], flow_ok[keep], gt[keep]
        n_pairs += len(gt)
        with torch.no_grad():
            if true_depth:
                depth = torch.where(has, gt, torch.full_like(gt, 1e3))
            else:
                pred = model(batch["image_t"], batch["image_t1"], batch["intr_n"], cfg.steps, False,
                             batch["image_tm1"], None)[0][0]
                ratio = torch.stack([(gt[b][has[b]] / pred[b][has[b]]).median() for b in range(len(gt))])
                depth = pred * ratio.view(-1, 1, 1, 1)
            img_t, img_t1, intr = batch["image_t"], batch["image_t1"], batch["intr_n"]
            (cam_err, *static_e), (cam_valid, *static_v) = L.rescaled_static_errors(
                depth, img_t, img_t1, intr, cfg, (1.0,) + tuple(cfg.mask_competition_depth_scales),
                known_cam1_from_cam0=batch["cam1_from_cam0"])
            grid = G.pixel_grid(*img_t.shape[-2:], dtype=img_t.dtype)[None]
            warped, inside = G.warp_backward(img_t1, grid + torch.nan_to_num(batch["flow"]))
            flow_err = L.photometric_error(img_t, warped, cfg.ssim, cfg.ssim_alpha)
            _, valid, claims = L.competition_assignment([cam_err, flow_err], [cam_valid, inside * flow_ok],
                                                        cfg.mask_competition_margin, static_e, static_v,
                                                        cfg.mask_competition_window)
        valid = (valid[:, 0] > 0) & has[:, 0]
        moving = (batch["masks_t"].amax(dim=1) > 0) & valid
        c = (claims[:, 0] > 0) & valid
        n_valid += int(valid.sum())
        n_moving += int(moving.sum())
        claimed += int(c.sum())
        claimed_on_moving += int((c & moving).sum())
    print(f"oracle ({'true depth' if true_depth else 'the checkpoint depth at the true median'}): {n_pairs} pairs, "
          f"moving {_share(n_moving, n_valid)} of the valid pixels; the true flow claims {_share(claimed, n_valid)}, "
          f"precision {_share(claimed_on_moving, claimed)}, recall {_share(claimed_on_moving, n_moving)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
