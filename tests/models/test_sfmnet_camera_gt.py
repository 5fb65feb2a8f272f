"""The ``camera_motion_gt`` diagnostic: the ground-truth camera motion replaces the predicted one
in the photometric terms (the t-1 source's motion in the datasets, the loss's independence of the
predicted camera motion, the floor with true geometry, the refusals, a short training run)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.errors import DatasetError
from sfmbench.models.sfmnet import losses as L
from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.data import SequencePairs, augment_pair, make_dataset, relative_pose
from sfmbench.models.sfmnet.networks import MotionOutput
from sfmbench.models.sfmnet.toy_scene import toy_street

H, W = 32, 96


@pytest.fixture(scope="module")
def street():
    return toy_street(4, H, W, seed=5)


def _motion(cam1_from_cam0: torch.Tensor, k: int = 0) -> MotionOutput:
    """A predicted motion with the given camera motion and k zero masks."""
    return helpers.camera_motion(cam1_from_cam0, H, W, k)


def _wrong_motion() -> torch.Tensor:
    """A camera motion far from the toy street's (0.6 m forward): 0.4 m sideways, 3 deg yaw."""
    a = np.deg2rad(3.0)
    m = torch.eye(4, dtype=torch.float64)
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = np.cos(a), np.sin(a), -np.sin(a), np.cos(a)
    m[0, 3] = 0.4
    return m[None]


def test_pairs_with_the_previous_frame_carry_its_ground_truth_motion(street):
    ds = SequencePairs([street], H, W, with_prev=True)
    first, second = ds[0], ds[1]
    assert float(first["prev_valid"]) == 0 and float(first["prev_cam_valid"]) == 0
    torch.testing.assert_close(first["tm1_from_t"], torch.eye(4))
    assert float(second["prev_cam_valid"]) == 1
    # frame t = 1, t-1 = 0: cam0_from_cam1 = inv(cam1_from_cam0) of the first pair
    expected = relative_pose(street.frames[1], street.frames[0]).astype(np.float32)
    torch.testing.assert_close(second["tm1_from_t"], torch.from_numpy(expected))
    torch.testing.assert_close(second["tm1_from_t"] @ first["cam1_from_cam0"], torch.eye(4), atol=1e-5, rtol=0)
    # the toy camera drives forward 0.6 m a frame: frame t-1 sits 0.6 m behind frame t
    assert abs(float(second["tm1_from_t"][2, 3]) - 0.6) < 1e-5
    # the flip mirrors it like the forward motion (S M S)
    flips = helpers.flipping_seed()
    out = augment_pair(second, False, torch.Generator().manual_seed(flips))
    mirror = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0]))
    torch.testing.assert_close(out["tm1_from_t"], mirror @ second["tm1_from_t"] @ mirror)
    torch.testing.assert_close(out["depth_t"], torch.flip(second["depth_t"], dims=[-1]))  # the seed does flip


@pytest.mark.parametrize("variant", ["seq_nomasks", "seq_masks"])
def test_the_loss_uses_the_true_camera_motion_and_ignores_the_predicted_one(street, variant):
    batch = {k: v.unsqueeze(0).double() for k, v in SequencePairs([street], H, W, with_prev=True)[1].items()}
    common = dict(height=H, width=W, multi_scale=False, auto_mask=False, weights={"smooth_disp_edge": 0.0})
    gt = make_config("cpu_small", variant, camera_motion_gt=True, **common)
    plain = make_config("cpu_small", variant, normalize_disparity=False, **common)
    assert not gt.normalize_disparity  # the preset leaves the scale to the true motion
    k = gt.k
    true_m, prev_m = _motion(batch["cam1_from_cam0"], k), _motion(torch.linalg.inv(batch["tm1_from_t"]), k)
    wrong_m = _motion(_wrong_motion(), k)
    depth = [batch["depth_t"]]
    floor = L.sfmnet_losses(plain, batch, depth, true_m, motion_prev=prev_m)[1]["photometric"]
    off = L.sfmnet_losses(plain, batch, depth, wrong_m, motion_prev=wrong_m)[1]["photometric"]
    with_gt = L.sfmnet_losses(gt, batch, depth, wrong_m, motion_prev=wrong_m)[1]["photometric"]
    assert floor < 0.5 * off, (floor, off)  # the wrong motion does show in the plain loss
    assert with_gt == pytest.approx(floor, rel=1e-9, abs=1e-12)  # and not at all with the true motion plugged in
    # the gradient reaches the depth but not the predicted camera motion
    cam_t = wrong_m.cam_trans.clone().requires_grad_()
    d = batch["depth_t"].clone().requires_grad_()
    m = dataclasses.replace(wrong_m, cam_trans=cam_t)
    total = L.sfmnet_losses(gt, batch, [d], m, motion_prev=m)[0]
    total.backward()
    assert d.grad is not None and float(d.grad.abs().sum()) > 0
    assert cam_t.grad is None or float(cam_t.grad.abs().sum()) == 0


def test_the_one_source_loss_needs_no_previous_frame(street):
    batch = {k: v.unsqueeze(0).double() for k, v in SequencePairs([street], H, W)[1].items()}
    gt = make_config("cpu_small", "seq_nomasks", height=H, width=W, multi_scale=False, auto_mask=False,
                     min_reprojection=False, camera_motion_gt=True, weights={"smooth_disp_edge": 0.0})
    plain_true = make_config("cpu_small", "seq_nomasks", height=H, width=W, multi_scale=False, auto_mask=False,
                             min_reprojection=False, normalize_disparity=False, weights={"smooth_disp_edge": 0.0})
    a = L.sfmnet_losses(gt, batch, [batch["depth_t"]], _motion(_wrong_motion()))[1]["photometric"]
    b = L.sfmnet_losses(plain_true, batch, [batch["depth_t"]], _motion(batch["cam1_from_cam0"]))[1]["photometric"]
    assert a == pytest.approx(b, rel=1e-9) and a < 0.1


def test_pairs_without_poses_are_refused(street):
    from dataclasses import replace

    unposed = replace(street, frames=[replace(f, world_from_cam=None) for f in street.frames])
    with pytest.raises(DatasetError, match="camera_motion_gt needs ground-truth poses"):
        make_dataset("seq_nomasks", [unposed], H, W, with_prev=True, need_poses=True)
    assert len(make_dataset("seq_nomasks", [unposed], H, W, with_prev=True)) == 3  # fine without the option
    batch = {k: v.unsqueeze(0).double() for k, v in SequencePairs([unposed], H, W, with_prev=True)[1].items()}
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W, camera_motion_gt=True)
    with pytest.raises(ValueError, match="1 of the batch's 1 pairs have no poses"):
        L.sfmnet_losses(cfg, batch, [batch["depth_t"]], _motion(_wrong_motion()), motion_prev=_motion(_wrong_motion()))


def test_configuration_refusals():
    with pytest.raises(ValueError, match="sequence variants"):
        make_config("cpu_small", "stereo", camera_motion_gt=True)
    with pytest.raises(ValueError, match="egomotion_sup"):
        make_config("cpu_small", "seq_nomasks", mode="egomotion", camera_motion_gt=True)
    with pytest.raises(ValueError, match="camera_motion_gt"):
        make_config("cpu_small", "seq_nomasks", camera_motion_gt=True, normalize_disparity=True)
    assert make_config("cpu_small", "seq_nomasks").normalize_disparity  # unchanged without the option
    from sfmbench.models.sfmnet.config import LossWeights, metric_scale_terms

    assert metric_scale_terms(LossWeights(depth_sup=1.0), True) == ["depth_sup", "camera_motion_gt"]
    assert metric_scale_terms(LossWeights(depth_sup=1.0)) == ["depth_sup"]


def test_training_with_the_true_camera_motion_runs_and_names_the_supervision(street, tmp_path):
    from sfmbench.models.sfmnet.method import SfMNetSeqMasks
    from sfmbench.models.sfmnet.train import read_checkpoint, train
    from sfmbench.types import Supervision

    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, camera_motion_gt=True, batch_size=2)
    ckpt = read_checkpoint(train(cfg, [street], tmp_path / "gt", seed=0, steps=2, progress=False))
    assert '"camera_motion_gt": true' in ckpt["config_json"]
    assert all(np.isfinite(v) for v in ckpt["history"]["photometric"])
    method = SfMNetSeqMasks(overrides={"camera_motion_gt": True})
    assert Supervision.EGOMOTION in method.supervision and Supervision.NONE not in method.supervision


def test_true_depth_and_true_motion_minimise_the_loss_on_the_built_in_streets(tmp_path):
    """The built-in recordings' poses, depth and images agree: with the ground-truth camera motion
    plugged in, the true depth scores lower than the same depth scaled by 0.9 or 1.1."""
    synth = pytest.importorskip("sfmbench.data.synth")
    from sfmbench.data import load_dataset

    root = synth.write_all(tmp_path / "data", preset="tiny", seed=0, formats=["kitti_raw"])["kitti_raw"]
    seqs = load_dataset("kitti_raw", root, split="train", with_next=True)
    cfg = make_config("cpu_small", "seq_nomasks", camera_motion_gt=True, multi_scale=False, auto_mask=False,
                      min_reprojection=False, weights={"smooth_disp_edge": 0.0})
    ds = make_dataset("seq_nomasks", seqs, cfg.height, cfg.width, need_poses=True)
    batch = torch.utils.data.default_collate([ds[i] for i in range(len(ds))])
    gt = batch["depth_t"]
    assert float((gt > 0).float().mean()) > 0.8
    depth = torch.where(gt > 0, gt, torch.full_like(gt, 80.0))  # holes (sky) far away
    # the predicted camera motion, which the option replaces: standing still
    unused = helpers.camera_motion(torch.eye(4).expand(gt.shape[0], 4, 4), cfg.height, cfg.width)
    photo = {s: L.sfmnet_losses(cfg, batch, [depth * s], unused)[1]["photometric"] for s in (0.9, 1.0, 1.1)}
    assert photo[1.0] < 0.95 * min(photo[0.9], photo[1.1]), photo
