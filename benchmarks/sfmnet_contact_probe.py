"""Would a ground-contact prior fix the moving objects' depth? An offline probe of a checkpoint.

For each test frame of the built-in KITTI-format data (or a --data-root with sfmbench_gt), the
checkpoint's depth (flip-averaged as in predict) is scored as it is and with each true moving
object set to its contact depth: 1 / g(v), g the ground's disparity line fitted to the
prediction's own lowest 40 % of rows (sfmbench.models.sfmnet.ground.ground_line, the line the
``contact_prior`` term uses) and v the object's lowest row (its largest row index, as the term
takes it, at the networks' resolution). It prints the scores of benchmarks/sfmnet_learning.py (SI log RMSE
over the whole image, the static and the moving pixels, the moving pixels' log bias) for both,
and where the fitted ground line crosses the horizon (its zero row, mean over the frames) against
the same line fitted to the true depth (resized by nearest neighbour; invalid pixels as 1 km).

With ``--regions`` it also scores the regions of ``contact_regions="unexplained"`` on the
training pairs of the first 12 training drives (in the checkpoint's hands, as the loss builds
them: components of 20 pixels or more of the input scale's pixels auto-masking drops after
min-reprojection, with a contact below the fitted horizon) against the true moving objects:
the share of their pixels on moving objects (precision) and of the moving pixels they cover
(recall), for every region and for those that pass ``contact_min_lift`` 0.1; and the same for
the regions of ``contact_regions="unexplained_far"`` (those pixels where a static point more
than e times farther also explains frame t+1 better).

With ``--horizons`` (sequence checkpoints) it also compares, on those training pairs, where the
ground line could cross the horizon: the focus of expansion of the predicted camera motion (the
``contact_horizon="camera_motion"`` line, :func:`sfmbench.models.sfmnet.ground.horizon_row`),
that of the true motion (a vehicle travels parallel to the ground, so this is the true horizon
up to the road's flatness), and the zero rows of the free line fitted to the prediction and to
the true depth: medians, and the median absolute difference of each from the true focus of
expansion.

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
    ap.add_argument("--regions", action="store_true", help="also score the unexplained regions on training pairs")
    ap.add_argument("--horizons", action="store_true", help="also compare horizon rows on training pairs")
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
                lowest = (np.nonzero(obj)[0].max() + 0.5) * cfg.height / full_h - 0.5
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
    if args.regions:
        region_precision(root, model, cfg)
    if args.horizons:
        horizon_rows(root, model, cfg)
    return 0


def horizon_rows(root: Path, model, cfg, drives: int = 12) -> None:
    """Print where the ground line could cross the horizon on training pairs (module docstring)."""
    import torch

    from sfmbench.models.sfmnet.ground import GROUND_QUANTILE, ground_line, ground_rows, horizon_row

    h = cfg.height
    rows = {"predicted motion's focus of expansion": [], "true motion's focus of expansion": [],
            "free line fitted to the prediction": [], "free line fitted to the true depth": []}
    for batch in training_batches(root, cfg, drives):
        with torch.no_grad():
            depths, motion = model(batch["image_t"], batch["image_t1"], batch["intr_n"], cfg.steps, False,
                                   batch["image_tm1"], None)[:2]
            gt = batch["depth_t"]
            true_disp = torch.where(gt > 0, 1.0 / gt.clamp_min(1e-6), torch.full_like(gt, 1e-3)).double()
            free_pred = ground_line(1.0 / depths[0], ground_rows(h), GROUND_QUANTILE).double()
            free_true = ground_line(true_disp, ground_rows(h), GROUND_QUANTILE)
            found = [horizon_row(motion.cam1_from_cam0(cfg.pivot_mode).double(), batch["intr_n"].double(), h),
                     horizon_row(batch["cam1_from_cam0"].double(), batch["intr_n"].double(), h),
                     -free_pred[:, 1] / free_pred[:, 0], -free_true[:, 1] / free_true[:, 0]]
        ok = batch["cam_valid"] > 0
        for values, row in zip(rows.values(), found):
            values.append(row[ok])
    r = {name: torch.cat(v) for name, v in rows.items()}
    truth = r["true motion's focus of expansion"]
    print(f"horizon rows on {len(truth)} training pairs of {drives} drives (0 = top of {h}): median; median |row - "
          "the true motion's focus of expansion|")
    for name, v in r.items():
        both = torch.isfinite(v) & torch.isfinite(truth)
        print(f"  {name:40s} {v[torch.isfinite(v)].median().item():6.2f}; {(v - truth)[both].abs().median().item():.2f}")


def region_precision(root: Path, model, cfg, drives: int = 12, lifts: tuple = (None, 0.1)) -> None:
    """Print the unexplained regions' precision and recall on the moving objects (module docstring)."""
    import torch

    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet import losses as L
    from sfmbench.models.sfmnet.contact import connected_regions, pixel_lift, unexplained_pixels
    from sfmbench.models.sfmnet.ground import GROUND_QUANTILE, ground_line, ground_rows

    hits = {}  # (region kind, min_lift) -> [region pixels, of them on moving objects]
    moving_total = n_pairs = 0
    for batch in training_batches(root, cfg, drives):
        n_pairs += len(batch["image_t"])
        with torch.no_grad():
            depths, motion, _, motion_prev = model(batch["image_t"], batch["image_t1"], batch["intr_n"], cfg.steps,
                                                   False, batch["image_tm1"], None)
            d, intr, img = depths[0], batch["intr_n"], batch["image_t"]
            geo = L.pair_geometry(d, batch["image_t1"], intr, cfg, motion)
            err, valid = L.photometric_error(img, geo.warped, cfg.ssim, cfg.ssim_alpha), geo.valid
            tm1 = G.invert_motion(motion_prev.cam1_from_cam0(cfg.pivot_mode))
            geo_p = L.pair_geometry(d, batch["image_tm1"], intr, cfg, known_cam1_from_cam0=tm1)
            ok = batch["prev_valid"].view(-1, 1, 1, 1)
            err, valid = L.min_reprojection_error([err, L.photometric_error(img, geo_p.warped, cfg.ssim, cfg.ssim_alpha)],
                                                  [valid, geo_p.valid * ok])
            ident = L.identity_error(img, batch["image_t1"], cfg, batch["image_tm1"], ok)
            unexplained = unexplained_pixels(err, ident, valid)
            regions = connected_regions(unexplained)
            farther = L.farther_static_pixels(d, img, batch["image_t1"], intr, cfg, L.camera_only(motion, d.shape[-2:]))
            regions_far = connected_regions(unexplained & farther)  # contact_regions="unexplained_far"
        moving = batch["masks_t"].amax(dim=1) > 0
        moving_total += int(moving.sum())
        line = ground_line(1.0 / d, ground_rows(cfg.height), GROUND_QUANTILE)  # the term's rules, per region
        lift_px = pixel_lift(1.0 / d, line)
        for b in range(regions.shape[0]):
            for kind, labels in (("unexplained", regions), ("unexplained_far", regions_far)):
                for label in labels[b].unique()[1:]:
                    one = labels[b] == label
                    lowest = int(torch.nonzero(one)[:, 0].max())
                    if float(line[b, 0] * lowest + line[b, 1]) <= 0:
                        continue  # a contact above the horizon: the term skips it
                    for lift in lifts if kind == "unexplained" else (None,):
                        if lift is None or float(lift_px[b][one].mean()) > lift:
                            count = hits.setdefault((kind, lift), [0, 0])
                            count[0] += int(one.sum())
                            count[1] += int((one & moving[b]).sum())
    for (kind, lift), (n, on_moving) in hits.items():
        print(f"{kind} regions (min_lift {lift}): {n} px, precision {on_moving / max(n, 1):.2f}, "
              f"recall {on_moving / max(moving_total, 1):.2f} ({n_pairs} training pairs)")


def training_batches(root: Path, cfg, drives: int = 12, batch_size: int = 8, with_flow: bool = False,
                     stride: int = 1):
    """Batches (collated, in order, no augmentation) of the training pairs of the first ``drives``
    training drives under ``root``, with frame t-1 and the true moving-object masks ``masks_t``
    (B, 3, H, W) at the configuration's resolution (and with ``with_flow`` the true ``flow``).
    ``stride``: pairs of frames that many apart, (t, t+stride) with t-stride as "frame t-1"
    (``make_dataset``'s ``stride``; the true ``cam1_from_cam0`` then spans the whole gap)."""
    from sfmbench.data import load_dataset
    from sfmbench.models.sfmnet.data import make_dataset
    from sfmbench.models.sfmnet.train import collate
    from sfmnet_learning import with_moving_instances

    train = with_moving_instances(load_dataset("kitti_raw", root, split="train", with_next=True), root,
                                  with_flow)[:drives]
    ds = make_dataset("seq_nomasks", train, cfg.height, cfg.width, with_prev=True, masks_k=3, stride=stride)
    for i0 in range(0, len(ds), batch_size):
        yield collate([ds[i] for i in range(i0, min(len(ds), i0 + batch_size))], "cpu")


if __name__ == "__main__":
    sys.exit(main())
