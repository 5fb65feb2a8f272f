"""The ``object_masks_gt`` diagnostic: frame t's ground-truth moving-object masks replace
seq_masks' predicted masks in the loss (the channels built from an instance mask, the pairs that
carry them, their flip, the loss's use of them, the refusals, a short training run)."""
from __future__ import annotations

import numpy as np
import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.errors import DatasetError
from sfmbench.models.sfmnet import losses as L
from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.data import SequencePairs, augment_pair, instance_channels
from sfmbench.models.sfmnet.toy_scene import toy_street

H, W = 32, 96


def _with_instances(seq):
    """The toy street with a made-up moving instance 4 on a block of every frame and instance 9
    on a smaller one (the street has no instance masks of its own)."""
    import dataclasses

    def mask(frame):
        m = np.zeros(frame.image.shape[:2], np.int32)
        m[8:20, 10:40] = 4
        m[2:6, 60:70] = 9
        m[0, :] = -1  # unlabelled
        return frame.with_(instance_mask=m)

    return dataclasses.replace(seq, frames=[mask(f) for f in seq.frames])


@pytest.fixture(scope="module")
def street():
    return toy_street(4, H, W, seed=5)


def test_instance_channels_known_values():
    ids = np.array([[0, 3, 3, -1],
                    [5, 5, 0, 7],
                    [0, 0, 7, 7]], np.int32)
    two = instance_channels(ids, 2, 4, 3)
    np.testing.assert_array_equal(two[0], ids == 3)               # the lowest id first
    np.testing.assert_array_equal(two[1], (ids == 5) | (ids == 7))  # the rest merged into the last
    three = instance_channels(ids, 3, 4, 3)
    np.testing.assert_array_equal(three[2], ids == 7)
    four = instance_channels(ids, 4, 4, 3)
    assert four.dtype == np.float32 and four.shape == (4, 3, 4) and not four[3].any()  # no fourth object
    # nearest-neighbour down-sampling of 2x2 blocks keeps each block's id
    big = np.kron(ids, np.ones((2, 2), np.int32))
    np.testing.assert_array_equal(instance_channels(big, 3, 4, 3), three)
    assert not instance_channels(np.zeros((3, 4), np.int32), 2, 4, 3).any()  # all static
    with pytest.raises(ValueError, match="k >= 1"):
        instance_channels(ids, 0, 4, 3)
    with pytest.raises(ValueError, match="HxW"):
        instance_channels(ids[None], 2, 4, 3)


def test_pairs_carry_frame_t_masks_and_flip_them(street):
    seq = _with_instances(street)
    ds = SequencePairs([seq], H, W, masks_k=3)
    assert len(ds) == len(seq.frames) - 1
    masks = ds[0]["masks_t"]
    assert masks.shape == (3, H, W)
    assert float(masks[0].sum()) == 12 * 30 and float(masks[1].sum()) == 4 * 10 and float(masks[2].sum()) == 0
    assert "masks_t" not in SequencePairs([seq], H, W)[0]
    flipped = augment_pair(ds[0], stereo=False, generator=torch.Generator().manual_seed(helpers.flipping_seed()))
    torch.testing.assert_close(flipped["masks_t"], torch.flip(masks, dims=[-1]), rtol=0, atol=0)
    with pytest.raises(DatasetError, match="instance mask"):
        SequencePairs([street], H, W, masks_k=3)


def test_the_motion_net_uses_the_given_masks_for_its_output_and_its_pooling(street):
    from sfmbench.models.sfmnet.networks import SfMNet, mask_pooled

    torch.manual_seed(0)
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, object_masks_gt=True,
                      object_motion_head="mask_pooled")
    net = SfMNet(cfg).double()
    torch.nn.init.normal_(net.motion.object_motion_map.weight)  # per-pixel motions that vary over the image
    batch = {k: v.unsqueeze(0).double() for k, v in SequencePairs([_with_instances(street)], H, W, masks_k=3)[0].items()}
    pair = torch.cat([batch["image_t"], batch["image_t1"]], dim=1)
    given = batch["masks_t"]
    out = net.motion(pair, batch["intr_n"], 0, given)
    torch.testing.assert_close(out.masks, given, rtol=0, atol=0)
    # the object translations are the per-pixel estimates pooled under the given masks
    _, feats = net.motion.trunk(pair - 0.5)
    per_pixel = net.motion.object_motion_map(feats[0]).view(1, 3, 7, H, W)
    expected = cfg.object_translation_scale * mask_pooled(per_pixel, given)[..., 3:6]
    torch.testing.assert_close(out.obj_trans, expected, rtol=1e-9, atol=1e-12)
    assert not torch.allclose(net.motion(pair, batch["intr_n"], 0).obj_trans, out.obj_trans)  # the predicted masks pool otherwise
    # every parameter stays in the graph of the loss (DistributedDataParallel needs a gradient for
    # each), the mask head's too
    train_cfg = make_config("cpu_small", "seq_masks", height=H, width=W, object_masks_gt=True,
                            object_motion_head="mask_pooled", min_reprojection=False)
    depths, motion, _, _ = net(batch["image_t"], batch["image_t1"], batch["intr_n"], 0, masks_t=given)
    torch.testing.assert_close(motion.masks, given, rtol=0, atol=0)
    total, _, _ = L.sfmnet_losses(train_cfg, batch, depths, motion)
    total.backward()
    assert [n for n, p in net.named_parameters() if p.grad is None] == []
    # the pair (t-1, t) in time order keeps its own masks (on frame t-1's pixels)
    _, _, _, motion_prev = net(batch["image_t"], batch["image_t1"], batch["intr_n"], 0, image_tm1=batch["image_t"],
                               masks_t=given)
    assert not torch.equal(motion_prev.masks, given)
    with pytest.raises(ValueError, match="masks must be"):
        net.motion(pair, batch["intr_n"], 0, given[:, :2])


def test_configuration_refusals_and_a_short_run_that_names_the_supervision(street, tmp_path):
    from sfmbench.models.sfmnet.method import SfMNetSeqMasks
    from sfmbench.models.sfmnet.train import read_checkpoint, train
    from sfmbench.types import Supervision

    for variant in ("seq_nomasks", "stereo"):
        with pytest.raises(ValueError, match="object_masks_gt"):
            make_config("cpu_small", variant, object_masks_gt=True)
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, object_masks_gt=True, batch_size=2,
                      object_motion_head="mask_pooled")
    ckpt = read_checkpoint(train(cfg, [_with_instances(street)], tmp_path / "gt", seed=0, steps=2, progress=False))
    assert '"object_masks_gt": true' in ckpt["config_json"]
    assert all(np.isfinite(v) for v in ckpt["history"]["photometric"])
    with pytest.raises(DatasetError, match="instance mask"):
        train(cfg, [street], tmp_path / "none", seed=0, steps=1, progress=False)
    method = SfMNetSeqMasks(overrides={"object_masks_gt": True})
    assert method.supervision == frozenset({Supervision.MASKS})


def test_moving_pixels_gt_dropped_leaves_the_photometric_term_at_every_scale(street):
    """The ``moving_pixels_gt_dropped`` diagnostic: the true moving pixels of frame t (a known
    block here) leave the photometric term; the coarser scale drops each pixel that pools any."""
    import dataclasses

    import torch.nn.functional as F

    sample = SequencePairs([_with_instances(street)], H, W, masks_k=1)[0]
    batch = {k: v.unsqueeze(0).double() for k, v in sample.items()}
    assert float(batch["masks_t"].sum()) == 12 * 30 + 4 * 10  # both instances in the one channel
    depth = batch["depth_t"]
    motion = helpers.camera_motion(batch["cam1_from_cam0"], H, W)
    plain = make_config("cpu_small", "seq_nomasks", height=H, width=W, min_reprojection=False, multi_scale=False)
    drop = dataclasses.replace(plain, moving_pixels_gt_dropped=True)
    _, t_plain, _ = L.sfmnet_losses(plain, batch, [depth], motion, auto_mask=False)
    _, t_drop, _ = L.sfmnet_losses(drop, batch, [depth], motion, auto_mask=False)
    err, valid = helpers.pooled_photometric(batch, depth, plain, motion, 1)
    static = 1.0 - batch["masks_t"]
    assert abs(t_plain["photometric"] - float(L.masked_mean(err, valid))) < 1e-12
    expected = float(L.masked_mean(err, valid * static))
    assert abs(t_drop["photometric"] - expected) < 1e-12 and abs(expected - t_plain["photometric"]) > 1e-5
    # with auto-masking too, both masks apply
    ident = L.photometric_error(batch["image_t"], batch["image_t1"], plain.ssim, plain.ssim_alpha)
    kept = valid * (err < ident + L.AUTO_MASK_TIE_BREAK).to(err.dtype)
    _, t_auto, _ = L.sfmnet_losses(drop, batch, [depth], motion, auto_mask=True)
    assert abs(t_auto["photometric"] - float(L.masked_mean(err, kept * static))) < 1e-12
    # scale 1: a 2 x 2 pixel is dropped where any of its four pixels moves (rows 1-2 of instance 9: 2..5 -> 1..2)
    pooled = L.moving_gt_at(batch, (H // 2, W // 2))
    assert pooled.shape == (1, 1, H // 2, W // 2) and float(pooled.sum()) == 6 * 15 + 2 * 5
    # the instances in channels of their own (object_masks_gt's layout) merge to the same pixels
    split = SequencePairs([_with_instances(street)], H, W, masks_k=2)[0]["masks_t"].unsqueeze(0).double()
    assert split.shape[1] == 2 and float(split[0, 1].sum()) == 4 * 10
    for hw in ((H, W), (H // 2, W // 2)):
        torch.testing.assert_close(L.moving_gt_at({"masks_t": split}, hw), L.moving_gt_at(batch, hw), rtol=0, atol=0)
    two = [F.avg_pool2d(depth, 2)]
    multi = dataclasses.replace(drop, multi_scale=True, num_scales=2)
    _, t_m, _ = L.sfmnet_losses(multi, batch, [depth, *two], motion, auto_mask=False)
    err1, valid1 = helpers.pooled_photometric(batch, two[0], plain, motion, 2)
    scale1 = float(L.masked_mean(err1, valid1 * (1.0 - pooled)))
    assert abs(t_m["photometric"] - (expected + scale1) / 2) < 1e-12
    # refusals: a batch without masks, a stereo configuration
    with pytest.raises(ValueError, match="masks_t"):
        L.sfmnet_losses(drop, {k: v for k, v in batch.items() if k != "masks_t"}, [depth], motion)
    with pytest.raises(ValueError, match="moving_pixels_gt_dropped"):
        make_config("cpu_small", "stereo", moving_pixels_gt_dropped=True)


def test_moving_pixels_gt_dropped_trains_on_frames_with_instances_and_names_the_supervision(street, tmp_path):
    from sfmbench.models.sfmnet.method import SfMNetSeqNoMasks
    from sfmbench.models.sfmnet.train import read_checkpoint, train
    from sfmbench.types import Supervision

    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W, moving_pixels_gt_dropped=True, batch_size=2)
    ckpt = read_checkpoint(train(cfg, [_with_instances(street)], tmp_path / "drop", seed=0, steps=2, progress=False))
    assert '"moving_pixels_gt_dropped": true' in ckpt["config_json"]
    assert all(np.isfinite(v) for v in ckpt["history"]["photometric"])
    with pytest.raises(DatasetError, match="moving_pixels_gt_dropped"):
        train(cfg, [street], tmp_path / "none", seed=0, steps=1, progress=False)
    assert SfMNetSeqNoMasks(overrides={"moving_pixels_gt_dropped": True}).supervision == frozenset({Supervision.MASKS})
    assert SfMNetSeqNoMasks().supervision == frozenset({Supervision.NONE})
