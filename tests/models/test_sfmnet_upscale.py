"""The ``photometric_upscale`` option: images kept above the networks' resolution for the finest
photometric term (known values of the up-sampling and pooling, the datasets' shapes, the floor
with true geometry, the configuration's refusals, a short training run)."""
from __future__ import annotations

import numpy as np
import pytest
import sfmbench_test_sfmnet as helpers
import torch

from sfmbench.models.sfmnet import losses as L
from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.data import SequencePairs, augment_pair, pooled_images
from sfmbench.models.sfmnet.toy_scene import toy_street

H, W = 32, 96


@pytest.fixture(scope="module")
def street_2x():
    """A toy street rendered at twice the networks' resolution."""
    return toy_street(3, 2 * H, 2 * W, seed=3)


def test_upsample_depth_is_bilinear_in_disparity():
    const = torch.full((1, 1, 3, 4), 5.0, dtype=torch.float64)
    up = L.upsample_depth(const, 2)
    assert up.shape == (1, 1, 6, 8) and torch.allclose(up, torch.full_like(up, 5.0))
    assert L.upsample_depth(const, 1) is const
    # disparity 0.1 + 0.02 x (x: column at the low resolution); pixel centres aligned: output
    # column X samples x = (X + 0.5) / 2 - 0.5, exact away from the clamped border columns
    x = torch.arange(4, dtype=torch.float64)
    depth = (1.0 / (0.1 + 0.02 * x)).expand(1, 1, 3, 4)
    disp_up = 1.0 / L.upsample_depth(depth, 2)
    cols = torch.arange(1, 7, dtype=torch.float64)
    expected = 0.1 + 0.02 * ((cols + 0.5) / 2 - 0.5)
    torch.testing.assert_close(disp_up[0, 0, :, 1:7], expected.expand(6, 6))
    torch.testing.assert_close(disp_up[0, 0, :, 0], torch.full((6,), 0.1, dtype=torch.float64))  # clamped
    for bad in (0, True, 1.5):
        with pytest.raises(ValueError, match="factor"):
            L.upsample_depth(const, bad)
    d = (torch.rand(1, 1, 3, 4, dtype=torch.float64) + 1.0).requires_grad_()
    assert torch.autograd.gradcheck(lambda t: L.upsample_depth(t, 2), (d,))


def test_pooled_images_average_the_images_and_keep_the_rest():
    img = torch.arange(16, dtype=torch.float64).view(1, 1, 4, 4).expand(1, 3, 4, 4)
    depth = torch.ones(1, 1, 2, 2)
    batch = {"image_t": img, "image_tm1": img + 1, "depth_t": depth}
    out = pooled_images(batch, 2)
    # 2x2 blocks of 0..15 row-major: means 2.5, 4.5, 10.5, 12.5
    torch.testing.assert_close(out["image_t"][0, 0], torch.tensor([[2.5, 4.5], [10.5, 12.5]], dtype=torch.float64))
    torch.testing.assert_close(out["image_tm1"], out["image_t"] + 1)
    assert out["depth_t"] is depth and batch["image_t"] is img  # a new dict; the rest untouched
    assert pooled_images(batch, 1) is batch
    with pytest.raises(ValueError, match="image_t"):
        pooled_images({"image_t": torch.zeros(1, 3, 5, 4)}, 2)


def test_upscaled_dataset_keeps_images_at_the_multiple_and_the_rest_at_the_input_resolution(street_2x):
    plain = SequencePairs([street_2x], H, W, with_prev=True)
    up = SequencePairs([street_2x], H, W, with_prev=True, upscale=2)
    a, b = plain[1], up[1]
    for key in ("image_t", "image_t1", "image_tm1"):
        assert b[key].shape == (3, 2 * H, 2 * W) and a[key].shape == (3, H, W)
        # pooled by 2 they are the input-resolution images (area down-sampling), up to uint8 rounding
        pooled = torch.nn.functional.avg_pool2d(b[key][None], 2)[0]
        assert float((pooled - a[key]).abs().max()) <= 1.0 / 255 + 1e-6, key
    for key in ("depth_t", "flow", "intr_n", "cam1_from_cam0"):
        torch.testing.assert_close(b[key], a[key], equal_nan=True)
    # the flip augmentation mirrors the principal point at the input resolution either way
    flips = helpers.flipping_seed()
    flipped_up, flipped = (augment_pair(x, False, torch.Generator().manual_seed(flips)) for x in (b, a))
    torch.testing.assert_close(flipped["depth_t"], torch.flip(a["depth_t"], dims=[-1]))  # the seed does flip
    torch.testing.assert_close(flipped_up["intr_n"], flipped["intr_n"])
    with pytest.raises(ValueError, match="upscale"):
        SequencePairs([street_2x], H, W, upscale=0)


def test_upscaled_photometric_term_reaches_the_floor_with_true_geometry(street_2x):
    up = SequencePairs([street_2x], H, W, upscale=2)
    batch = {k: v.unsqueeze(0).double() for k, v in up[0].items()}
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W, photometric_upscale=2, multi_scale=False,
                      min_reprojection=False, auto_mask=False, weights={"smooth_disp_edge": 0.0})
    cam = helpers.camera_motion(batch["cam1_from_cam0"], H, W)
    true = L.sfmnet_losses(cfg, batch, [batch["depth_t"]], cam)[1]["photometric"]
    wrong = min(L.sfmnet_losses(cfg, batch, [batch["depth_t"] * f], cam)[1]["photometric"] for f in (0.5, 2.0))
    assert true < 0.05 and true < 0.5 * wrong, (true, wrong)
    # the geometry it returns is the upscaled one
    assert L.sfmnet_losses(cfg, batch, [batch["depth_t"]], cam)[2].flow.shape == (1, 2, 2 * H, 2 * W)
    # with every scale: the coarser terms use the images pooled to their scale
    multi = make_config("cpu_small", "seq_nomasks", height=H, width=W, photometric_upscale=2, min_reprojection=False,
                        auto_mask=False)
    pyramid = [torch.nn.functional.avg_pool2d(batch["depth_t"], 2 ** s) if s else batch["depth_t"] for s in range(multi.scales)]
    total, terms, _ = L.sfmnet_losses(multi, batch, pyramid, cam)
    assert np.isfinite(float(total)) and set(terms) == {"photometric", "smooth_disp_edge"}
    # images at the input resolution are refused
    plain = {k: v.unsqueeze(0).double() for k, v in SequencePairs([street_2x], H, W)[0].items()}
    with pytest.raises(ValueError, match="photometric_upscale=2"):
        L.sfmnet_losses(cfg, plain, [plain["depth_t"]], cam)


def test_configuration_refuses_a_bad_factor_and_the_terms_at_the_input_resolution():
    for bad in (0, True, 1.5):
        with pytest.raises(ValueError, match="photometric_upscale"):
            make_config("cpu_small", "seq_nomasks", photometric_upscale=bad)
    for term in ("fb_consistency", "flow_sup", "smooth_flow"):
        with pytest.raises(ValueError, match=term):
            make_config("cpu_small", "seq_nomasks", photometric_upscale=2, weights={term: 0.1})
    assert make_config("cpu_small", "seq_nomasks").photometric_upscale == 1


def test_training_with_upscaled_images_runs_and_records_the_option(street_2x, tmp_path):
    from sfmbench.models.sfmnet.train import read_checkpoint, train

    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, photometric_upscale=2, batch_size=2)
    ckpt = read_checkpoint(train(cfg, [street_2x], tmp_path / "up", seed=0, steps=2, progress=False))
    assert '"photometric_upscale": 2' in ckpt["config_json"]
    assert all(np.isfinite(v) for v in ckpt["history"]["photometric"])
