"""Can SfM-Net's pose network learn camera motion from the built-in training drives? (a
benchmark script, not a test)

Trains the motion network *alone*, with the structure network replaced by ground-truth depth
(pixels without depth, e.g. sky, placed at 1000 m), so that whatever it fails to learn is the
pose network's own failure, not a wrong depth's. Objectives:

* ``photometric`` - the self-supervised loss of training (``sfmnet_losses`` with only the
  photometric weight, one source, no auto-masking, the preset's SSIM, scales and
  augmentation; the preset's learning rate, constant: the conditions its recorded figures
  were measured in);
* ``supervised`` - the paper's camera-motion supervision (``egomotion_supervision``: |t| of
  inv(gt) est in metres + its rotation angle in radians) against the true poses.

Every ``--every`` steps it prints, on the training pairs and on the test pairs (other drives):

* ``rot_err_deg``: mean rotation angle of ``inv(gt) est`` (the identity's is printed as a floor);
* ``yaw_slope``: least-squares slope of the predicted on the true yaw (rotation-vector y
  component): 1 is right, 0 is a constant guess, between is a shrunk guess;
* ``t_dir_err_deg``: mean angle between the estimated and true translation directions.

A network that learns the training drives instead of motion shows a higher training slope
than test slope. The paper's supervision weighs metres against radians, so on these drives
(about 1 m a frame, rotations of about 0.02 rad) it fits translation long before rotation.
Usage::

    python benchmarks/sfmnet_pose_learning.py [--data-root DIR] [--pose-nets conv_encoder,corr_encoder]
        [--objectives photometric,supervised] [--steps 1500] [--every 250] [--seed 0] [--threads 1]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import sfmnet_learning  # the sibling script (its folder is on sys.path when this one runs)

SKY_DEPTH_M = 1000.0


def yaw_slope(gt: np.ndarray, est: np.ndarray) -> float:
    """Slope of the predicted on the true yaw (rotation-vector y, radians) over (N, 4, 4) motions;
    NaN when the true yaws do not vary."""
    from scipy.spatial.transform import Rotation

    yg = Rotation.from_matrix(gt[:, :3, :3]).as_rotvec()[:, 1]
    ye = Rotation.from_matrix(est[:, :3, :3]).as_rotvec()[:, 1]
    var = float(np.var(yg))
    return float(np.mean((yg - yg.mean()) * (ye - ye.mean())) / var) if var > 0 else float("nan")


def pose_errors(gt: np.ndarray, est: np.ndarray) -> dict[str, float]:
    """rot_err_deg, yaw_slope, t_dir_err_deg of (N, 4, 4) estimated against true cam1_from_cam0
    (the learning benchmark's :func:`sfmnet_learning.motion_errors` plus the yaw slope)."""
    errors = sfmnet_learning.motion_errors(gt, est)
    return {"rot_err_deg": errors["rot_err_deg"], "yaw_slope": yaw_slope(gt, est), "t_dir_err_deg": errors["t_dir_err_deg"]}


def depth_pyramid(depth_gt, scales: int):
    """Ground-truth depth (B, 1, H, W), 0 = none, as the structure net's list of per-scale depths:
    pixels without depth at SKY_DEPTH_M, coarser scales by averaging disparity."""
    import torch
    import torch.nn.functional as F

    disp = 1.0 / torch.where(depth_gt > 0, depth_gt, torch.full_like(depth_gt, SKY_DEPTH_M))
    return [1.0 / (F.avg_pool2d(disp, 2 ** s) if s else disp) for s in range(scales)]


def pose_config(pose_net: str):
    """The CPU preset's seq_nomasks configuration as this benchmark trains it (module docstring):
    ``pose_net``, no translation prior, one source, no auto-masking, photometric weight only."""
    from sfmbench.models.sfmnet.config import LossWeights, make_config

    return make_config("cpu_small", "seq_nomasks", pose_net=pose_net, translation_prior_m=(0.0, 0.0, 0.0),
                       min_reprojection=False, auto_mask=False,
                       weights=LossWeights(photometric=1.0, smooth_disp_edge=0.0))


def run(root: Path, pose_net: str, objective: str, steps: int, every: int, seed: int) -> list[dict]:
    import torch

    from sfmbench.data import load_dataset
    from sfmbench.models.sfmnet.data import augment_pair, make_dataset
    from sfmbench.models.sfmnet.losses import egomotion_supervision, sfmnet_losses
    from sfmbench.models.sfmnet.networks import MotionNet
    from sfmbench.models.sfmnet.train import StepBatches, collate

    cfg = pose_config(pose_net)
    torch.manual_seed(seed)
    train = make_dataset("seq_nomasks", load_dataset("kitti_raw", root, split="train", with_next=True), cfg.height, cfg.width)
    test = make_dataset("seq_nomasks", load_dataset("kitti_raw", root, split="test", with_next=True), cfg.height, cfg.width)
    sets = {"train": collate([train[i] for i in range(len(train))], "cpu"),
            "test": collate([test[i] for i in range(len(test))], "cpu")}
    net = MotionNet(cfg)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    batches = StepBatches(len(train), cfg.batch_size, seed, 0, 1)
    gen = torch.Generator().manual_seed(seed)

    def evaluate(step: int, t0: float) -> dict:
        row = {"pose_net": pose_net, "objective": objective, "step": step, "s": round(time.time() - t0, 1)}
        with torch.no_grad():
            for name, b in sets.items():
                est = torch.cat([net(torch.cat([b["image_t"][i:i + 64], b["image_t1"][i:i + 64]], 1),
                                     b["intr_n"][i:i + 64]).cam1_from_cam0(cfg.pivot_mode)
                                 for i in range(0, len(b["image_t"]), 64)])
                for k, v in pose_errors(b["cam1_from_cam0"].double().numpy(), est.double().numpy()).items():
                    row[f"{name}_{k}"] = v
        return row

    rows, t0 = [], time.time()
    for step in range(steps + 1):
        if step % every == 0 or step == steps:
            rows.append(evaluate(step, t0))
            print("  ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in rows[-1].items()), flush=True)
        if step == steps:
            break
        batch = collate([augment_pair(train[i], False, gen) for i in batches.indices(step)], "cpu")
        motion = net(torch.cat([batch["image_t"], batch["image_t1"]], 1), batch["intr_n"], step)
        if objective == "photometric":
            loss, _, _ = sfmnet_losses(cfg, batch, depth_pyramid(batch["depth_t"], cfg.scales), motion)
        else:
            loss = egomotion_supervision(motion.cam1_from_cam0(cfg.pivot_mode), batch["cam1_from_cam0"], batch.get("cam_valid"))
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", default=None, help="kitti_raw root with splits/train.txt and test.txt")
    ap.add_argument("--work", default="runs/sfmnet_pose_learning", help="where the built-in scenes go without --data-root")
    ap.add_argument("--pose-nets", default="conv_encoder,corr_encoder")
    ap.add_argument("--objectives", default="photometric,supervised")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--every", type=int, default=250)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    if args.data_root is None:
        from sfmbench.data.synth import write_all

        root = write_all(Path(args.work) / "data", preset="default", seed=0, formats=["kitti_raw"])["kitti_raw"]
    else:
        root = Path(args.data_root)
    from sfmbench.data import load_dataset

    for split in ("train", "test"):
        floors = sfmnet_learning.pose_floors(load_dataset("kitti_raw", root, split=split))
        print(f"{split}: identity rotation error {floors['identity_rot_err_deg']:.3f} deg, straight-ahead heading "
              f"error {floors['straight_ahead_t_dir_err_deg']:.2f} deg (no image used)")
    summary = []
    for pose_net in args.pose_nets.split(","):
        for objective in args.objectives.split(","):
            print(f"--- {pose_net}, {objective}")
            summary.append(run(root, pose_net, objective, args.steps, args.every, args.seed)[-1])
    print("\nafter", args.steps, "steps:")
    for r in summary:
        print(f"{r['pose_net']:13s} {r['objective']:11s} rotation error train {r['train_rot_err_deg']:.3f} / test "
              f"{r['test_rot_err_deg']:.3f} deg, yaw slope train {r['train_yaw_slope']:.2f} / test {r['test_yaw_slope']:.2f}, "
              f"heading error test {r['test_t_dir_err_deg']:.2f} deg, {r['s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
