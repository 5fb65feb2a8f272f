"""Frames per second of each classical baseline and floor on 375x1242 frames (not a test).

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/baselines_speed.py [--repeat 1] [--only opencv_vo,colmap]

Frames: the real KITTI raw tiny sample (7 frames, 1242x375, LiDAR depth, with the right camera's
frames and the baseline for the stereo matcher) from ../shared/data (or $SFMBENCH_SHARED_DATA);
without it, 7 frames of the analytic box room of the baseline tests rendered at 1242x375 (exact
depth; no right camera, so the stereo matcher is left out). Prints wall and CPU seconds (the machine may be
shared: CPU time is the steadier figure) and frames per second from the wall time.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import time
from pathlib import Path

import numpy as np

from sfmbench.models.base import FitContext
from sfmbench.registry import create_model
from sfmbench.types import Frame, Intrinsics, Sequence

HEIGHT, WIDTH = 375, 1242
N_FRAMES = 7
REPO = Path(__file__).resolve().parents[1]
KITTI_DRIVE = "2011_09_26/2011_09_26_drive_0023_sync"

METHODS = {
    "const_depth": {},
    "layout_prior": {},
    "identity_pose": {},
    "full_mask": {},
    "opencv_vo": {},
    "opencv_vo[full_res]": {"max_image_width": None},   # detection at 1242 px, as before issue 37
    "opencv_vo[orb@720]": {"feature": "orb", "max_image_width": 720},
    "opencv_vo[orb]": {"feature": "orb"},
    "opencv_vo[depth_pnp]": {"scale": "depth_pnp"},
    "opencv_rgbd": {},
    "opencv_sgbm": {},
    "opencv_sgbm[wls]": {"wls": True},
    "colmap": {},
    "motion_seg_classical": {},
}


def kitti_sequence() -> Sequence | None:
    from sfmbench.io.images import read_rgb

    root = Path(os.environ.get("SFMBENCH_SHARED_DATA", REPO.parent / "shared" / "data")) / "kitti_raw_tiny"
    drive = root / KITTI_DRIVE
    if not drive.is_dir():
        return None
    P = {}
    for line in (root / "2011_09_26" / "calib_cam_to_cam.txt").read_text().splitlines():
        key = line.split(":")[0]
        if key in ("P_rect_02", "P_rect_03"):
            P[key] = np.array(line.split()[1:], float).reshape(3, 4)
    P2 = P["P_rect_02"]
    baseline = (P["P_rect_02"][0, 3] - P["P_rect_03"][0, 3]) / P2[0, 0]
    frames, rights = [], []
    for i in range(N_FRAMES):
        stem = f"{i:010d}"
        with np.load(drive / "proj_depth" / "velodyne" / "image_02" / f"{stem}.npz") as z:
            depth = z["velodyne_depth"].astype(np.float32)
        frames.append(Frame(image=read_rgb(drive / "image_02" / "data" / f"{stem}.png"), name=stem, depth=depth))
        rights.append(Frame(image=read_rgb(drive / "image_03" / "data" / f"{stem}.png"), name=stem))
    return Sequence(name="kitti_raw_tiny", intrinsics=Intrinsics.from_matrix(P2, WIDTH, HEIGHT), frames=frames,
                    right_frames=rights, baseline_m=float(baseline))


def box_room_sequence() -> Sequence:
    spec = importlib.util.spec_from_file_location("baseline_test_scenes", REPO / "tests" / "baselines" / "conftest.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.box_room_sequence(n_frames=N_FRAMES, size=(HEIGHT, WIDTH), step=(0.05, -0.01, 0.15))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--only", default="", help="comma-separated method keys")
    args = parser.parse_args()
    seq = kitti_sequence()
    source = "KITTI raw tiny sample"
    if seq is None:
        seq, source = box_room_sequence(), "box room (no shared data)"
    frames = [seq.frames[i] for i in range(len(seq))]   # decode once, outside the timing
    rights = None if seq.right_frames is None else [seq.right_frames[i] for i in range(len(seq))]
    seq = Sequence(name=seq.name, intrinsics=seq.intrinsics, frames=frames, right_frames=rights,
                   baseline_m=seq.baseline_m)
    print(f"{len(frames)} frames of {WIDTH}x{HEIGHT} from the {source}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}")
    print(f"{'method':24s} {'wall s':>8s} {'cpu s':>8s} {'frames/s':>9s}  notes")
    keys = [k for k in METHODS if (not args.only or k in args.only.split(","))
            and (rights is not None or not k.startswith("opencv_sgbm"))]
    for key in keys:
        name = key.split("[")[0]
        model = create_model(name, **METHODS[key])
        ctx = FitContext(seed=0)
        model.fit([seq], ctx)
        best_wall = best_cpu = np.inf
        preds = None
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            preds = model.predict(seq, ctx)
            best_wall = min(best_wall, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        notes = ""
        n_deg = sum(bool(p.info.get("degenerate")) for p in preds)
        if n_deg:
            notes += f"{n_deg} degenerate pairs; "
        if "n_registered" in preds[0].info:
            notes += f"{preds[0].info['n_registered']}/{len(frames)} registered; "
        print(f"{key:24s} {best_wall:8.2f} {best_cpu:8.2f} {len(frames) / best_wall:9.2f}  {notes}")


if __name__ == "__main__":
    main()
