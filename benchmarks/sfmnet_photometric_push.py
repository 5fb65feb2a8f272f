"""Which depth does the photometric loss prefer on moving objects? (a benchmark script, not a test)

Loads a trained SfM-Net checkpoint (a sequence variant) and, on the consecutive pairs of a
KITTI-format split with the project's ground truth (``sfmbench_gt``: depth, moving-object
instances), compares three per-pixel photometric errors of frame t against frame t+1 warped
back, each the training loss's own per-pixel error (:func:`~sfmbench.models.sfmnet.losses.
photometric_error`: the configuration's SSIM/L1 mix, at the input resolution, one source, no
auto-masking):

* ``pred`` - the warp with the network's depth and motion (camera, and the object motions
  with their masks for ``seq_masks``; the true camera motion for a checkpoint trained with
  it, ``camera_motion_gt``, and the true masks for one trained with them, ``object_masks_gt``);
* ``true`` - the same motion with the true depth in place of the predicted one, the true depth
  multiplied per image by the median of predicted over true depth (monocular depth is up to
  scale, and the motion was learned at the prediction's scale);
* ``ident`` - frame t+1 not warped at all (what auto-masking compares with, and what a pixel
  becomes under a mask with the zero object motion of ``object_motion_frame="camera"``).

For the moving-object pixels and the static ones apart (pixels with true depth where both
warps stay in view), it prints each error's mean, the share of pixels where one is below
another, and the mean of log(pred / true depth): where ``pred`` is below ``true`` the loss
holds (or pushes) the predicted depth away from the truth, which on vehicles that drive ahead
at about the camera's speed means "far away"; where ``ident`` is not below ``pred`` a mask
that holds pixels still lowers nothing. The static pixels are summarised again by true depth
(the learning benchmark's bins): where ``true`` is below ``pred`` in a bin, the loss under the
learned motion prefers the true depth there, so the prediction is short of what the loss asks
for rather than unseen by two frames; where the two are about equal while the log ratio is far
from 0, the loss is flat between them. Usage::

    python benchmarks/sfmnet_photometric_push.py CHECKPOINT --data-root DIR [--split train]
        [--max-drives N] [--threads 1]

``CHECKPOINT``: a ``checkpoint.pt``, or a folder searched for one (the learning benchmark's
``--work`` folder).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

import sfmnet_learning  # the sibling script (its folder is on sys.path when this one runs)

ERRORS = ("pred", "true", "ident")


def push_stats(errors: dict[str, np.ndarray], log_ratio: np.ndarray, moving: np.ndarray,
               counted: np.ndarray) -> dict[str, dict[str, float]]:
    """Summaries of per-pixel errors.

    errors: ``pred``, ``true``, ``ident`` -> (N,) photometric errors; log_ratio (N,) log(pred /
    true depth); moving, counted (N,) bool (counted: the pixels that take part). Returns per
    group (``moving``, ``static``: counted pixels that are / are not moving) the number of
    pixels ``n``, each error's mean ``err_<name>``, ``pred_below_true``, ``ident_below_pred``
    (identity strictly lower), ``ident_below_true`` (shares in [0, 1]) and ``log_ratio`` (mean);
    NaN for a group without pixels.
    """
    n = len(moving)
    for name, a in [*errors.items(), ("log_ratio", log_ratio), ("counted", counted)]:
        if a.shape != (n,):
            raise ValueError(f"{name}: expected shape ({n},) like `moving`, got {a.shape}")
    if set(errors) != set(ERRORS):
        raise ValueError(f"errors must hold exactly {ERRORS}, got {sorted(errors)}")
    out = {}
    for group, sel in (("moving", counted & moving), ("static", counted & ~moving)):
        k = int(sel.sum())
        nan = float("nan")
        p, t, i = (errors[e][sel] for e in ERRORS)
        out[group] = {"n": k, **{f"err_{e}": float(errors[e][sel].mean()) if k else nan for e in ERRORS},
                      "pred_below_true": float(np.mean(p < t)) if k else nan,
                      "ident_below_pred": float(np.mean(i < p)) if k else nan,
                      "ident_below_true": float(np.mean(i < t)) if k else nan,
                      "log_ratio": float(log_ratio[sel].mean()) if k else nan}
    return out


def _checkpoint(path: Path) -> Path:
    if path.is_file():
        return path
    found = sorted(path.rglob("checkpoint.pt"))
    if len(found) != 1:
        raise SystemExit(f"{path}: expected one checkpoint.pt under it, found {len(found)}")
    return found[0]


def collect(ckpt_path: Path, root: Path, split: str, max_drives: int | None) -> tuple[dict, np.ndarray, np.ndarray,
                                                                                       np.ndarray, np.ndarray, str]:
    """Per-pixel errors, log ratio, moving and counted flags, and true depth in metres (0 where
    none) over the split's pairs (see module)."""
    import torch
    import torch.nn.functional as F

    from sfmbench.data import load_dataset
    from sfmbench.models.sfmnet import losses as L
    from sfmbench.models.sfmnet.config import config_from_dict
    from sfmbench.models.sfmnet.data import SequencePairs, consecutive_pairs
    from sfmbench.models.sfmnet.networks import SfMNet
    from sfmbench.models.sfmnet.train import read_checkpoint

    ckpt = read_checkpoint(ckpt_path)
    cfg = config_from_dict(json.loads(ckpt["config_json"]))
    if cfg.variant.value == "stereo":
        raise SystemExit(f"{ckpt_path}: a stereo checkpoint has no motion network; give a sequence variant's")
    net = SfMNet(cfg)
    net.load_state_dict(ckpt["model"])
    net.eval()
    seqs = list(load_dataset("kitti_raw", root, split=split))[:max_drives]
    if cfg.object_masks_gt:  # trained on the true masks: its mask head is untrained, the true masks warp
        seqs = sfmnet_learning.with_moving_instances(seqs, root)
    acc: dict[str, list] = {k: [] for k in (*ERRORS, "log_ratio", "moving", "counted", "gt")}
    for seq in seqs:
        pairs = consecutive_pairs(seq)
        movings, _ = sfmnet_learning._moving_truth(root, seq.name, [f.name for f in seq.frames])
        ds = SequencePairs([seq], cfg.height, cfg.width, masks_k=cfg.k if cfg.object_masks_gt else 0)
        if len(ds) != len(pairs):
            raise SystemExit(f"{seq.name}: {len(ds)} training pairs for {len(pairs)} consecutive frame pairs")
        batch = torch.utils.data.default_collate([ds[n] for n in range(len(ds))])
        with torch.no_grad():
            depth = net.structure(batch["image_t"])[0]
            motion = net.motion(torch.cat([batch["image_t"], batch["image_t1"]], 1), batch["intr_n"], cfg.steps)
            if cfg.object_masks_gt:
                motion = dataclasses.replace(motion, masks=batch["masks_t"])
            gt = batch["depth_t"]
            has = gt > 0
            scale = torch.stack([torch.median(depth[b][has[b]] / gt[b][has[b]]) if has[b].any() else depth.new_tensor(1.0)
                                 for b in range(len(depth))]).view(-1, 1, 1, 1)
            true = torch.where(has, gt * scale, depth)
            err, valid = {}, has
            # a checkpoint trained with the true camera motion (camera_motion_gt) has an untrained
            # pose network: the true motion takes its place, as in its training
            camera = batch["cam1_from_cam0"] if cfg.camera_motion_gt else None
            for name, d in (("pred", depth), ("true", true)):
                geo = L.pair_geometry(d, batch["image_t1"], batch["intr_n"], cfg, motion, camera_cam1_from_cam0=camera)
                err[name] = L.photometric_error(batch["image_t"], geo.warped, cfg.ssim, cfg.ssim_alpha)
                valid = valid & (geo.valid > 0)
            err["ident"] = L.photometric_error(batch["image_t"], batch["image_t1"], cfg.ssim, cfg.ssim_alpha)
            log_ratio = torch.where(has, torch.log(depth / true), torch.zeros_like(depth))
        for b, (i, _) in enumerate(pairs):
            if movings[i] is None:
                continue
            mv = torch.from_numpy(movings[i].astype(np.float32))[None, None]
            mv = F.interpolate(mv, size=(cfg.height, cfg.width), mode="nearest")[0, 0] > 0.5
            for name in ERRORS:
                acc[name].append(err[name][b, 0].numpy().ravel())
            acc["log_ratio"].append(log_ratio[b, 0].numpy().ravel())
            acc["moving"].append(mv.numpy().ravel())
            acc["counted"].append(valid[b, 0].numpy().ravel())
            acc["gt"].append(gt[b, 0].numpy().ravel())
    if not acc["moving"]:
        raise SystemExit(f"{root}: no frame of split {split!r} has moving-object ground truth (sfmbench_gt)")
    cat = {k: np.concatenate(v) for k, v in acc.items()}
    return ({e: cat[e] for e in ERRORS}, cat["log_ratio"], cat["moving"], cat["counted"], cat["gt"],
            f"{cfg.variant.value}, {len(seqs)} drives, {len(acc['moving'])} pairs")


def push_by_depth(errors: dict[str, np.ndarray], log_ratio: np.ndarray, moving: np.ndarray, counted: np.ndarray,
                  gt: np.ndarray, edges: tuple[float, ...] = sfmnet_learning.DEPTH_BINS_M) -> list[dict[str, float]]:
    """The static pixels' :func:`push_stats` per bin of true depth.

    gt (N,) true depth in metres (0 where none: in no bin); edges: increasing bin edges in
    metres, a pixel in [lo, hi) as in the learning benchmark's :func:`static_depth_bins`.
    Returns one dict per bin: ``lo_m``, ``hi_m`` and the static group's summaries (``n`` 0 and
    NaNs for an empty bin).
    """
    if gt.shape != moving.shape:
        raise ValueError(f"gt: expected shape {moving.shape} like `moving`, got {gt.shape}")
    if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])):
        raise ValueError(f"edges must be at least two increasing depths, got {edges}")
    return [{"lo_m": lo, "hi_m": hi, **push_stats(errors, log_ratio, moving, counted & (gt > 0) & (gt >= lo) & (gt < hi))["static"]}
            for lo, hi in zip(edges, edges[1:])]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--data-root", type=Path, required=True,
                    help="kitti_raw root with splits/ and sfmbench_gt (the built-in data the checkpoint learned on)")
    ap.add_argument("--split", default="train")
    ap.add_argument("--max-drives", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    root = args.data_root
    errors, log_ratio, moving, counted, gt, what = collect(_checkpoint(args.checkpoint), root, args.split, args.max_drives)
    stats = push_stats(errors, log_ratio, moving, counted)
    print(f"{args.checkpoint} | {what} | split {args.split} of {root}")
    print("pixels  |      n | err pred | err true | err ident | pred<true | ident<pred | ident<true | log(pred/true)")
    for group, s in stats.items():
        print(f"{group:7s} | {s['n']:6d} | {s['err_pred']:8.4f} | {s['err_true']:8.4f} | {s['err_ident']:9.4f} | "
              f"{s['pred_below_true']:9.2f} | {s['ident_below_pred']:10.2f} | {s['ident_below_true']:10.2f} | "
              f"{s['log_ratio']:+.3f}")
    print("static pixels by true depth")
    print("depth m |      n | err pred | err true | err ident | pred<true | log(pred/true)")
    for b in push_by_depth(errors, log_ratio, moving, counted, gt):
        print(f"{b['lo_m']:g}-{b['hi_m']:g}".ljust(7) + f" | {b['n']:6d} | {b['err_pred']:8.4f} | {b['err_true']:8.4f} | "
              f"{b['err_ident']:9.4f} | {b['pred_below_true']:9.2f} | {b['log_ratio']:+.3f}")


if __name__ == "__main__":
    main()
