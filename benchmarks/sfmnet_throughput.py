"""SfM-Net training throughput: pairs per second and peak memory, forward + backward + Adam step.

    python benchmarks/sfmnet_throughput.py [--presets cpu_small,paper] [--variants stereo,seq_masks]
        [--batch 4] [--threads 2] [--steps 5] [--warmup 2] [--device cpu|cuda]

A variant name ending in ``_stereo_loss`` (e.g. ``seq_masks_stereo_loss``) is that sequence
variant with the right frame in the loss (``weights.photometric_stereo = 1``).

CPU peak memory is the process's peak resident set (``resource.getrusage``, KiB on Linux), so
run one configuration per process for a clean figure (the script re-executes itself per
configuration); on CUDA it is ``torch.cuda.max_memory_allocated``. Images are random (the
figure does not depend on content).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

STEREO_LOSS_SUFFIX = "_stereo_loss"


def measure(preset: str, variant: str, batch: int, threads: int, steps: int, warmup: int, device: str) -> dict:
    import resource

    import torch

    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.losses import sfmnet_losses
    from sfmbench.models.sfmnet.networks import SfMNet

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    stereo_loss = variant.endswith(STEREO_LOSS_SUFFIX)
    base = variant[: -len(STEREO_LOSS_SUFFIX)] if stereo_loss else variant
    cfg = make_config(preset, base, weights={"photometric_stereo": 1.0} if stereo_loss else None)
    model = SfMNet(cfg).to(device).train()
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    h, w = cfg.height, cfg.width
    right = torch.eye(4).repeat(batch, 1, 1)
    right[:, 0, 3] = -0.54
    b = {"image_t": torch.rand(batch, 3, h, w), "image_t1": torch.rand(batch, 3, h, w),
         "intr_n": torch.tensor([[0.5, 0.46, 0.58, 1.89]]).repeat(batch, 1), "cam1_from_cam0": right,
         "cam_valid": torch.ones(batch), "depth_t": torch.rand(batch, 1, h, w) * 50 + 1,
         "flow": torch.zeros(batch, 2, h, w)}
    if stereo_loss:
        b |= {"image_r": torch.rand(batch, 3, h, w), "right_from_left": right, "stereo_valid": torch.ones(batch)}
    if cfg.min_reprojection:  # frame t-1 as a second source: one more motion-net pass and warp
        b |= {"image_tm1": torch.rand(batch, 3, h, w), "prev_valid": torch.ones(batch)}
    b = {k: v.to(device) for k, v in b.items()}
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats()
    times = []
    for i in range(warmup + steps):
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        depths, motion, d1, prev = model(b["image_t"], b["image_t1"], b["intr_n"], i,
                                         cfg.weights.fb_consistency > 0, b.get("image_tm1"))
        loss, _, _ = sfmnet_losses(cfg, b, depths, motion, d1, prev)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    step_s = sorted(times)[len(times) // 2]
    if device.startswith("cuda"):
        peak_mib = torch.cuda.max_memory_allocated() / 2**20
    else:
        peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"preset": preset, "variant": variant, "input": f"{h}x{w}", "batch": batch,
            "threads": threads, "device": device, "params_M": round(sum(p.numel() for p in model.parameters()) / 1e6, 2),
            "median_step_s": round(step_s, 3), "pairs_per_s": round(batch / step_s, 2), "peak_mem_MiB": round(peak_mib)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", default="cpu_small,paper")
    ap.add_argument("--variants", default="stereo,seq_nomasks,seq_masks,seq_nomasks_stereo_loss,seq_masks_stereo_loss")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # internal: preset:variant in this process
    args = ap.parse_args(argv)
    if args.one:
        preset, variant = args.one.split(":")
        print(json.dumps(measure(preset, variant, args.batch, args.threads, args.steps, args.warmup, args.device)))
        return 0
    from tabulate import tabulate

    rows = []
    for preset in args.presets.split(","):
        for variant in args.variants.split(","):
            cmd = [sys.executable, __file__, "--one", f"{preset}:{variant}", "--batch", str(args.batch), "--threads",
                   str(args.threads), "--steps", str(args.steps), "--warmup", str(args.warmup), "--device", args.device]
            out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
            rows.append(json.loads(out))
            print(out, flush=True)
    print(tabulate([list(r.values()) for r in rows], headers=list(rows[0]), tablefmt="github"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
