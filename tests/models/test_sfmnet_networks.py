"""SfM-Net network shapes, initial outputs and head behaviour."""
from __future__ import annotations

import pytest
import torch

from sfmbench.models.sfmnet import geometry as G
from sfmbench.models.sfmnet.config import (DepthHead, config_from_dict, config_to_dict, make_config)
from sfmbench.models.sfmnet.networks import DepthOutput, MotionNet, SfMNet, StructureNet, normalized_depth

H, W = 32, 96


def test_structure_scales_and_initial_depth():
    cfg = make_config("cpu_small", "stereo", height=H, width=W)
    net = SfMNet(cfg).eval()
    with torch.no_grad():
        depths = net.structure(torch.rand(2, 3, H, W))
    assert [tuple(d.shape) for d in depths] == [(2, 1, H // 2**s, W // 2**s) for s in range(cfg.num_scales)]
    # sigmoid-disparity head starts near init_depth_m everywhere (tiny weights, bias set)
    assert float((depths[0] - cfg.init_depth_m).abs().max()) < 0.5
    assert net.motion is None


def test_depth_heads_ranges():
    cfg = make_config("cpu_small", "stereo", height=H, width=W)
    head = DepthOutput(4, cfg)
    with torch.no_grad():
        head.conv.bias.fill_(1e4)
        assert float(head(torch.zeros(1, 4, 2, 2)).min()) == pytest.approx(cfg.min_depth_m, rel=1e-4)
        head.conv.bias.fill_(-1e4)
        assert float(head(torch.zeros(1, 4, 2, 2)).max()) == pytest.approx(cfg.max_depth_m, rel=1e-4)
    paper = make_config("paper", "stereo", height=H, width=W, structure_widths=(8, 16, 32, 64, 128),
                        motion_widths=(8, 16, 32, 64, 128))
    assert paper.depth_head is DepthHead.PAPER_RELU
    head = DepthOutput(4, paper)
    with torch.no_grad():
        assert float(head(torch.zeros(1, 4, 2, 2)).min()) == pytest.approx(2.0)  # ReLU(bias 1) + 1
        head.conv.bias.fill_(-5.0)
        assert float(head(torch.zeros(1, 4, 2, 2)).min()) == pytest.approx(1.0)
        head.conv.bias.fill_(500.0)
        assert float(head(torch.zeros(1, 4, 2, 2)).max()) == pytest.approx(100.0)


def test_motion_net_outputs_and_initial_motion():
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W)
    net = MotionNet(cfg)
    intr = G.normalized_intrinsics_tensor(None, 2)
    with torch.no_grad():
        out = net(torch.rand(2, 6, H, W), intr, step=0)
    assert out.masks.shape == (2, cfg.num_masks, H, W)
    assert float(out.masks.min()) >= 0 and float(out.masks.max()) <= 1
    assert out.obj_rot.shape == (2, cfg.num_masks, 3, 3) and out.obj_pivot.shape == (2, cfg.num_masks, 3)
    # zero-initialised motion head: identity rotation, translation = the named prior
    torch.testing.assert_close(out.cam_rot, torch.eye(3).expand(2, 3, 3))
    torch.testing.assert_close(out.cam_trans, torch.tensor(cfg.translation_prior_m).expand(2, 3))
    assert torch.equal(out.cam_pivot, torch.zeros(2, 3))  # camera_pivot off in the CPU preset
    # object pivots are back-projected expected pixels in front of the camera
    coords, in_front = G.project(out.obj_pivot.detach().reshape(2 * cfg.num_masks, 3, 1, 1), intr.repeat_interleave(cfg.num_masks, 0))
    assert bool(in_front.all())
    assert float(coords[:, 0].min()) >= 0 and float(coords[:, 0].max()) <= W - 1
    assert tuple(out.cam1_from_cam0().shape) == (2, 4, 4)


def test_mask_logit_factor_grows_with_step_and_saturates():
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, mask_logit_growth=0.01, mask_logit_max=3.0)
    net = MotionNet(cfg)
    assert net.mask_logit_factor(0) == 1.0
    assert net.mask_logit_factor(100) == pytest.approx(2.0)
    assert net.mask_logit_factor(10**6) == 3.0
    pair, intr = torch.rand(1, 6, H, W), G.normalized_intrinsics_tensor(None, 1)
    with torch.no_grad():
        early, late = net(pair, intr, step=0).masks, net(pair, intr, step=10**6).masks
    assert float((late - 0.5).abs().mean()) > float((early - 0.5).abs().mean())


def test_sines_clamped():
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W, rotation_scale=1.0)
    net = MotionNet(cfg)
    with torch.no_grad():
        net.motion_head.bias.fill_(50.0)
    out = net(torch.rand(1, 6, H, W), G.normalized_intrinsics_tensor(None, 1))
    assert float(out.cam_sines.max()) == 1.0
    eye = torch.eye(3)
    torch.testing.assert_close(out.cam_rot[0] @ out.cam_rot[0].T, eye, atol=1e-4, rtol=0)


def test_config_round_trip_and_validation():
    for preset in ("cpu_small", "paper"):
        for variant in ("stereo", "seq_masks", "seq_nomasks"):
            for mode in ("self", "depth", "egomotion"):
                cfg = make_config(preset, variant, mode)
                assert config_from_dict(config_to_dict(cfg)) == cfg
    assert make_config(mode="depth").weights.depth_sup > 0 and make_config(mode="egomotion").weights.egomotion_sup > 0
    with pytest.raises(ValueError, match="divisible"):
        make_config(height=30, width=96)
    with pytest.raises(ValueError, match="mode"):
        make_config(mode="magic")
    with pytest.raises(ValueError, match="preset"):
        make_config("huge")
    # a configuration of an older sfmbench (an option that is no longer a field) names it and the tag
    old = config_to_dict(make_config("cpu_small", "seq_masks"))
    with pytest.raises(ValueError, match=r"frame_stride.*research-record-2026-12"):
        config_from_dict({**old, "frame_stride": 1})
    with pytest.raises(ValueError, match=r"weights\.contact_prior"):
        config_from_dict({**old, "weights": {**old["weights"], "contact_prior": 0.0}})


def test_street_translation_prior_has_the_sign_of_forward_driving():
    """cam1_from_cam0 of a forward-driving camera has negative z translation; the prior must too."""
    from sfmbench.models.sfmnet.config import STREET_TRANSLATION_PRIOR_M
    from sfmbench.models.sfmnet.data import SequencePairs
    from sfmbench.models.sfmnet.toy_scene import FORWARD_M, toy_street

    gt = SequencePairs([toy_street(2, H, W)], H, W)[0]["cam1_from_cam0"]
    assert float(gt[2, 3]) == pytest.approx(-FORWARD_M, abs=1e-6)
    assert STREET_TRANSLATION_PRIOR_M[2] < 0
    assert make_config("cpu_small", "seq_masks").translation_prior_m == STREET_TRANSLATION_PRIOR_M
    assert make_config("cpu_small", "stereo").translation_prior_m == (0.0, 0.0, 0.0)


def test_motion_features_depend_on_the_input_at_initialisation():
    """Without batch norm, PyTorch's default init left pooled features constant to ~1e-6 across
    inputs, so the predicted motion never depended on the pair; He init keeps a signal."""
    torch.manual_seed(0)
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W, pose_net="unet_fc")
    assert not cfg.motion_batchnorm
    net = MotionNet(cfg)
    with torch.no_grad():
        bottom, _ = net.trunk(torch.rand(4, 6, H, W) - 0.5)
        feats = net.fc(bottom.mean(dim=(2, 3)))
    assert float(feats.std(0).mean()) > 1e-4


def test_the_corr_pose_encoder_depends_on_the_pair_and_starts_at_the_prior():
    torch.manual_seed(0)
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, pose_net="corr_encoder")
    net = MotionNet(cfg)
    assert net.fc is None and net.pose_encoder is not None
    pair = torch.rand(4, 6, H, W)
    with torch.no_grad():
        feats = net.pose_encoder(pair - 0.5)
        out = net(pair, G.normalized_intrinsics_tensor(None, 4), step=0)
    # two stride-2 layers to 8x24 before the volume, four after: 1x2 (padding keeps at least one cell)
    assert feats.shape == (4, cfg.corr_pose_widths[-1], 1, 2)
    assert float(feats.std(0).mean()) > 1e-4  # the features depend on the pair
    torch.testing.assert_close(out.cam_rot, torch.eye(3).expand(4, 3, 3))
    torch.testing.assert_close(out.cam_trans, torch.tensor(cfg.translation_prior_m).expand(4, 3))
    assert out.obj_rot.shape == (4, cfg.num_masks, 3, 3)
    with pytest.raises(ValueError, match=r"\(B, 6, H, W\)"):
        net(torch.rand(1, 3, H, W), G.normalized_intrinsics_tensor(None, 1))
    with pytest.raises(ValueError, match=r"\(B, 6, H, W\)"):  # the encoder checks its own input too
        net.pose_encoder(torch.rand(1, 3, H, W))


def test_pose_net_of_the_presets_and_its_errors():
    # the CPU preset's sequence variants take the correlation encoder, the paper's its FC head
    assert make_config("cpu_small", "seq_masks").pose_net == make_config("cpu_small", "seq_nomasks").pose_net == "corr_encoder"
    assert make_config("paper", "seq_masks").pose_net == "unet_fc"
    with pytest.raises(ValueError, match="pose_net"):
        make_config("cpu_small", "seq_masks", pose_net="resnet")
    with pytest.raises(ValueError, match="corr_max_disp"):
        make_config("cpu_small", "seq_nomasks", corr_max_disp=-1)
    cfg = make_config("cpu_small", "seq_nomasks", corr_pose_widths=(32, 64))
    assert config_from_dict(config_to_dict(cfg)) == cfg  # tuples survive the JSON-ready dict


def test_seq_nomasks_with_an_own_pose_encoder_builds_no_unused_trunk():
    """Nothing reads the motion U-Net without masks, camera pivot or FC pose head: not built."""
    nomasks = MotionNet(make_config("cpu_small", "seq_nomasks", height=H, width=W, pose_net="corr_encoder"))
    assert nomasks.trunk is None and nomasks.pivot_heat is None and nomasks.mask_head is None
    with torch.no_grad():
        out = nomasks(torch.rand(2, 6, H, W), G.normalized_intrinsics_tensor(None, 2), step=0)
    assert out.masks.shape == (2, 0, H, W) and out.obj_rot.shape == (2, 0, 3, 3)
    assert torch.equal(out.cam_pivot, torch.zeros(2, 3))
    # the trunk is there whenever something reads it
    for variant, over in (("seq_masks", {}), ("seq_nomasks", {"camera_pivot": True}), ("seq_nomasks", {"pose_net": "unet_fc"})):
        assert MotionNet(make_config("cpu_small", variant, height=H, width=W, **over)).trunk is not None, (variant, over)


def test_normalized_disparity_fixes_the_mean_disparity_at_every_scale():
    torch.manual_seed(0)
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W, normalize_disparity=True)
    net = StructureNet(cfg)
    with torch.no_grad():
        for p in net.heads.parameters():
            p.normal_(0.0, 0.5)  # make the raw maps vary across pixels and images
        depths = net(torch.rand(3, 3, H, W))
    assert len(depths) == cfg.scales
    for d in depths:
        assert float(d.std()) > 0.0
        torch.testing.assert_close((1.0 / d).mean(dim=(1, 2, 3)), torch.full((3,), 1.0 / cfg.init_depth_m))


def test_normalized_depth_by_hand():
    # mean disparity (1 + 1/4) / 2 = 0.625 -> x 0.625 x 10
    d = torch.tensor([1.0, 4.0]).view(1, 1, 1, -1)
    out = normalized_depth(d, 10.0)
    torch.testing.assert_close(out, torch.tensor([6.25, 25.0]).view(1, 1, 1, -1))
    # a map and any multiple of it normalise to the same depth (depth is up to scale)
    torch.testing.assert_close(normalized_depth(3.7 * d, 10.0), out)


def test_normalized_depth_is_per_map_checks_its_input_and_has_a_gradient():
    d = torch.stack([torch.tensor([[1.0, 4.0]]), torch.tensor([[30.0, 30.0]])])[:, None]  # (2, 1, 1, 2)
    out = normalized_depth(d, 10.0)
    torch.testing.assert_close(out[1], torch.full((1, 1, 2), 10.0))  # the second map alone sets its scale
    torch.testing.assert_close((1.0 / out).mean(dim=(1, 2, 3)), torch.full((2,), 0.1))
    with pytest.raises(ValueError, match=r"\(B, 1, h, w\)"):
        normalized_depth(d[:, 0], 10.0)
    x = (torch.rand(2, 1, 3, 4, dtype=torch.float64) * 20 + 0.5).requires_grad_()
    assert torch.autograd.gradcheck(lambda y: normalized_depth(y, 10.0), (x,))


def test_test_flip_average_is_the_mean_disparity_of_the_image_and_its_mirror():
    torch.manual_seed(0)
    on = make_config("cpu_small", "stereo", height=H, width=W)
    assert on.test_flip_average and not make_config("paper", "stereo").test_flip_average
    net = StructureNet(on).eval()
    with torch.no_grad():
        for p in net.heads.parameters():
            p.normal_(0.0, 0.5)  # maps that vary across pixels, so the mirror matters
        image = torch.rand(2, 3, H, W)
        plain = net(image)[0]
        mirrored = torch.flip(net(torch.flip(image, dims=[-1]))[0], dims=[-1])
        got = net.test_depth(image)
        net.flip_average = False
        off = net.test_depth(image)
    assert float((plain - mirrored).abs().max()) > 1e-3
    torch.testing.assert_close(1.0 / got, 0.5 * (1.0 / plain + 1.0 / mirrored))
    torch.testing.assert_close(off, plain)


@pytest.mark.parametrize("logit", [-2.0, 0.0])
def test_masks_start_at_the_configured_logit(logit):
    torch.manual_seed(0)
    cfg = make_config("cpu_small", "seq_masks", height=H, width=W, mask_init_logit=logit)
    net = MotionNet(cfg)
    with torch.no_grad():
        net.mask_head.weight.zero_()
        out = net(torch.rand(2, 6, H, W), G.normalized_intrinsics_tensor(None, 2), step=0)
    expected = torch.sigmoid(torch.tensor(logit))  # logit factor 1 at step 0
    torch.testing.assert_close(out.masks, torch.full_like(out.masks, float(expected)))


def test_configuration_refuses_negative_weights_and_a_stereo_term_on_the_stereo_variant():
    with pytest.raises(ValueError, match="smooth_mask"):
        make_config("cpu_small", "seq_masks", weights={"smooth_mask": -0.1})
    with pytest.raises(ValueError, match="photometric_stereo"):
        make_config("cpu_small", "stereo", weights={"photometric_stereo": 1.0})
    assert make_config("cpu_small", "seq_nomasks", weights={"photometric_stereo": 1.0}).weights.photometric_stereo == 1.0
    with pytest.raises(ValueError, match="min_reprojection"):
        make_config("cpu_small", "stereo", min_reprojection=True)


def test_the_cpu_preset_normalises_disparity_exactly_when_nothing_fixes_the_scale():
    """Fixing the mean disparity contradicts a metric scale: on in the fully self-supervised
    sequence variants, off with a stereo pair or a metric supervision term, refused if asked for
    with one of those."""
    for variant in ("seq_masks", "seq_nomasks"):
        assert make_config("cpu_small", variant).normalize_disparity
        assert make_config("cpu_small", variant, weights={"smooth_flow": 1.0}).normalize_disparity  # pixels, no scale
        assert not make_config("cpu_small", variant, normalize_disparity=False).normalize_disparity
        assert not make_config("paper", variant).normalize_disparity
        for mode, weights, term in (("depth", None, "depth_sup"), ("egomotion", None, "egomotion_sup"),
                                    ("self", {"photometric_stereo": 1.0}, "photometric_stereo")):
            assert not make_config("cpu_small", variant, mode, weights=weights).normalize_disparity, (variant, mode)
            with pytest.raises(ValueError, match=term):
                make_config("cpu_small", variant, mode, weights=weights, normalize_disparity=True)
    assert not make_config("cpu_small", "stereo").normalize_disparity
    with pytest.raises(ValueError, match="known baseline"):
        make_config("cpu_small", "stereo", normalize_disparity=True)


def test_which_presets_warp_frame_t_minus_1_auto_mask_and_flip_average():
    for variant in ("seq_masks", "seq_nomasks"):
        cpu, paper = make_config("cpu_small", variant), make_config("paper", variant)
        assert cpu.min_reprojection and cpu.auto_mask and cpu.auto_mask_from_step > 0
        assert not paper.min_reprojection and not paper.auto_mask
    assert not make_config("cpu_small", "stereo").min_reprojection
    assert not make_config("cpu_small", "stereo").auto_mask
    assert all(make_config("cpu_small", v).test_flip_average for v in ("stereo", "seq_masks", "seq_nomasks"))
    assert not any(make_config("paper", v).test_flip_average for v in ("stereo", "seq_masks", "seq_nomasks"))


# --- correlation pose encoder -----------------------------------------------------------------

def test_correlation_of_a_shifted_map_peaks_at_its_shift():
    """f1(y + dy, x + dx) = f0(y, x) with unit-norm features: the (dy, dx) channel is 1 where the
    shifted pixel exists, and every other displacement scores less."""
    from sfmbench.models.sfmnet.networks import correlation

    torch.manual_seed(0)
    f0 = torch.nn.functional.normalize(torch.randn(2, 8, 12, 16, dtype=torch.float64), dim=1)
    dy, dx, d = 1, -2, 3
    f1 = torch.zeros_like(f0)
    f1[..., dy:, :dx] = f0[..., :-dy, -dx:]  # f1[y + 1, x - 2] = f0[y, x]
    c = correlation(f0, f1, d)
    assert c.shape == (2, (2 * d + 1) ** 2, 12, 16)
    k = (dy + d) * (2 * d + 1) + (dx + d)
    interior = (slice(None), slice(0, 12 - dy), slice(-dx, 16))  # pixels whose shifted partner exists
    torch.testing.assert_close(c[:, k][interior], torch.ones(2, 12 - dy, 16 + dx, dtype=torch.float64))
    assert bool((c.argmax(dim=1)[interior] == k).all())


def test_correlation_by_hand_and_its_edges():
    from sfmbench.models.sfmnet.networks import correlation

    f0 = torch.tensor([[[[1.0, 2.0, 3.0]]], [[[0.0, 1.0, 0.0]]]])  # (2, 1, 1, 3)
    f1 = torch.tensor([[[[4.0, 5.0, 6.0]]], [[[1.0, 1.0, 1.0]]]])
    c = correlation(f0, f1, 1)  # 9 channels; rows dy = +-1 fall outside a one-row map: 0
    assert c.shape == (2, 9, 1, 3)
    torch.testing.assert_close(c[0, 4, 0], torch.tensor([4.0, 10.0, 18.0]))  # (0, 0): f0 * f1
    torch.testing.assert_close(c[0, 5, 0], torch.tensor([5.0, 12.0, 0.0]))   # (0, +1): f0(x) f1(x + 1)
    torch.testing.assert_close(c[0, 3, 0], torch.tensor([0.0, 8.0, 15.0]))   # (0, -1): f0(x) f1(x - 1)
    assert float(c[:, [0, 1, 2, 6, 7, 8]].abs().max()) == 0.0
    torch.testing.assert_close(correlation(f0, f1, 0), (f0 * f1).sum(1, keepdim=True))
    with pytest.raises(ValueError, match="one shape"):
        correlation(f0, f1[..., :2], 1)
    with pytest.raises(ValueError, match="max_disp"):
        correlation(f0, f1, -1)


def test_correlation_gradcheck():
    from sfmbench.models.sfmnet.networks import correlation

    torch.manual_seed(0)
    f0 = torch.randn(1, 2, 3, 4, dtype=torch.float64, requires_grad=True)
    f1 = torch.randn(1, 2, 3, 4, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: correlation(a, b, 1), (f0, f1))
