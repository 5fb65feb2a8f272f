"""Do SfM-Net's motion masks earn their keep? (a benchmark script, not a test)

Trains ``sfmnet_seq_masks`` (and ``sfmnet_seq_nomasks`` for the comparison) through the registry,
fully self-supervised (no motion prior), and measures what the masks are for:

* ``flow``: fit on the built-in KITTI-raw training split, flow on the built-in KITTI 2015 pairs
  as the ``kitti_flow`` suite scores it (``sfmbench.metrics.flow``): ``epe_fg`` / ``epe_bg`` /
  ``epe_all`` (px, mean of per-image means), ``fl_fg`` / ``fl_bg`` (%, counts pooled); and what the
  masks cover on those pairs (``mask_on_moving`` / ``mask_on_static``: share of the moving /
  other pixels where some mask is above 0.5; ``mask_mean``).
* ``moseg``: fit on the built-in MoSeg videos' images (the ``moseg_iou`` suite's scope), best-match
  IoU of the masks at 0.5 and their complements (``sfmbench.metrics.segmentation``), the mean over
  every (frame, object).

With ``--ladder`` one link gets the truth (:data:`LADDER`: the true masks, the true object
motions, or masks pretrained on the truth), and with ``--sources`` a fitted ``seq_masks`` model's
flow is recomposed with each factor taken from the truth (:func:`flow_error_sources`): which link
the moving objects' flow error comes from.

Usage::

    python benchmarks/sfmnet_masks.py [--runs seq_masks,seq_nomasks] [--seeds 0,1,2] [--steps N]
        [--tasks flow,moseg] [--ladder masks|motions|pretrain] [--sources] [--work DIR]
        [--threads 1] [--json OUT.json]

Runs (name -> registry model, config overrides) are listed in :data:`RUNS`; the targets of the
motion masks (issue 39): ``epe_fg`` of seq_masks at most 0.8 x seq_nomasks' with ``epe_bg`` at
most 5 % worse, MoSeg IoU at least 0.29 (the paper's). What was measured, and the attempts that
are no longer runs here (they run at the commit the record names): docs/sfmnet_learning.md,
*Motion masks on the moving objects' flow and on MoSeg*.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

_NO_PRIOR = {"translation_prior_m": [0.0, 0.0, 0.0]}

#: name -> (registry model, overrides of the CPU preset); every run is fully self-supervised
RUNS: dict[str, tuple[str, dict]] = {
    "seq_masks": ("sfmnet_seq_masks", dict(_NO_PRIOR)),
    "seq_nomasks": ("sfmnet_seq_nomasks", dict(_NO_PRIOR)),
}


# --- the diagnostic ladder: the truth given to one link ------------------------------------------
#
# (a) ``masks``: the true masks replace the predicted ones in training and at test time; do the
#     object motions learn, and does the moving objects' flow improve?
# (b) ``motions``: the true object motions (in camera t's frame, translations rescaled to the
#     network's depth scale by the median depth ratio) replace the predicted ones in training;
#     do the masks learn?
# (c) ``pretrain``: a binary cross-entropy of the masks on the truth is added for the first
#     PRETRAIN_STEPS steps, then training is self-supervised; does the segmentation fade?
#
# Channel k of the truth is the k-th largest moving object of the frame (at the training
# resolution). The hooks are patches of this process's sfmbench modules, not options of the method.

LADDER = ("masks", "motions", "pretrain")
PRETRAIN_STEPS = 200


def true_channels(inst: np.ndarray | None, k: int, height: int, width: int) -> tuple[np.ndarray, list[int]]:
    """(K, height, width) float32 masks of the K largest objects of ``inst`` (H, W) int (0 =
    background), resized by nearest neighbour, and their ids (0 for an empty channel)."""
    import cv2

    out = np.zeros((k, height, width), np.float32)
    if inst is None:
        return out, [0] * k
    small = cv2.resize(np.asarray(inst, np.int32), (width, height), interpolation=cv2.INTER_NEAREST)
    ids, counts = np.unique(small[small > 0], return_counts=True)
    order = [int(i) for i in ids[np.argsort(-counts, kind="stable")][:k]]
    for c, i in enumerate(order):
        out[c] = small == i
    return out, order + [0] * (k - len(order))


#: channels of the truth: the CPU preset's number of masks
TRUE_CHANNELS = 3


class _Truth:
    """What the hooks hand the networks: the current batch's truth, or a test sequence's queue."""

    def __init__(self):
        self.masks = None       # (B, K, h, w) tensor
        self.motions = None     # (B, K, 4, 4) tensor, metres
        self.queue = []         # test time: per pair, (K, h, w) masks
        self.step = 0           # training steps seen (the loss is called once a step)


def frame_truth(seq, i: int, k: int, h: int, w: int, gt_root: Path | None):
    """(masks (K, h, w), object motions (K, 4, 4) metres) of frame ``i`` of ``seq``, channel c the
    c-th largest moving object (:func:`true_channels`), its motion in camera i's frame from time
    i to i+1: ``inv(world_from_cam) world_from_body_next inv(world_from_body) world_from_cam``
    (identity for an empty channel). From the generator's sfmbench_gt file under ``gt_root``
    where it has one, else the frame's instance mask with identity motions."""
    eye = np.tile(np.eye(4, dtype=np.float32), (k, 1, 1))
    f = seq.frames[i]
    path = gt_root / seq.name / f"{f.name}.npz" if gt_root is not None else None
    if path is None or not path.is_file():
        return true_channels(f.instance_mask, k, h, w)[0], eye
    with np.load(path) as z:
        masks, ids = true_channels(z["instance_mask"], k, h, w)
        cam = z["world_from_cam"]
        motions = eye.copy()
        for c, body in enumerate(ids):
            if body:
                m = np.linalg.inv(cam) @ z["world_from_bodies_next"][body] @ np.linalg.inv(z["world_from_bodies"][body]) @ cam
                motions[c] = m.astype(np.float32)
    return masks, motions


def install_ladder(rung: str, gt_root: Path | None) -> _Truth:
    """Patch the SfM-Net modules of this process for ``rung`` (:data:`LADDER`)."""
    import copy

    import torch
    import torch.nn.functional as F

    from sfmbench.models.sfmnet import data as D
    from sfmbench.models.sfmnet import networks as N
    from sfmbench.models.sfmnet import train as T
    from sfmbench.models.sfmnet.data import consecutive_pairs

    truth = _Truth()
    seq_init, getitem, augment, collate = D.SequencePairs.__init__, D._PairDataset.__getitem__, T.augment_pair, T.collate
    motion_forward, losses = N.MotionNet.forward, T.sfmnet_losses

    def init(self, sequences, height, width, with_right=False, with_prev=False):
        seq_init(self, sequences, height, width, with_right, with_prev)
        n = 0
        for seq in sequences:
            for i, _ in consecutive_pairs(seq):
                m, mo = frame_truth(seq, i, TRUE_CHANNELS, height, width, gt_root)
                self.samples[n] |= {"true_masks": m, "true_motions": mo}
                n += 1

    def item(self, i):
        out = getitem(self, i)
        s = self.samples[i]
        if "true_masks" in s:
            out |= {"true_masks": torch.from_numpy(s["true_masks"]), "true_motions": torch.from_numpy(s["true_motions"])}
        return out

    def aug(sample, stereo, gen):
        out = augment(sample, stereo, gen)
        if "true_masks" in sample and not torch.equal(out["intr_n"], sample["intr_n"]):  # mirrored
            out["true_masks"] = torch.flip(sample["true_masks"], dims=[-1])
            out["true_motions"] = D._MIRROR_X @ sample["true_motions"] @ D._MIRROR_X
        return out

    def coll(samples, device):
        batch = collate(samples, device)
        truth.masks, truth.motions = batch.pop("true_masks", None), batch.pop("true_motions", None)
        return batch

    def forward(self, pair, intr_n, step=0):
        if rung == "masks" and (self.training or truth.queue):  # (an empty queue: a probe's own hook)
            given = truth.masks if self.training else torch.from_numpy(truth.queue.pop(0))[None]
            hook = self.mask_head.register_forward_hook(lambda mod, inp, out: (given * 2.0 - 1.0) * 20.0)
            try:
                return motion_forward(self, pair, intr_n, step)
            finally:
                hook.remove()
        return motion_forward(self, pair, intr_n, step)

    def loss(cfg, batch, depths, motion, *args, **kw):
        if rung == "motions" and motion is not None and truth.motions is not None:
            motion = _with_true_motions(motion, depths[0].detach(), batch["depth_t"])
        total, terms, full = losses(cfg, batch, depths, motion, *args, **kw)
        if rung == "pretrain" and truth.step < PRETRAIN_STEPS and motion is not None:
            bce = F.binary_cross_entropy(motion.masks.clamp(1e-6, 1 - 1e-6), truth.masks)
            total = total + bce
            terms = terms | {"mask_truth_bce": float(bce.detach())}
        truth.step += 1 if motion is not None and truth.masks is not None else 0
        return total, terms, full

    def _with_true_motions(out, pred_depth, gt_depth):
        # the translations in the network's depth scale: each pair's median ratio of predicted
        # to true depth (both (B, 1, h, w) at the training resolution)
        scale = [float(p[g > 0].median() / g[g > 0].median()) if (g > 0).any() else 1.0
                 for p, g in zip(pred_depth, gt_depth)]
        mot = truth.motions.clone()
        mot[..., :3, 3] *= torch.tensor(scale).view(-1, 1, 1)
        out = copy.copy(out)
        out.obj_rot, out.obj_trans = mot[..., :3, :3], mot[..., :3, 3]
        out.obj_pivot = torch.zeros_like(out.obj_trans)
        return out

    D.SequencePairs.__init__, D._PairDataset.__getitem__, T.augment_pair, T.collate = init, item, aug, coll
    N.MotionNet.forward, T.sfmnet_losses = forward, loss
    return truth


#: the factors of the composed flow that :func:`flow_error_sources` replaces by the truth, per row
SOURCES = {"predicted": (), "true masks": ("masks",), "true masks + object motions": ("masks", "objects"),
           "true depth": ("depth",), "true camera": ("camera",), "true depth + camera": ("depth", "camera"),
           "all true": ("masks", "objects", "depth", "camera")}


def flow_error_sources(model, test, gt_root: Path) -> dict[str, dict[str, float]]:
    """Where a fitted ``sfmnet_seq_masks`` model's flow error on the KITTI 2015 pairs ``test``
    comes from: per row of :data:`SOURCES`, ``epe_bg`` / ``epe_fg`` (px, mean of per-image means)
    of the flow it composes at its input resolution (upsampled as ``predict`` does) with those
    factors taken from the generator's truth under ``gt_root``. True depth and translations are
    put in the prediction's scale (the median ratio of predicted to true depth); masks as in
    :func:`frame_truth`, pixels without true depth keep the predicted one. "all true" checks the
    conventions: it must be near 0."""
    import copy

    import torch
    import torch.nn.functional as F

    from sfmbench.metrics import flow as mflow
    from sfmbench.models.sfmnet.data import normalized_intrinsics, resize_image
    from sfmbench.models.sfmnet.losses import pair_geometry

    net, cfg = model.model, model.net_config
    h, w = cfg.height, cfg.width
    tensor = lambda img: torch.from_numpy(resize_image(img, w, h)).permute(2, 0, 1).float().div(255).unsqueeze(0)  # noqa: E731
    epe: dict[tuple[str, str], list[float]] = {}
    for seq in test:
        f0, f1 = seq.frames[0], seq.frames[1]
        masks, motions = (torch.from_numpy(a)[None] for a in frame_truth(seq, 0, cfg.k, h, w, gt_root))
        with np.load(gt_root / seq.name / f"{f0.name}.npz") as z:
            true_depth = torch.from_numpy(np.asarray(z["depth"], np.float32))[None, None]
            true_cam = torch.from_numpy(np.asarray(z["cam_next_from_cam"], np.float32))
        intr = torch.from_numpy(normalized_intrinsics(seq.intrinsics, w, h)).unsqueeze(0)
        img_t, img_t1 = tensor(f0.image), tensor(f1.image)
        gt = np.asarray(f0.flow, np.float64)
        with torch.no_grad():
            depth = net.structure.test_depth(img_t)
            outs = {}
            for given in (False, True):
                hook = net.motion.mask_head.register_forward_hook(lambda mod, inp, out: (masks * 2.0 - 1.0) * 20.0) \
                    if given else None
                outs[given] = net.motion(torch.cat([img_t, img_t1], 1), intr, step=model._mask_step)
                if hook is not None:
                    hook.remove()
            small = F.interpolate(true_depth, size=(h, w), mode="nearest")
            ok = small > 0
            scale = float((depth[ok] / small[ok]).median())
            for row, swap in SOURCES.items():
                out = copy.copy(outs["masks" in swap])
                if "objects" in swap:
                    out.obj_rot, out.obj_trans = motions[..., :3, :3], motions[..., :3, 3] * scale
                    out.obj_pivot = torch.zeros_like(out.obj_trans)
                if "camera" in swap:
                    out.cam_rot, out.cam_trans = true_cam[None, :3, :3], true_cam[None, :3, 3] * scale
                    out.cam_pivot = torch.zeros(1, 3)
                d = torch.where(ok, small * scale, depth) if "depth" in swap else depth
                flow = F.interpolate(pair_geometry(d, img_t1, intr, cfg, out).flow, size=gt.shape[:2], mode="bilinear",
                                     align_corners=False)[0]
                flow[0] *= gt.shape[1] / w
                flow[1] *= gt.shape[0] / h
                res = mflow.flow_image_errors(flow.permute(1, 2, 0).numpy(), gt, np.isfinite(gt).all(-1), None,
                                              f0.instance_mask, name=f"{seq.name}/{f0.name}")
                for region in ("bg", "fg"):
                    if region in res and res[region].n_valid:
                        epe.setdefault((row, region), []).append(res[region].epe)
    return {row: {f"epe_{r}": float(np.mean(epe[(row, r)])) for r in ("bg", "fg") if (row, r) in epe} for row in SOURCES}


def flow_scores(preds, seqs) -> dict[str, float]:
    """EPE and Fl of the kitti_flow suite's regions all / bg / fg over the pairs of ``seqs``."""
    from sfmbench.metrics import flow as mflow

    epe: dict[str, list[float]] = {"all": [], "bg": [], "fg": []}
    bad = {r: 0 for r in epe}
    n = {r: 0 for r in epe}
    for seq, pr in zip(seqs, preds):
        for i in range(len(seq.frames) - 1):
            f = seq.frames[i]
            if f.flow is None or pr[i].flow is None:
                continue
            gt = np.asarray(f.flow, np.float64)
            res = mflow.flow_image_errors(pr[i].flow, gt, np.isfinite(gt).all(-1), None, f.instance_mask,
                                          name=f"{seq.name}/{f.name}")
            for r in epe:
                if r in res and res[r].n_valid:
                    epe[r].append(res[r].epe)
                    bad[r] += res[r].n_outliers
                    n[r] += res[r].n_valid
    out = {f"epe_{r}": float(np.mean(v)) for r, v in epe.items() if v}
    out |= {f"fl_{r}": 100.0 * bad[r] / n[r] for r in epe if n[r]}
    return out


def mask_cover(preds, seqs) -> dict[str, float]:
    """Share of moving / other pixels under some mask above 0.5, and the mean mask value."""
    on_mov, on_sta, mean = [], [], []
    for seq, pr in zip(seqs, preds):
        for i, p in enumerate(pr):
            if p.masks is None:
                continue
            mean.append(float(p.masks.mean()))
            inst = seq.frames[i].instance_mask
            if inst is None or not (inst > 0).any():
                continue
            any_on = (p.masks > 0.5).any(axis=0)
            on_mov.append(float(any_on[inst > 0].mean()))
            on_sta.append(float(any_on[inst == 0].mean()))
    if not mean:
        return {}
    return {"mask_mean": float(np.mean(mean)), "mask_on_moving": float(np.mean(on_mov)) if on_mov else float("nan"),
            "mask_on_static": float(np.mean(on_sta)) if on_sta else float("nan")}


def moseg_iou(preds, seqs) -> float:
    """Mean best-match IoU over every labelled (frame, object) of ``seqs``."""
    from sfmbench.metrics import segmentation as mseg

    ious = []
    for seq, pr in zip(seqs, preds):
        idx = [i for i in range(len(seq.frames)) if seq.frames[i].instance_mask is not None and pr[i].masks is not None]
        res = mseg.evaluate_sequence([seq.frames[i].instance_mask for i in idx], [pr[i].masks for i in idx],
                                     threshold=0.5)
        ious += [m.iou for m in res.matches]
    return float(np.mean(ious)) if ious else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", default="seq_masks,seq_nomasks", help=f"comma list of: {', '.join(RUNS)}")
    ap.add_argument("--tasks", default="flow,moseg")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--steps", type=int, default=None, help="override the default profile's steps")
    ap.add_argument("--work", default="runs/sfmnet_masks")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None, help="append one JSON line per (run, task, seed) here")
    ap.add_argument("--ladder", default=None, choices=LADDER, help="give one link the truth (see LADDER)")
    ap.add_argument("--sources", action="store_true",
                    help="flow task, runs with masks: also where the flow error comes from (flow_error_sources)")
    args = ap.parse_args(argv)

    import torch

    from sfmbench.data import load_dataset
    from sfmbench.data.synth import write_all
    from sfmbench.models.base import FitContext
    from sfmbench.registry import create_model

    torch.set_num_threads(args.threads)
    work = Path(args.work)
    tasks = [t for t in args.tasks.split(",") if t]
    roots = write_all(work / "data", preset="default", seed=0,
                      formats=(["kitti_raw", "kitti_stereo_2015"] if "flow" in tasks else []) + (["moseg"] if "moseg" in tasks else []))
    truth = None
    if args.ladder:
        from sfmbench.runner.scoring import SYNTH_GT_FOLDER

        if len(tasks) != 1:
            raise SystemExit("--ladder takes one task")
        truth = install_ladder(args.ladder, roots["kitti_raw" if tasks == ["flow"] else "moseg"] / SYNTH_GT_FOLDER)
    for name in [r for r in args.runs.split(",") if r]:
        if name not in RUNS:
            raise SystemExit(f"unknown run {name!r}; known: {', '.join(RUNS)}")
        model_name, overrides = RUNS[name]
        for seed in [int(s) for s in args.seeds.split(",")]:
            for task in tasks:
                if task == "flow":
                    train_set = load_dataset("kitti_raw", roots["kitti_raw"], split="train", with_next=True)
                    test = list(load_dataset("kitti_stereo_2015", roots["kitti_stereo_2015"]))
                elif task == "moseg":
                    train_set = test = list(load_dataset("moseg", roots["moseg"]))
                else:
                    raise SystemExit(f"unknown task {task!r} (flow, moseg)")
                cfg = {"profile": "default", "seed": seed, "overrides": overrides}
                if args.steps is not None:
                    cfg["steps"] = args.steps
                model = create_model(model_name, **cfg)
                ctx = FitContext(seed=seed, device="cpu", work_dir=str(work / "checkpoints" / task / (args.ladder or "self")), profile="default")
                t0 = time.perf_counter()
                model.fit(train_set, ctx)
                fit_s = time.perf_counter() - t0
                preds = []
                for seq in test:
                    if truth is not None:
                        truth.queue = [true_channels(seq.frames[i].instance_mask, TRUE_CHANNELS, model.net_config.height,
                                                     model.net_config.width)[0] for i in range(len(seq.frames) - 1)]
                    preds.append(model.predict(seq, ctx))
                row = {"run": name, "task": task, "seed": seed, "steps": model.steps, "fit_s": round(fit_s, 1),
                       "ladder": args.ladder}
                row |= flow_scores(preds, test) if task == "flow" else {"moseg_iou": moseg_iou(preds, test)}
                row |= mask_cover(preds, test)
                if args.sources and task == "flow" and model.net_config.k:
                    from sfmbench.runner.scoring import SYNTH_GT_FOLDER

                    row["sources"] = flow_error_sources(model, test, roots["kitti_stereo_2015"] / SYNTH_GT_FOLDER)
                print(json.dumps(row), flush=True)
                if args.json:
                    with open(args.json, "a") as fh:
                        fh.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
