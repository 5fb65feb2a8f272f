"""Would a ground-contact prior fix the moving objects' depth? An offline probe of a checkpoint.

For each test frame of the built-in KITTI-format data (or a --data-root with sfmbench_gt), the
checkpoint's depth (flip-averaged as in predict) is scored as it is and with each true moving
object set to its contact depth: 1 / g(v), g the ground's disparity line fitted to the
prediction's own lowest 40 % of rows (sfmbench.models.sfmnet.ground.ground_line, the line the
``contact_prior`` term uses) and v the object's lowest row (the 0.95 quantile of its rows, at
the networks' resolution). It prints the scores of benchmarks/sfmnet_learning.py (SI log RMSE
over the whole image, the static and the moving pixels, the moving pixels' log bias) for both,
and where the fitted ground line crosses the horizon (its zero row, mean over the frames) against
the same line fitted to the true depth (resized by nearest neighbour; invalid pixels as 1 km).

    python benchmarks/sfmnet_contact_probe.py --data-root runs/sfmnet_learning/data/kitti_raw \\
        --checkpoint runs/sfmnet_learning/checkpoints/sfmnet_seq_nomasks_<hash>/checkpoint.pt
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sfmnet_learning import _moving_instances, score  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", required=True, help="kitti_raw root with splits/test.txt and sfmbench_gt")
    ap.add_argument("--checkpoint", required=True, help="an SfM-Net checkpoint.pt")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)

    import cv2
    import torch

    from sfmbench.data import load_dataset
    from sfmbench.models.sfmnet.data import resize_image
    from sfmbench.models.sfmnet.ground import GROUND_QUANTILE, ground_line, ground_rows
    from sfmbench.models.sfmnet.train import load_model

    torch.set_num_threads(args.threads)
    root = Path(args.data_root)
    model, cfg, _ = load_model(args.checkpoint)
    preds, contact, gts, movings, horizons = [], [], [], [], []
    for seq in load_dataset("kitti_raw", root, split="test"):
        for f in seq.frames:
            x = torch.from_numpy(resize_image(f.image, cfg.width, cfg.height)).permute(2, 0, 1)[None].float() / 255
            with torch.no_grad():
                d = model.structure.test_depth(x)
                a, b = (float(v) for v in ground_line(1.0 / d, ground_rows(cfg.height), GROUND_QUANTILE)[0])
            full_h, full_w = f.depth.shape
            true = cv2.resize(np.nan_to_num(f.depth, nan=0.0).astype(np.float32), (cfg.width, cfg.height),
                              interpolation=cv2.INTER_NEAREST)
            true_disp = torch.from_numpy(np.where(true > 0, 1.0 / np.maximum(true, 1e-6), 1e-3))[None, None].double()
            ta, tb = (float(v) for v in ground_line(true_disp, ground_rows(cfg.height), GROUND_QUANTILE)[0])
            horizons.append((-b / a, -tb / ta))
            pred = cv2.resize(d[0, 0].numpy(), (full_w, full_h), interpolation=cv2.INTER_LINEAR)
            fixed = pred.copy()
            inst, _ = _moving_instances(root, seq.name, f.name)
            for k in [] if inst is None else [k for k in np.unique(inst) if k > 0]:
                obj = inst == k
                lowest = (np.quantile(np.nonzero(obj)[0], 0.95) + 0.5) * cfg.height / full_h - 0.5
                g = a * lowest + b
                if g > 0:  # a contact below the fitted horizon
                    fixed[obj] = 1.0 / g
            preds.append(pred)
            contact.append(fixed)
            gts.append(f.depth)
            movings.append(None if inst is None else inst > 0)
    for label, maps in (("as predicted", preds), ("moving objects at their contact depth", contact)):
        s = score(maps, gts, movings)
        print(f"{label:40s} si_log {s['si_log']:.3f}  static {s['si_log_static']:.3f}  moving {s['si_log_moving']:.3f}  "
              f"moving bias {s['moving_log_bias']:+.3f}")
    h = np.asarray(horizons)
    print(f"ground line's horizon row (0 = top of {cfg.height}): fitted to the prediction {h[:, 0].mean():.1f}, "
          f"to the true depth {h[:, 1].mean():.1f} (difference sd {np.std(h[:, 0] - h[:, 1]):.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
