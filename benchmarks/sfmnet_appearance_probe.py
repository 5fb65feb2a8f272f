"""Can appearance find the moving objects that two frames flag? An offline probe of a checkpoint.

The pixels of :func:`sfmbench.models.sfmnet.losses.under_ground_static_pixels` (a static point
that explains frame t+1 better lies more than e times beyond the network's depth and under the
ground of its row) are 63 % moving objects, but only 28 % of them (benchmarks/sfmnet_sweep_probe.py
--under-ground). A vehicle looks like a vehicle in every frame, flagged or not, so a classifier
of appearance trained on those flags could find the rest, and then the contact prior
(:mod:`sfmbench.models.sfmnet.contact`), which fixes the moving objects given their regions,
would have regions without labels.

On the training pairs of the built-in KITTI-format data (or a --data-root with sfmbench_gt; the
first ``--drives`` training drives, in order, no augmentation) it takes the flags under the
checkpoint's own depth and camera motion as positives, and as negatives the valid pixels that
are not flagged and whose best static depth lies within e^0.25 of the network's (explained
where they are). A small fully convolutional net on frame t alone (3x3 convolutions dilated 1,
2, 4, 8; 16-32 channels; receptive field 31 pixels at the networks' resolution) learns them by
weighted binary cross-entropy (positives weighted ``--pos-weight``), Adam 1e-3, batches of 8,
``--steps`` steps, seeded. It prints, on the test frames against the true moving objects
(labels only score it): the share of the pixels above each threshold, their precision and the
recall. Then it sets each 8-connected region above the threshold (20 pixels or more) to its
contact depth in the checkpoint's test depth: the region's mean log disparity moved to the
ground line's at its lowest row (:func:`sfmbench.models.sfmnet.ground.ground_line` fitted to the
prediction; a test frame has no camera motion to hold its horizon), its shape kept, and scores
that with benchmarks/sfmnet_learning.py's ``score`` (as predicted first).

Measured on the preset's fully self-supervised ``seq_nomasks`` seed 0 (1500 steps, 0.262; 40
drives, 280 pairs, flags: precision 0.69, recall 0.25; 1000 steps, positive weight 2): on the
test frames (moving objects 9 % of the pixels) precision 0.38 / 0.53 / 0.66 and recall 0.80 /
0.54 / 0.23 at thresholds 0.3 / 0.5 / 0.7. Their regions set to the contact depth: SI log RMSE
0.270 / 0.263 / 0.263 (moving pixels 0.377 / 0.389 / 0.410 against 0.402, static 0.254 / 0.240 /
0.237 against 0.237). The true moving objects set so score 0.20 on the moving pixels
(benchmarks/sfmnet_contact_probe.py): appearance learned from these flags finds about half of
the objects mixed with as much static scene, and that gains nothing. A much stronger classifier
(``--arch unet``: a U-Net of 0.91 M parameters with a 75-pixel receptive field, which sees a
vehicle with its lane; 3000 steps, 1582 s on 2 threads) does worse on the test frames:
precision 0.25 / 0.26 / 0.27 and recall 0.45 / 0.42 / 0.38 at the three thresholds, its regions
at the contact depth 0.260 / 0.262 / 0.264 (moving 0.382 / 0.385 / 0.390). It learns the
flags' static share as readily as the vehicles.

    python benchmarks/sfmnet_appearance_probe.py --data-root runs/sfmnet_learning/data/kitti_raw \\
        --checkpoint runs/sfmnet_learning/checkpoints/sfmnet_seq_nomasks_<hash>/checkpoint.pt
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sfmnet_claims_probe import _share  # noqa: E402
from sfmnet_contact_probe import training_batches  # noqa: E402
from sfmnet_learning import _moving_instances, score  # noqa: E402

THRESHOLDS = (0.3, 0.5, 0.7)
#: negatives: unflagged valid pixels whose best static log depth factor lies within this of 0
EXPLAINED_LOG = 0.25


ARCHS = ("dilated", "unet")
#: the U-Net's channels per level (input resolution first); three stride-2 levels below the input
UNET_WIDTHS = (32, 64, 96, 128)


def classifier(arch: str = "dilated"):
    """The appearance net: (B, 3, H, W) images in [0, 1] (H, W divisible by 8 for "unet") ->
    (B, 1, H, W) logits. "dilated": 3x3 convolutions dilated 1, 2, 4, 8 (16-32 channels,
    receptive field 31 pixels); "unet": a U-Net with two 3x3 convolutions a level, batch norm,
    widths :data:`UNET_WIDTHS` and three stride-2 levels (receptive field 75 pixels, more than
    the 64 rows: a vehicle 10 m ahead, about 22 pixels wide, with its lane and the road)."""
    import torch
    import torch.nn as nn

    if arch not in ARCHS:
        raise ValueError(f"unknown classifier {arch!r}; expected one of {ARCHS}")
    if arch == "dilated":
        layers, width = [], 3
        for out, dilation in ((16, 1), (32, 2), (32, 4), (32, 8)):
            layers += [nn.Conv2d(width, out, 3, padding=dilation, dilation=dilation), nn.ReLU()]
            width = out
        return nn.Sequential(*layers, nn.Conv2d(width, 1, 1))

    def block(cin: int, cout: int, stride: int = 1):
        return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1), nn.BatchNorm2d(cout), nn.ReLU(),
                             nn.Conv2d(cout, cout, 3, 1, 1), nn.BatchNorm2d(cout), nn.ReLU())

    class UNet(nn.Module):
        def __init__(self):
            super().__init__()
            w = UNET_WIDTHS
            self.down = nn.ModuleList([block(3, w[0])] + [block(w[i], w[i + 1], 2) for i in range(len(w) - 1)])
            self.up = nn.ModuleList([block(w[i + 1] + w[i], w[i]) for i in reversed(range(len(w) - 1))])
            self.head = nn.Conv2d(w[0], 1, 1)

        def forward(self, x):
            skips = []
            for layer in self.down:
                x = layer(x)
                skips.append(x)
            for layer, skip in zip(self.up, reversed(skips[:-1])):
                x = layer(torch.cat([nn.functional.interpolate(x, size=skip.shape[-2:], mode="nearest"), skip], 1))
            return self.head(x)

    return UNet()


def flags_and_images(root: Path, model, cfg, drives: int):
    """Frames t (N, 3, H, W), positives, negatives and true moving pixels (N, H, W) bool."""
    import torch

    from sfmbench.models.sfmnet import losses as L

    images, pos, neg, moving = [], [], [], []
    for batch in training_batches(root, cfg, drives):
        with torch.no_grad():
            depths, motion = model(batch["image_t"], batch["image_t1"], batch["intr_n"], cfg.steps, False,
                                   batch["image_tm1"], None)[:2]
            depth = depths[0]
            camera = L.camera_only(motion, tuple(depth.shape[-2:]))
            args = (depth, batch["image_t"], batch["image_t1"], batch["intr_n"], cfg)
            sweep = L.static_depth_sweep(*args, camera)
            flagged = L.under_ground_static_pixels(*args, motion.cam1_from_cam0(cfg.pivot_mode), camera, sweep=sweep)
            best_log, _, at_depth = sweep
        valid = torch.isfinite(at_depth)
        images.append(batch["image_t"])
        pos.append(flagged & valid)
        neg.append(valid & ~flagged & (best_log.abs() <= EXPLAINED_LOG))
        moving.append(batch["masks_t"].amax(dim=1) > 0)
    return torch.cat(images), torch.cat(pos), torch.cat(neg), torch.cat(moving)


def train_classifier(images, pos, neg, steps: int, pos_weight: float, seed: int, arch: str = "dilated"):
    import torch
    import torch.nn.functional as F

    torch.manual_seed(seed)
    net = classifier(arch)
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        idx = torch.randint(0, len(images), (8,), generator=gen)
        logit = net(images[idx])[:, 0]
        weight = pos_weight * pos[idx].float() + neg[idx].float()
        loss = (F.binary_cross_entropy_with_logits(logit, pos[idx].float(), reduction="none") * weight).sum() \
            / weight.sum().clamp_min(1.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return net.eval()


def at_contact_depth(disp: np.ndarray, regions: np.ndarray, line: tuple[float, float]) -> np.ndarray:
    """(H, W) disparity with each region (labels > 0) scaled so that its mean log disparity is the
    ground line's (a v + b) at its lowest row; regions whose contact lies above the horizon stay."""
    out = disp.copy()
    a, b = line
    for k in range(1, int(regions.max()) + 1):
        inside = regions == k
        g = a * np.nonzero(inside)[0].max() + b
        if g > 0:
            out[inside] *= g / np.exp(np.log(out[inside]).mean())
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", required=True, help="kitti_raw root with splits/{train,test}.txt and sfmbench_gt")
    ap.add_argument("--checkpoint", required=True, help="a sequence variant's SfM-Net checkpoint.pt")
    ap.add_argument("--drives", type=int, default=40)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--pos-weight", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--arch", choices=ARCHS, default="dilated", help="the classifier (see classifier())")
    args = ap.parse_args(argv)

    import cv2
    import torch

    from sfmbench.data import load_dataset
    from sfmbench.models.sfmnet.contact import connected_regions
    from sfmbench.models.sfmnet.data import resize_image
    from sfmbench.models.sfmnet.ground import GROUND_QUANTILE, ground_line, ground_rows
    from sfmbench.models.sfmnet.train import load_model

    torch.set_num_threads(args.threads)
    root = Path(args.data_root)
    model, cfg, _ = load_model(args.checkpoint)
    if cfg.variant.value == "stereo":
        raise SystemExit(f"{args.checkpoint}: a stereo checkpoint has no camera motion; give a sequence variant's")
    images, pos, neg, moving = flags_and_images(root, model, cfg, args.drives)
    print(f"{len(images)} training pairs: flagged {_share(int(pos.sum()), pos.numel())} of the pixels (precision "
          f"{_share(int((pos & moving).sum()), int(pos.sum()))}, recall {_share(int((pos & moving).sum()), int(moving.sum()))}), "
          f"negatives {_share(int(neg.sum()), neg.numel())} ({_share(int((neg & moving).sum()), int(neg.sum()))} on moving objects)")
    t0 = time.time()
    net = train_classifier(images, pos, neg, args.steps, args.pos_weight, args.seed, args.arch)
    print(f"classifier ({args.arch}, {sum(p.numel() for p in net.parameters())} parameters): {args.steps} steps in "
          f"{time.time() - t0:.0f} s")

    frames = []  # (test disparity (H, W), classifier probability (H, W), true depth, moving (full res), moving (net res))
    for seq in load_dataset("kitti_raw", root, split="test"):
        for f in seq.frames:
            x = torch.from_numpy(resize_image(f.image, cfg.width, cfg.height)).permute(2, 0, 1)[None].float() / 255
            with torch.no_grad():
                disp = 1.0 / model.structure.test_depth(x)
                prob = torch.sigmoid(net(x))[0, 0]
            inst, _ = _moving_instances(root, seq.name, f.name)
            mov = None if inst is None else inst > 0
            small = None if mov is None else torch.from_numpy(
                cv2.resize(mov.astype(np.uint8), (cfg.width, cfg.height), interpolation=cv2.INTER_NEAREST) > 0)
            frames.append((disp, prob, f.depth, mov, small))
    n_mov = sum(int(s.sum()) for *_, s in frames if s is not None)
    n_pix = sum(p.numel() for _, p, *_ in frames)
    print(f"test frames: {len(frames)}, moving objects {_share(n_mov, n_pix)} of the pixels")

    def scored(label: str, threshold: float | None) -> None:
        preds, gts, movs = [], [], []
        for disp, prob, gt, mov, _ in frames:
            d = disp[0, 0].numpy().astype(np.float64)
            if threshold is not None:
                line = tuple(float(v) for v in ground_line(disp, ground_rows(cfg.height), GROUND_QUANTILE)[0])
                d = at_contact_depth(d, connected_regions((prob > threshold)[None])[0].numpy(), line)
            full_h, full_w = gt.shape
            preds.append(cv2.resize((1.0 / d).astype(np.float32), (full_w, full_h), interpolation=cv2.INTER_LINEAR))
            gts.append(gt)
            movs.append(mov)
        s = score(preds, gts, movs)
        print(f"{label:44s} si_log {s['si_log']:.3f}  static {s['si_log_static']:.3f}  moving {s['si_log_moving']:.3f}  "
              f"moving bias {s['moving_log_bias']:+.3f}")

    scored("as predicted", None)
    for th in THRESHOLDS:
        hit = sum(int(((p > th) & s).sum()) for _, p, _, _, s in frames if s is not None)
        above = sum(int((p > th).sum()) for _, p, *_ in frames)
        print(f"classifier above {th:g}: {_share(above, n_pix)} of the test pixels, precision {_share(hit, above)}, "
              f"recall {_share(hit, n_mov)}")
        scored(f"its regions (> {th:g}) at their contact depth", th)
    return 0


if __name__ == "__main__":
    sys.exit(main())
