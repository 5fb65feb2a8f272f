"""Does the upright-faces prior hold on the built-in streets, and what would it fix? An offline probe.

For each test frame of the built-in KITTI-format data (or a --data-root with sfmbench_gt and
poses), at the networks' resolution, with the ground line held at the drive's horizon (the
median over its pairs of :func:`sfmbench.models.sfmnet.ground.horizon_row` of the true camera
motion) and its slope fitted (:func:`~sfmbench.models.sfmnet.ground.ground_line_through`):

* the ``upright_faces`` term's value (:func:`sfmbench.models.sfmnet.upright.upright_faces`,
  the mean |step| of log disparity over its pixel pairs) and the share of pixels it counts as
  lifted, for the checkpoint's depth (flip-averaged as in predict) and for the true depth
  (resized by nearest neighbour, invalid pixels at 80 m);
* both depth maps scored (benchmarks/sfmnet_learning.py's SI log RMSE over the whole image, the
  static and the moving pixels, the moving pixels' log bias) as they are and *carried up*: in
  each column, from the bottom row upward, each pixel of a qualifying pair takes the log
  disparity of the pixel under it (already carried), the fixed point the term pulls towards;
* the ``ground_straight`` term (:func:`sfmbench.models.sfmnet.ground.ground_straightness`) of
  each map against its held line, and where the free line (:func:`~sfmbench.models.sfmnet.ground.ground_line`)
  crosses zero relative to the held horizon (median over the frames): how far the road bends;
* the true moving objects' pixels more than ``UPRIGHT_MIN_ROWS`` below the horizon, split by
  their lift over the ground of their row in each map (behind the ground, like it, lifted):
  whether the network stands the vehicles up at all;
* the checkpoint's depth with its log range stretched by k about each image's mean log depth
  (log d' = m + k (log d - m)), for k from 0.9 to 1.5: how much of the gap the compressed depth
  range alone explains (the learned slope of log prediction on log truth is about 0.75).

    python benchmarks/sfmnet_upright_probe.py --data-root runs/sfmnet_learning/data/kitti_raw \\
        --checkpoint runs/sfmnet_learning/checkpoints/sfmnet_seq_nomasks_<hash>/checkpoint.pt
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sfmnet_learning import MAX_DEPTH_M, _moving_instances, score  # noqa: E402

STRETCHES = (0.9, 1.0, 1.1, 1.2, 1.33, 1.5)


def carried_up(disp, line, horizon, min_lift: float, max_step: float):
    """(1, 1, H, W) disparity with every qualifying pixel pair of ``upright_faces`` carried up
    from the bottom (module docstring), and the share of pixels changed."""
    import torch

    from sfmbench.models.sfmnet.upright import lifted_pixels

    lifted = lifted_pixels(disp, line, horizon, min_lift)[0]
    logd0 = torch.log(disp[0, 0])
    logd = logd0.clone()
    changed = torch.zeros_like(lifted)
    for v in range(disp.shape[2] - 2, -1, -1):
        ok = lifted[v] & lifted[v + 1] & ((logd0[v] - logd0[v + 1]).abs() < max_step)
        logd[v, ok] = logd[v + 1, ok]
        changed[v] = ok
    return torch.exp(logd)[None, None], float(changed.double().mean())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", required=True, help="kitti_raw root with splits/test.txt and sfmbench_gt")
    ap.add_argument("--checkpoint", required=True, help="an SfM-Net checkpoint.pt")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)

    import cv2
    import torch

    from sfmbench.data import load_dataset
    from sfmbench.models.sfmnet.data import normalized_intrinsics, resize_image
    from sfmbench.models.sfmnet.ground import (
        GROUND_QUANTILE,
        ground_by_row,
        ground_line,
        ground_line_through,
        ground_rows,
        ground_straightness,
        horizon_row,
    )
    from sfmbench.models.sfmnet.train import load_model
    from sfmbench.models.sfmnet.upright import UPRIGHT_MIN_ROWS, lifted_pixels, upright_faces

    torch.set_num_threads(args.threads)
    root = Path(args.data_root)
    model, cfg, _ = load_model(args.checkpoint)
    h, w = cfg.height, cfg.width
    maps = {"checkpoint": [], "true depth": []}  # per frame: (1, 1, h, w) float64 disparity, line, horizon
    gts, movings = [], []
    for seq in load_dataset("kitti_raw", root, split="test"):
        if any(f.world_from_cam is None for f in seq.frames):
            raise SystemExit(f"{seq.name}: the probe holds the ground line at the true camera motion's horizon, "
                             f"but some frames of this test drive under {root} have no pose (oxts)")
        intr_n = torch.from_numpy(normalized_intrinsics(seq.intrinsics, w, h)).double()[None]
        rows = [float(horizon_row(torch.from_numpy(np.linalg.inv(f1.world_from_cam) @ f0.world_from_cam)[None],
                                  intr_n, h)[0]) for f0, f1 in zip(seq.frames[:-1], seq.frames[1:])]
        horizon = torch.tensor([float(np.nanmedian(rows))], dtype=torch.float64)
        for f in seq.frames:
            x = torch.from_numpy(resize_image(f.image, w, h)).permute(2, 0, 1)[None].float() / 255
            with torch.no_grad():
                pred = 1.0 / model.structure.test_depth(x).double()
            true = cv2.resize(np.nan_to_num(f.depth, nan=0.0).astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
            true = torch.from_numpy(1.0 / np.where(true > 0, np.minimum(true, MAX_DEPTH_M), MAX_DEPTH_M))[None, None]
            for name, disp in (("checkpoint", pred), ("true depth", true.double())):
                maps[name].append((disp, ground_line_through(disp, ground_rows(h), horizon, GROUND_QUANTILE), horizon))
            inst, _ = _moving_instances(root, seq.name, f.name)
            gts.append(f.depth)
            movings.append(None if inst is None else inst > 0)

    def full_res(disp, gt):
        return cv2.resize((1.0 / disp[0, 0]).numpy().astype(np.float32), (gt.shape[1], gt.shape[0]),
                          interpolation=cv2.INTER_LINEAR)

    def line_of(s):
        return (f"SI log {s['si_log']:.3f}  static {s['si_log_static']:.3f}  moving {s['si_log_moving']:.3f}  "
                f"moving bias {s['moving_log_bias']:+.3f}")

    lift, step = cfg.upright_min_lift, cfg.upright_max_step
    print(f"{len(gts)} test frames at {w}x{h}; upright_min_lift {lift}, upright_max_step {step}; ground line held "
          "at each drive's true-motion horizon")
    for name, frames in maps.items():
        term = np.mean([float(upright_faces(d, ln, hz, lift, step)) for d, ln, hz in frames])
        lifted = np.mean([float(lifted_pixels(d, ln, hz, lift).double().mean()) for d, ln, hz in frames])
        carried = [carried_up(d, ln, hz, lift, step) for d, ln, hz in frames]
        print(f"{name}: upright_faces {term:.4f}, lifted {lifted:.2f} of the pixels, carried up {np.mean([c[1] for c in carried]):.2f}")
        print(f"  as it is: {line_of(score([full_res(d, g) for (d, _, _), g in zip(frames, gts)], gts, movings))}")
        print(f"  carried up: {line_of(score([full_res(c[0], g) for c, g in zip(carried, gts)], gts, movings))}")
    # how straight each map's road is: the ground_straight term against the held line, and where
    # the free line fitted to the same row quantiles crosses zero, relative to the held horizon
    for name, frames in maps.items():
        term = np.mean([float(ground_straightness(d, hz)) for d, _, hz in frames])
        free = [ground_line(d, ground_rows(h), GROUND_QUANTILE)[0] for d, _, _ in frames]
        offset = np.median([float(-b / a) - float(hz[0]) for (a, b), (_, _, hz) in zip(free, frames)])
        print(f"{name}: ground_straight {term:.3f}; the free line's zero {offset:+.1f} rows from the horizon (median)")
    # how the true moving objects stand in each map: their pixels at the networks' resolution
    # (nearest neighbour), more than UPRIGHT_MIN_ROWS below the horizon, split by lift =
    # log(disp / g(row)): behind the ground (< -0.1), like the ground (-0.1 .. 0.2), lifted (>= 0.2)
    moving_small = [None if m is None else cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
                    for m in movings]
    for name, frames in maps.items():
        lifts = []
        for (d, ln, hz), m in zip(frames, moving_small):
            if m is None:
                continue
            v, hzr, g = ground_by_row(ln, hz, h, d[:, 0])
            ok = (v > hzr + UPRIGHT_MIN_ROWS) & (g > 0)
            lift_map = torch.log(d[:, 0] / g.clamp_min(1e-30))[0]
            lifts.append(lift_map[ok[0] & torch.from_numpy(m)].numpy())
        lv = np.concatenate(lifts) if lifts else np.zeros(0)
        if lv.size:
            print(f"{name}: moving pixels below the horizon {lv.size}: behind the ground {np.mean(lv < -0.1):.2f}, "
                  f"like the ground {np.mean((lv >= -0.1) & (lv < lift)):.2f}, lifted {np.mean(lv >= lift):.2f}; "
                  f"median lift {np.median(lv):+.2f}")
    preds = [full_res(d, g) for (d, _, _), g in zip(maps["checkpoint"], gts)]
    print("checkpoint's log depth range stretched by k about each image's mean:")
    for k in STRETCHES:
        stretched = [np.exp(np.log(p).mean() + k * (np.log(p) - np.log(p).mean())) for p in preds]
        print(f"  k {k:.2f}: {line_of(score(stretched, gts, movings))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
