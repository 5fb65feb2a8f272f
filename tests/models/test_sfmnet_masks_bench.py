"""Known answers of the motion-mask benchmark (benchmarks/sfmnet_masks.py): its truth channels,
its flow scores, and the object-motion convention of its diagnostic ladder checked against the
renderer's flow on a built-in KITTI 2015 pair."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest


@pytest.fixture(scope="module")
def bench():
    import sfmbench_bench_sfmnet_masks

    return sfmbench_bench_sfmnet_masks


def test_true_channels_orders_objects_by_area_and_drops_the_smallest(bench):
    inst = np.zeros((2, 6), np.int32)
    inst[0, :3] = 7          # 3 px
    inst[1, :5] = 2          # 5 px
    inst[0, 5] = 4           # 1 px
    masks, ids = bench.true_channels(inst, 2, 2, 6)
    assert ids == [2, 7]
    assert masks.shape == (2, 2, 6) and masks.dtype == np.float32
    assert masks[0].sum() == 5 and masks[0][1, :5].all()
    assert masks[1].sum() == 3 and masks[1][0, :3].all()
    # more channels than objects: the rest empty, id 0; no mask at all: every channel empty
    masks4, ids4 = bench.true_channels(inst, 4, 2, 6)
    assert ids4 == [2, 7, 4, 0] and masks4[3].sum() == 0
    empty, none_ids = bench.true_channels(None, 3, 2, 6)
    assert none_ids == [0, 0, 0] and not empty.any()


def test_true_channels_resizes_by_nearest_neighbour(bench):
    inst = np.zeros((4, 8), np.int32)
    inst[:2, :4] = 3
    masks, ids = bench.true_channels(inst, 1, 2, 4)
    assert ids == [3]
    np.testing.assert_array_equal(masks[0], [[1, 1, 0, 0], [0, 0, 0, 0]])


def test_flow_scores_by_region(bench):
    # one 2 x 2 image: the object pixel (obj_map 1) off by (3, 4) = 5 px on a true flow of 10 px
    # (an outlier: > 3 px and > 5 %), the background exact
    gt = np.full((2, 2, 2), 10.0 / np.sqrt(2))
    inst = np.array([[1, 0], [0, 0]])
    pred = gt.copy()
    pred[0, 0] += (3.0, 4.0)
    seq = SimpleNamespace(name="s", frames=[SimpleNamespace(flow=gt, instance_mask=inst, name="a"),
                                            SimpleNamespace(flow=None, instance_mask=None, name="b")])
    preds = [[SimpleNamespace(flow=pred), SimpleNamespace(flow=None)]]
    out = bench.flow_scores(preds, [seq])
    assert out["epe_fg"] == pytest.approx(5.0) and out["epe_bg"] == pytest.approx(0.0)
    assert out["epe_all"] == pytest.approx(1.25)
    assert out["fl_fg"] == pytest.approx(100.0) and out["fl_bg"] == 0.0 and out["fl_all"] == pytest.approx(25.0)


def test_ladder_truth_composes_the_renderers_flow(bench, tmp_path_factory):
    """The true depth, camera motion, masks and object motions of frame_truth, composed by
    SfM-Net's own geometry (eq. 2-3), give the generator's ground-truth flow: the ladder hands
    the networks motions in the convention they compose."""
    import torch

    from sfmbench.data import load_dataset
    from sfmbench.data.synth import write_all
    from sfmbench.models.sfmnet.config import cpu_small
    from sfmbench.models.sfmnet.data import normalized_intrinsics
    from sfmbench.models.sfmnet.geometry import euler_sines_to_rotmat
    from sfmbench.models.sfmnet.losses import pair_geometry
    from sfmbench.models.sfmnet.networks import MotionOutput
    from sfmbench.runner.scoring import SYNTH_GT_FOLDER

    root = write_all(tmp_path_factory.mktemp("builtin"), preset="tiny", seed=0, formats=["kitti_stereo_2015"])
    root = root["kitti_stereo_2015"]
    cfg = cpu_small("seq_masks")
    checked = 0
    for seq in load_dataset("kitti_stereo_2015", root):
        f0 = seq.frames[0]
        h, w = f0.height, f0.width
        masks, motions = bench.frame_truth(seq, 0, 3, h, w, root / SYNTH_GT_FOLDER)
        if not masks.any():
            continue
        with np.load(root / SYNTH_GT_FOLDER / seq.name / f"{f0.name}.npz") as z:
            depth = np.asarray(z["depth"], np.float32)
            cam = np.asarray(z["cam_next_from_cam"], np.float32)
        m = torch.from_numpy(motions)[None]
        zero = torch.zeros(1, 3)
        out = MotionOutput(masks=torch.from_numpy(masks)[None], cam_rot=torch.from_numpy(cam)[None, :3, :3],
                           cam_trans=torch.from_numpy(cam)[None, :3, 3], cam_pivot=zero, cam_sines=zero,
                           obj_rot=m[..., :3, :3], obj_trans=m[..., :3, 3], obj_pivot=torch.zeros(1, 3, 3),
                           obj_sines=torch.zeros(1, 3, 3))
        assert euler_sines_to_rotmat(torch.zeros(3)).allclose(torch.eye(3))  # zero sines: no rotation
        intr = torch.from_numpy(normalized_intrinsics(seq.intrinsics, w, h))[None]
        d = torch.from_numpy(np.where(depth > 0, depth, 1.0))[None, None]
        flow = pair_geometry(d, torch.zeros(1, 3, h, w), intr, cfg, out).flow[0].permute(1, 2, 0).numpy()
        gt = np.asarray(f0.flow, np.float64)
        valid = np.isfinite(gt).all(-1) & (depth > 0)
        fg = valid & (f0.instance_mask > 0) & masks.any(axis=0)
        err = np.linalg.norm(flow - gt, axis=-1)
        assert fg.any()
        # the ground truth is stored on a 1/64 px grid (the KITTI PNG)
        assert np.median(err[valid & ~fg]) < 0.02 and np.median(err[fg]) < 0.02
        # the object motions matter: without them the moving pixels' flow is wrong
        still = MotionOutput(**{**out.__dict__, "obj_trans": torch.zeros(1, 3, 3),
                                "obj_rot": torch.eye(3).expand(1, 3, 3, 3)})
        flow_still = pair_geometry(d, torch.zeros(1, 3, h, w), intr, cfg, still).flow[0].permute(1, 2, 0).numpy()
        assert np.median(np.linalg.norm(flow_still - gt, axis=-1)[fg]) > 0.5
        checked += 1
    assert checked, "no built-in KITTI 2015 pair with a moving object"
