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
* each object motion's mean translation relative to the camera's: |t_k| / |t_c| (metres per metre).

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
    ap.add_argument("--checkpoint", required=True, help="a seq_masks SfM-Net checkpoint.pt")
    ap.add_argument("--drives", type=int, default=12)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--depth-scales", default=None,
                    help="comma-separated mask_competition_depth_scales in place of the checkpoint's (\"\" for none)")
    ap.add_argument("--margin", type=float, default=None, help="mask_competition_margin in place of the checkpoint's")
    ap.add_argument("--window", type=int, default=None, help="mask_competition_window in place of the checkpoint's")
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
            ratios[i] += (motion.obj_trans[:, i].flatten(1).norm(dim=1)
                          / motion.cam_trans.norm(dim=1).clamp_min(1e-6)).tolist()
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


if __name__ == "__main__":
    sys.exit(main())
