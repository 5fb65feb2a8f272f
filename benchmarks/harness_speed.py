"""What the harness itself costs (not a test): the metrics, the scene generator and the pre-flight check.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/harness_speed.py metrics [--frames 700] [--poses 5000] [--dense]
    OMP_NUM_THREADS=1 python benchmarks/harness_speed.py synth [--presets tiny default] [--formats ...] [--stats]
    python benchmarks/harness_speed.py preflight DIR        # DIR from `sfmbench data synth --out DIR`
    python benchmarks/harness_speed.py preflight ROOT --format tum_rgbd [--option KEY=VALUE ...]
    python benchmarks/harness_speed.py parallel [--suite all] [--profile default] [--kills 5]
    python benchmarks/harness_speed.py flow-eval [--pairs 200] [--pred-format png|flo|npy] [--workers N]

``metrics``: depth metrics over 700 frames of 375x1242 and RPE over 5,000 poses, in frames (or
poses) per second. Ground truth is KITTI-like: sparse (about 4 % of pixels valid, as projected
LiDAR) or dense (--dense). A pool of 8 random maps is reused so generation is not timed.

``synth``: seconds per preset and format for the built-in scene generator (one process, one
core): one line per (preset, format) with wall and CPU seconds, frames written, milliseconds per
frame, size on disk, and the total per preset. Each run writes into a fresh temporary folder
(deleted afterwards). ``--stats`` also prints, per format, what the issue asks of the scenes,
measured on the written data: the share of moving-object pixels, camera rotation per frame
(median / max over each sequence, and the share of frames >= 1 deg), translation per frame, and
SIFT keypoints per image.

``preflight``: per format, the files checked, the seconds of the pre-flight
(``sfmbench.data.preflight``: layout, index files, every frame's headers; MoSeg also decodes its
marked frames) and per file the header read, a full ``PIL.Image.verify()`` (every PNG chunk's
CRC) and a full decode. Nothing is asserted.

``parallel``: ``sfmbench run`` (fresh OUT, no figures) with ``--jobs 1``, ``--jobs 2``, ``--jobs 1
--threads T`` (T: the workers' threads) and ``--scheduler`` on a LocalCluster of 2 workers: wall
seconds, speed-up over ``--jobs 1``, whether the classical rows' results.csv lines and all the
tables are byte-identical to the ``--threads T`` run's (SfM-Net's depend on the thread count), and
the scheduling overhead a unit, (wall of the units x workers - their compute) / units, which counts
idle workers at the end too. Then ``--kills`` runs through the cluster, each with one worker
killed at a random moment: tables against the clean cluster run's, and entries finished before
the kill rewritten afterwards (none should be).
``flow-eval``: ``sfmbench evaluate flow`` from files (issue target: 200 KITTI-size pairs at 20
pairs/s or more on 2 cores). Writes a KITTI 2015 training folder (flow_occ, flow_noc, obj_map;
a pool of 8 distinct sets copied under 200 names) and one prediction a pair, then times the
library call the CLI makes (one thread, then ``--workers`` threads) and once the CLI itself
(a new process: interpreter start-up and imports included), in pairs/s, wall and CPU.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

HEIGHT, WIDTH = 375, 1242
POOL = 8
SPARSE_VALID_FRACTION = 0.04


# --- metrics ------------------------------------------------------------------------------------
class Pool(Sequence):
    def __init__(self, items, n):
        self.items, self.n = items, n

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        return self.items[i % len(self.items)]


def depth_bench(n_frames: int, dense: bool) -> None:
    from sfmbench.metrics import depth as D

    rng = np.random.default_rng(0)
    gts, preds, half = [], [], []
    for _ in range(POOL):
        gt = rng.uniform(1, 90, (HEIGHT, WIDTH)).astype(np.float32)
        if not dense:
            gt[rng.random(gt.shape) > SPARSE_VALID_FRACTION] = 0
        pred = (np.where(gt > 0, gt, 20) * rng.uniform(0.8, 1.2, gt.shape) * 0.3).astype(np.float32)
        gts.append(gt)
        preds.append(pred)
        half.append(np.ascontiguousarray(pred[::2, ::2]))
    for label, pr, proto in (("kitti protocol, full-res prediction", preds, D.KITTI_PROTOCOL),
                             ("kitti protocol, half-res prediction (bilinear resize)", half, D.KITTI_PROTOCOL),
                             ("no protocol (metric), full-res", preds, D.NO_PROTOCOL)):
        t, cpu = time.perf_counter(), time.process_time()
        ev = D.evaluate_depth(Pool(pr, n_frames), Pool(gts, n_frames), proto)
        dt, cpu = time.perf_counter() - t, time.process_time() - cpu
        print(f"depth  {label:<55} {n_frames} frames {dt:7.2f} s  {n_frames / dt:8.1f} frames/s  "
              f"(cpu {cpu:.2f} s: {n_frames / cpu:.0f} frames/cpu-s; {ev.n_valid_pixels / n_frames:.0f} valid px/frame)")


def rpe_bench(n_poses: int) -> None:
    from scipy.spatial.transform import Rotation

    from sfmbench.metrics import pose as P

    rng = np.random.default_rng(1)
    steps = Rotation.from_rotvec(np.radians(1.0) * rng.normal(size=(n_poses, 3))).as_matrix()
    gt = np.zeros((n_poses, 4, 4))
    gt[0] = np.eye(4)
    for k in range(1, n_poses):
        d = np.eye(4)
        d[:3, :3] = steps[k]
        d[:3, 3] = 0.02 * rng.normal(size=3)
        gt[k] = gt[k - 1] @ d
    est = gt.copy()
    est[:, :3, 3] += 0.003 * rng.normal(size=(n_poses, 3))
    stamps = np.arange(n_poses) / 30.0
    for label, fn in (
        ("tum association (evaluate_rpe.py rules)", lambda: P.relative_pose_error(stamps, gt, stamps, est)),
        ("evo association + evo RPE", lambda: P.relative_pose_error(stamps, gt, stamps, est, association=P.Association.EVO)),
        ("indexed (harness, pre-associated)", lambda: P.relative_pose_error_indexed(gt, est)),
        ("KITTI devkit segments", lambda: P.kitti_odometry_errors(gt, est)),
    ):
        fn() if "evo" in label else None  # warm evo's imports outside the timing
        t = time.perf_counter()
        r = fn()
        dt = time.perf_counter() - t
        n = getattr(r, "pairs", getattr(r, "n_segments", 0))
        print(f"pose   {label:<55} {n_poses} poses {dt:7.3f} s  {n_poses / dt:9.0f} poses/s  ({n} pairs/segments)")


def metrics(args) -> None:
    depth_bench(args.frames, args.dense)
    rpe_bench(args.poses)


# --- synth --------------------------------------------------------------------------------------
#: the frame images of the main camera in a written dataset
FRAME_GLOBS = {
    "kitti_raw": "*/*/image_02/data/*.png",
    "kitti_stereo_2012": "training/colored_0/*.png",
    "kitti_stereo_2015": "training/image_2/*.png",
    "kitti_odometry": "sequences/*/image_2/*.png",
    "tum_rgbd": "*/rgb/*.png",
    "moseg": "*/*.ppm",
}


def scene_stats(root: Path, fmt: str) -> str:
    """Measured properties of a written dataset (see the module docstring)."""
    import cv2

    from sfmbench.data import load_dataset
    from sfmbench.data.synth import read_gt
    from sfmbench.geometry.transforms import rotation_angle, se3_inverse

    sift = cv2.SIFT_create()
    seqs = load_dataset(fmt, root)
    moving, rot_med, rot_max, turning, trans, kps = [], [], [], [], [], []
    for seq in seqs:
        poses = []
        for k, frame in enumerate(seq.frames):
            g = read_gt(root, seq.name, frame.name)
            poses.append(g["world_from_cam"])
            if "instance_mask" in g:
                moving.append(float((g["instance_mask"] > 0).mean()))
            if k % 4 == 0:
                grey = cv2.cvtColor(frame.image, cv2.COLOR_RGB2GRAY)
                kps.append(len(sift.detect(grey, None)))
        rel = [se3_inverse(poses[i + 1]) @ poses[i] for i in range(len(poses) - 1)]
        if rel:
            deg = np.rad2deg([rotation_angle(r[:3, :3]) for r in rel])
            rot_med.append(float(np.median(deg)))
            rot_max.append(float(deg.max()))
            turning.append(float((deg >= 1.0).mean()))
            trans.append(float(np.median([np.linalg.norm(r[:3, 3]) for r in rel])))
    parts = [f"{len(seqs)} seqs"]
    if moving:
        parts.append(f"moving px {100 * np.mean(moving):.1f}% (min frame {100 * np.min(moving):.1f}%)")
    if rot_med:
        parts.append(f"rot/frame median {np.mean(rot_med):.2f} deg, max per seq {np.min(rot_max):.2f}..{np.max(rot_max):.2f} deg, "
                     f">=1 deg {100 * np.mean(turning):.0f}% of frames; trans/frame median {100 * np.mean(trans):.1f} cm")
    parts.append(f"SIFT/img {np.mean(kps):.0f}")
    return "; ".join(parts)


def synth(args) -> None:
    from sfmbench.data.synth import write_format

    for preset in args.presets:
        total = total_cpu = 0.0
        for fmt in args.formats:
            tmp = Path(tempfile.mkdtemp(prefix="synth_speed_"))
            try:
                start, cpu0 = time.perf_counter(), time.process_time()
                root = write_format(tmp / fmt, fmt, preset, args.seed)
                seconds, cpu = time.perf_counter() - start, time.process_time() - cpu0
                n = len(list(root.glob(FRAME_GLOBS[fmt])))
                size_mb = sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e6
                stats = scene_stats(root, fmt) if args.stats else ""
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            total += seconds
            total_cpu += cpu
            print(f"{preset:8s} {fmt:18s} {seconds:7.2f} s wall {cpu:7.2f} s cpu  {n:4d} frames  "
                  f"{cpu / max(n, 1) * 1000:6.1f} ms cpu/frame  {size_mb:7.1f} MB")
            if stats:
                print(f"{'':27s} {stats}")
        print(f"{preset:8s} {'TOTAL':18s} {total:7.2f} s wall {total_cpu:7.2f} s cpu")


# --- preflight ----------------------------------------------------------------------------------
def _image_files(fmt: str, root: Path, options: dict) -> list[Path]:
    from sfmbench.data import load_dataset
    from sfmbench.types import LazyFrames

    out = []
    for seq in load_dataset(fmt, root, **options):
        for frames in (seq.frames, seq.right_frames):
            if isinstance(frames, LazyFrames) and frames.files:
                out += [Path(p) for roles in frames.files for p in roles.values()]
    return sorted({p for p in out if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".ppm", ".pgm")})


def _per_file(fn, files: list[Path]) -> float:
    t0 = time.perf_counter()
    for p in files:
        fn(p)
    return (time.perf_counter() - t0) / max(len(files), 1)


def _verify(p: Path) -> None:
    from PIL import Image

    with Image.open(p) as img:
        img.verify()


def _decode(p: Path) -> None:
    from PIL import Image

    with Image.open(p) as img:
        img.load()


def preflight_report(fmt: str, root: Path, options: dict) -> None:
    from sfmbench.data import preflight
    from sfmbench.io.headers import read_image_header

    t0 = time.perf_counter()
    problems = preflight(fmt, root, **options)
    total = time.perf_counter() - t0
    files = _image_files(fmt, root, options)
    sample = files[:: max(1, len(files) // 200)]
    print(f"{fmt:<18} {len(files):6d} image files  pre-flight {total:7.3f} s ({len(problems)} problems)  per file: "
          f"header {1e3 * _per_file(read_image_header, files):.3f} ms, verify() {1e3 * _per_file(_verify, sample):.3f} ms, "
          f"decode {1e3 * _per_file(_decode, sample):.3f} ms")


def preflight_speed(args) -> None:
    from sfmbench.data import FORMATS

    options = dict(item.split("=", 1) for item in args.option)
    if args.format:
        preflight_report(args.format, args.root, options)
        return
    for fmt in FORMATS:
        if (args.root / fmt).is_dir():
            preflight_report(fmt, args.root / fmt, {})


# --- parallel --------------------------------------------------------------------------------------
#: The rows whose results depend on torch's thread count (threads_change_results); the others are "classical".
LEARNED_PREFIX = b"sfmnet_"


def _run(args, out: Path, *extra: str, wait: bool = True):
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "sfmbench", "run", "--suite", args.suite, "--profile", args.profile, "--out",
           str(out), "--no-progress", "--no-figures", *extra]
    return subprocess.run(cmd, capture_output=True) if wait else subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                                                                   stderr=subprocess.DEVNULL)


def _tables(out: Path, classical: bool = False) -> dict[str, bytes]:
    files = {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.glob("*/*")) if p.name in
             ("results.csv", "table.csv", "table.md") and (not classical or p.name == "results.csv")}
    if classical:   # the lines of the classical rows and floors (results.csv: suite,dataset,method,...)
        files = {k: b"".join(x for x in v.splitlines(True) if not x.split(b",")[2].startswith(LEARNED_PREFIX))
                 for k, v in files.items()}
    return files


def _entries(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in (out / ".cache" / "predictions").glob("*.json")}


def parallel(args) -> None:
    import json
    import os
    import random
    import signal

    from distributed import Client, LocalCluster

    from sfmbench.runner.data import builtin_root
    from sfmbench.runner.threads import threads_per_worker
    from sfmbench.suites import get_profile, get_suites

    for suite in get_suites(args.suite):   # the built-in scenes first: not timed
        for ref in (*suite.train, *suite.test):
            builtin_root(ref.fmt, get_profile(args.profile).synth_preset)
    work = Path(tempfile.mkdtemp(prefix="sfmbench-parallel-"))
    t = threads_per_worker(2)
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster, Client(cluster) as client:
        runs = {"--jobs 1": (), "--jobs 2": ("--jobs", "2"), f"--jobs 1 --threads {t}": ("--threads", str(t)),
                "--scheduler (LocalCluster, 2 workers)": ("--scheduler", cluster.scheduler_address)}
        walls, outs = {}, {}
        for name, extra in runs.items():
            outs[name] = work / f"run{len(outs)}"
            t0 = time.perf_counter()
            rc = _run(args, outs[name], *extra).returncode
            walls[name] = time.perf_counter() - t0
            print(f"{name:<40} exit {rc}  {walls[name]:7.1f} s  x{walls['--jobs 1'] / walls[name]:.2f} over --jobs 1")
        ref = outs[f"--jobs 1 --threads {t}"]
        for name, out in outs.items():
            ex = [json.loads(m.read_text())["threads"] for m in out.glob("*/manifest.json")]
            overhead = ""
            if ex and "units" in ex[0]:
                busy, n = sum(e["suite_units"] for e in ex), max(ex[0]["units"], 1)
                overhead = f"; overhead {1e3 * (ex[0]['units_wall_s'] * 2 - busy) / n:.0f} ms a unit at most ({n} units)"
            print(f"{name:<40} classical rows {'identical' if _tables(out, True) == _tables(ref, True) else 'DIFFER'}, "
                  f"all tables {'identical' if _tables(out) == _tables(ref) else 'differ'} to --threads {t}{overhead}")
        clean, rng = outs["--scheduler (LocalCluster, 2 workers)"], random.Random(args.seed)
        for i in range(args.kills):
            out, at = work / f"kill{i}", rng.uniform(0, walls["--scheduler (LocalCluster, 2 workers)"])
            proc = _run(args, out, "--scheduler", cluster.scheduler_address, wait=False)
            time.sleep(at)
            busy = {w: len(k) for w, k in client.processing().items()}
            victim, pid = rng.choice(sorted(client.run(os.getpid).items()))
            before = _entries(out) if (out / ".cache" / "predictions").is_dir() else {}
            os.kill(pid, signal.SIGKILL)
            rc = proc.wait()
            rewritten = sum(_entries(out).get(k) != v for k, v in before.items())
            print(f"kill {i}: worker pid {pid} ({busy.get(victim, 0)} unit(s) on it) at {at:5.1f} s: exit {rc}, "
                  f"tables {'identical' if _tables(out) == _tables(clean) else 'DIFFER'}, {len(before)} entries "
                  f"finished before, {rewritten} rewritten")
            client.wait_for_workers(2, timeout=120)
    shutil.rmtree(work, ignore_errors=True)
# --- flow-eval ----------------------------------------------------------------------------------
FLOW_VALID_ROWS = 0.45       # KITTI 2015's flow ground truth covers about the lower half of the image
FLOW_OCCLUDED_FRACTION = 0.1
FLOW_OBJECT_FRACTION = 0.15  # of the width, in the lower half
FLOW_PRED_ERROR_PX = 2.0     # a smooth error field (a network's errors are spatially correlated) ...
FLOW_PRED_NOISE_PX = 0.25    # ... plus pixel noise, which sets how well the prediction PNGs compress


def _write_flow_set(pool: Path, k: int, suffix: str, rng: np.random.Generator) -> None:
    """Synthetic KITTI-size ground truth (a driving camera's smooth flow, one object) and a prediction."""
    from PIL import Image

    from sfmbench.io.flow_files import write_flow

    y, x = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    gt = np.stack([(x - WIDTH / 2) * rng.uniform(0.02, 0.08), (y - HEIGHT / 3) * rng.uniform(0.02, 0.08)], -1)
    obj = np.zeros((HEIGHT, WIDTH), np.uint8)
    x0 = int(rng.integers(0, int(WIDTH * (1 - FLOW_OBJECT_FRACTION))))
    obj[HEIGHT // 2:, x0:x0 + int(WIDTH * FLOW_OBJECT_FRACTION)] = 1
    gt[obj > 0] += rng.uniform(-20, 20, 2).astype(np.float32)
    occ = (y >= HEIGHT * (1 - FLOW_VALID_ROWS)) & (rng.random((HEIGHT, WIDTH)) > 0.05)
    phase = rng.uniform(0, 2 * np.pi, 2)
    error = FLOW_PRED_ERROR_PX * np.stack([np.sin(x / 97 + phase[0]), np.cos(y / 41 + phase[1])], -1)
    write_flow(pool / f"flow_occ{k}.png", gt, occ)
    write_flow(pool / f"flow_noc{k}.png", gt, occ & (rng.random((HEIGHT, WIDTH)) > FLOW_OCCLUDED_FRACTION))
    Image.fromarray(obj).save(pool / f"obj_map{k}.png")
    write_flow(pool / f"pred{k}{suffix}", gt + error + rng.normal(0, FLOW_PRED_NOISE_PX, gt.shape))


def flow_eval(args) -> None:
    from sfmbench.evaluate import evaluate_flow_folders

    tmp, suffix, rng = Path(tempfile.mkdtemp(prefix="flow_speed_")), "." + args.pred_format, np.random.default_rng(0)
    try:
        gt = tmp / "training"
        for k in range(POOL):
            _write_flow_set(tmp, k, suffix, rng)
        for sub in ("flow_occ", "flow_noc", "obj_map", "pred"):
            (gt / sub).mkdir(parents=True)
            for i in range(args.pairs):   # the pool's sets under 200 names: only the reading is timed
                ext = suffix if sub == "pred" else ".png"
                shutil.copyfile(tmp / f"{sub}{i % POOL}{ext}", gt / sub / f"{i:06d}_10{ext}")
        print(f"flow-eval: {args.pairs} pairs of {WIDTH}x{HEIGHT}, predictions {suffix}, {os.cpu_count()} CPUs, "
              f"load average {os.getloadavg()[0]:.2f}")
        for workers in sorted({1, args.workers}):
            t, cpu = time.perf_counter(), time.process_time()
            res = evaluate_flow_folders(gt, gt / "pred", workers=workers)
            dt, dcpu = time.perf_counter() - t, time.process_time() - cpu
            print(f"  library, {workers} thread(s): {dt:6.2f} s wall {dcpu:6.2f} s cpu  {args.pairs / dt:6.1f} pairs/s  "
                  f"(Fl-all {res.evaluation.fl('all'):.2f} %)")
        t, before = time.perf_counter(), os.times()
        subprocess.run([sys.executable, "-m", "sfmbench", "evaluate", "flow", "--gt", str(gt), "--pred",
                        str(gt / "pred"), "--json"], check=True, stdout=subprocess.DEVNULL)
        dt, after = time.perf_counter() - t, os.times()
        dcpu = after.children_user + after.children_system - before.children_user - before.children_system
        print(f"  CLI (new process):   {dt:6.2f} s wall {dcpu:6.2f} s cpu  {args.pairs / dt:6.1f} pairs/s")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    from sfmbench.data.synth import FORMAT_NAMES, PRESETS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    p = sub.add_parser("metrics", help="depth metrics and RPE throughput")
    p.add_argument("--frames", type=int, default=700)
    p.add_argument("--poses", type=int, default=5000)
    p.add_argument("--dense", action="store_true", help="dense ground truth instead of LiDAR-like sparse")
    p.set_defaults(fn=metrics)
    p = sub.add_parser("synth", help="seconds per preset and format of the scene generator")
    p.add_argument("--presets", nargs="+", default=list(PRESETS))
    p.add_argument("--formats", nargs="+", default=list(FORMAT_NAMES))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--stats", action="store_true", help="also measure the written scenes")
    p.set_defaults(fn=synth)
    p = sub.add_parser("preflight", help="the pre-flight check beside PIL verify() and a decode")
    p.add_argument("root", type=Path)
    p.add_argument("--format", default=None, help="one format at ROOT (default: ROOT/<format> for each)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    p.set_defaults(fn=preflight_speed)
    p = sub.add_parser("parallel", help="sfmbench run --jobs 1 / 2 / --scheduler: speed, identity, killed workers")
    p.add_argument("--suite", default="all")
    p.add_argument("--profile", default="default")
    p.add_argument("--kills", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(fn=parallel)
    p = sub.add_parser("flow-eval", help="sfmbench evaluate flow on KITTI-size files, pairs/s")
    p.add_argument("--pairs", type=int, default=200)
    p.add_argument("--pred-format", default="png", choices=("png", "flo", "npy"))
    p.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    p.set_defaults(fn=flow_eval)
    args = ap.parse_args(argv)
    args.fn(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
