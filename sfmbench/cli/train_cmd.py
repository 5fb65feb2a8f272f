"""``sfmbench train``: train an SfM-Net variant on a dataset (thin wrapper over
:func:`sfmbench.models.sfmnet.train.train`).

    sfmbench train --dataset kitti_raw --data-root DIR --variant stereo [--mode self|depth|egomotion]
                   [--split train] [--preset cpu_small|paper] [--steps N] [--out DIR] [--seed S]
                   [--device cpu|cuda] [--resume] [--yes]

It times the first steps and prints the estimate (steps, s/step, total) to stderr; where the
rest would take over an hour it asks first (a prompt when stdin is a terminal, else exit 2
unless ``--yes``). Ctrl-C stops it within seconds (exit 130); ``--resume`` continues from the
last checkpoint (every ``DEFAULT_CHECKPOINT_EVERY`` steps).

Under ``torchrun --nproc_per_node N -m sfmbench train ...`` it trains with
DistributedDataParallel (gloo on CPU, nccl on CUDA); rank 0 measures the estimate, and as the
ranks' stdin is no terminal a run of over an hour needs ``--yes`` there.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

VARIANTS = ("stereo", "seq_masks", "seq_nomasks")
DEFAULT_SPLIT = "train"


def register(subparsers) -> None:
    from ..models.sfmnet.config import MODES, PRESETS

    p = subparsers.add_parser("train", help="train an SfM-Net variant",
                              description="Train SfM-Net (stereo, seq_masks or seq_nomasks) on a dataset; "
                                          "writes checkpoint.pt, config.json and loss_curve.png to --out. The "
                                          "first steps are timed and the estimate (steps, s/step, total) printed "
                                          "to stderr; over an hour it asks first (a prompt when stdin is a "
                                          "terminal, else exit 2 unless --yes). Ctrl-C stops it within seconds "
                                          "(exit 130); --resume continues from the last checkpoint.")
    p.add_argument("--dataset", required=True, help="dataset format (see `sfmbench list`), e.g. kitti_raw")
    p.add_argument("--data-root", required=True, metavar="DIR", help="dataset root in its official layout")
    p.add_argument("--variant", required=True, choices=VARIANTS)
    p.add_argument("--mode", default="self", choices=MODES, help="loss-weight mode (default: self)")
    p.add_argument("--split", default=None,
                   help=f"split name or file (default: '{DEFAULT_SPLIT}' when DIR/splits/{DEFAULT_SPLIT}.txt exists, else all frames)")
    p.add_argument("--preset", default="cpu_small", choices=sorted(PRESETS))
    p.add_argument("--steps", type=int, default=None, help="training steps (default: the preset's)")
    p.add_argument("--out", default="runs/sfmnet", metavar="DIR", help="output folder (default: runs/sfmnet)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:1 ...")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    p.add_argument("--stereo-loss", type=float, default=None, metavar="W",
                   help="sequence variants: add the right camera's frame to the loss with weight W "
                        "(weights.photometric_stereo; monodepth2's MS training: stereo supervision, say so)")
    p.add_argument("--yes", action="store_true", help="go on without asking where the estimate is over an hour")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (nor progress lines)")
    p.set_defaults(func=run)


def _to_stderr(message: str) -> None:
    """The training's messages (estimate, progress, last losses) go to stderr, the checkpoint to stdout."""
    print(message, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    import torch

    from ..data import load_dataset
    from ..errors import InputError
    from ..longwork import Confirmation
    from ..models.sfmnet.config import make_config
    from ..models.sfmnet.train import train

    weights = {"photometric_stereo": args.stereo_loss} if args.stereo_loss is not None else None
    try:
        cfg = make_config(args.preset, args.variant, args.mode, weights=weights)
    except ValueError as exc:  # e.g. --stereo-loss with the stereo variant, or a negative weight
        raise InputError(f"sfmbench train: {exc}") from exc
    if args.threads:
        torch.set_num_threads(args.threads)
    root = Path(args.data_root)
    split = args.split
    if split is None and (root / "splits" / f"{DEFAULT_SPLIT}.txt").is_file():
        split = DEFAULT_SPLIT
    options = {}
    if args.dataset == "kitti_raw" and split is not None and args.variant != "stereo":
        # a split may list isolated frames: load their successors (pairs), and their
        # predecessors when the configuration warps frame t-1 too (min_reprojection)
        options = {"with_next": True, "with_prev": cfg.min_reprojection}
    sequences = load_dataset(args.dataset, root, split=split, **options)
    path = train(cfg, sequences, args.out, seed=args.seed, device=args.device, steps=args.steps,
                 resume=args.resume, progress=not args.no_progress, log=_to_stderr,
                 confirm=Confirmation(assume_yes=args.yes))
    print(f"checkpoint: {path}")
    return 0
