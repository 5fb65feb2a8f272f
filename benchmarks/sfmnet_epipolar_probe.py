"""How many moving-object pixels could two frames tell from static ones? A probe of the ground truth.

For every frame of the built-in KITTI-format data's test split (or a --data-root with
sfmbench_gt; ``--split train`` for the training drives) it takes the true flow to the next frame
(pixels visible in both), the true camera motion and intrinsics, and for each moving-object pixel
the static point that explains its motion best (:func:`sfmbench.geometry.epipolar.
static_equivalent_inverse_depth`, inverse depths 0..1 / 0.5 m): the residual (pixels, given at
the networks' resolution, ``--scale`` of the recorded one) and the equivalent static depth.
A pixel whose residual is below about half a pixel at the networks' resolution moves along its
epipolar line: a photometric loss over the two frames sees it as a static point at the
equivalent depth, whatever the masks or object motions, so its depth can come only from
elsewhere (appearance, the ground contact, more frames).

It prints the moving pixels' share below 0.25 / 0.5 / 1 px; for those below 0.5 px the share at
infinity (no static depth moves them less), the mean and median log(equivalent / true depth) with
the equivalent depth capped at 80 m; the same for the static pixels as a check (residual 0 and
log ratio 0 up to the flow's rounding and the pixels near the epipole); and the scores of
benchmarks/sfmnet_learning.py (SI log RMSE, static, moving, moving bias) for the true depth
with the moving pixels set to their equivalent static depth (all of them, and only those below
0.5 px): what a network that explains every moving pixel as static would score if it got the
rest exactly right.

    python benchmarks/sfmnet_epipolar_probe.py --data-root runs/sfmnet_learning/data/kitti_raw
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sfmnet_learning import MAX_DEPTH_M, MIN_DEPTH_M, score  # noqa: E402

#: a moving pixel below this residual (pixels at the networks' resolution) counts as a static look-alike
LOOK_ALIKE_PX = 0.5


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", required=True, help="kitti_raw root with splits/ and sfmbench_gt")
    ap.add_argument("--split", default="test", choices=("test", "train"))
    ap.add_argument("--scale", type=float, default=0.5,
                    help="the networks' resolution over the recorded one (the CPU preset's 64x208 of 128x416: 0.5)")
    args = ap.parse_args(argv)

    from sfmbench.data import load_dataset
    from sfmbench.geometry.camera import pixel_grid
    from sfmbench.geometry.epipolar import static_equivalent_inverse_depth
    from sfmbench.runner.scoring import SYNTH_GT_FOLDER

    root = Path(args.data_root)
    resid = {"moving": [], "static": []}
    logratio = {"moving": [], "static": []}
    at_inf = []
    gts, all_eq, alike_eq, movings = [], [], [], []
    for seq in load_dataset("kitti_raw", root, split=args.split):
        for f in seq.frames:
            path = root / SYNTH_GT_FOLDER / seq.name / f"{f.name}.npz"
            if not path.is_file():
                continue
            with np.load(path) as z:
                depth, inst, K = z["depth"].astype(np.float64), z["instance_mask"], z["K"]
                flow, ok, motion = z["flow"].astype(np.float64), z["flow_valid_noc"], z["cam_next_from_cam"]
            u, v = pixel_grid(*depth.shape)
            valid = ok & np.isfinite(depth) & (depth > 0) & np.all(np.isfinite(flow), axis=-1)
            if not valid.any() or not np.any(motion[:3, 3]):
                continue  # the last frame of a drive has no next frame; a standing camera has no epipole
            uv0 = np.c_[u[valid], v[valid]]
            rho, r = static_equivalent_inverse_depth(uv0, uv0 + flow[valid], K, motion, max_inv_depth=1 / 0.5)
            r = r * args.scale
            eq = np.clip(1.0 / np.maximum(rho, 1e-12), MIN_DEPTH_M, MAX_DEPTH_M)
            on_moving = inst[valid] > 0
            lr = np.log(eq) - np.log(np.clip(depth[valid], MIN_DEPTH_M, MAX_DEPTH_M))
            for name, sel in (("moving", on_moving), ("static", ~on_moving)):
                keep = sel & np.isfinite(r)
                resid[name].append(r[keep])
                logratio[name].append(np.where(r[keep] < LOOK_ALIKE_PX, lr[keep], np.nan))
            keep = on_moving & np.isfinite(r) & (r < LOOK_ALIKE_PX)
            at_inf.append(rho[keep] == 0.0)
            # the truth with the moving pixels at their static depth (all, or the look-alikes only)
            gt = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)
            moved_all, moved_alike = gt.copy(), gt.copy()
            idx = np.nonzero(valid)
            sel = on_moving & np.isfinite(rho)
            moved_all[idx[0][sel], idx[1][sel]] = eq[sel]
            sel = sel & (r < LOOK_ALIKE_PX)
            moved_alike[idx[0][sel], idx[1][sel]] = eq[sel]
            gts.append(gt)
            all_eq.append(np.nan_to_num(moved_all, nan=1.0))
            alike_eq.append(np.nan_to_num(moved_alike, nan=1.0))
            movings.append(inst > 0)
    if not gts:
        raise SystemExit(f"{root}: no frame of split {args.split!r} has a {SYNTH_GT_FOLDER} file with flow")
    print(f"{len(gts)} frames of split {args.split!r}; residuals in pixels at {args.scale:g} x the recorded resolution")
    for name in ("moving", "static"):
        r = np.concatenate(resid[name])
        lr = np.concatenate(logratio[name])
        lr = lr[np.isfinite(lr)]
        shares = "  ".join(f"< {t:g} px {np.mean(r < t):.2f}" for t in (0.25, 0.5, 1.0))
        print(f"{name} pixels ({len(r)}): {shares}; below {LOOK_ALIKE_PX} px: log(equivalent / true depth) mean "
              f"{lr.mean():+.2f}, median {np.median(lr):+.2f}")
    inf = np.concatenate(at_inf)
    print(f"moving look-alikes at infinity (no static depth moves them less): {inf.mean():.2f}")
    for label, preds in (("true depth, every moving pixel at its static depth", all_eq),
                         (f"true depth, moving pixels below {LOOK_ALIKE_PX} px at their static depth", alike_eq)):
        s = score(preds, gts, movings)
        print(f"{label}: si_log {s['si_log']:.3f}  static {s['si_log_static']:.3f}  moving {s['si_log_moving']:.3f}  "
              f"moving bias {s['moving_log_bias']:+.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
