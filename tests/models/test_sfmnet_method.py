"""SfM-Net methods through the registry, and the ``sfmbench train`` CLI on the tiny built-in scenes."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sfmbench.models.base import FitContext
from sfmbench.models.sfmnet.toy_scene import toy_street
from sfmbench.registry import create_model
from sfmbench.types import Capability

H, W = 32, 96
SMALL = {"height": H, "width": W}


@pytest.fixture(scope="module")
def street():
    return [toy_street(3, H, W, seed=s, name=f"toy{s}") for s in range(2)]


@pytest.mark.parametrize("name,k", [("sfmnet_stereo", 0), ("sfmnet_seq_nomasks", 0), ("sfmnet_seq_masks", 3)])
def test_fit_predict_shapes(street, tmp_path, name, k):
    model = create_model(name, profile="smoke", steps=2, overrides=SMALL)
    ctx = FitContext(seed=0, work_dir=str(tmp_path))
    model.fit(street, ctx)
    # predict at another input resolution than training: outputs follow the input frames
    big = toy_street(3, 2 * H, 2 * W, seed=5)
    preds = model.predict(big, ctx)
    assert len(preds) == len(big)
    for i, p in enumerate(preds):
        assert p.depth.shape == (2 * H, 2 * W) and np.all(p.depth > 0)
        last = i == len(big) - 1
        if Capability.POSE in model.capabilities and not last:
            assert p.cam1_from_cam0.shape == (4, 4)
            assert p.flow.shape == (2 * H, 2 * W, 2)
        else:
            assert p.cam1_from_cam0 is None and p.flow is None
        if k and not last:
            assert p.masks.shape == (k, 2 * H, 2 * W)
        else:
            assert p.masks is None
    # fit again with the same config resumes the finished checkpoint (no retraining)
    before = {k: v.clone() for k, v in model.model.state_dict().items()}
    model.fit(street, ctx)
    assert all(torch.equal(before[k], v) for k, v in model.model.state_dict().items())


def test_predicted_masks_use_the_logit_factor_of_the_last_trained_step(street, tmp_path):
    model = create_model("sfmnet_seq_masks", profile="smoke", steps=3, overrides=SMALL)
    ctx = FitContext(seed=0, work_dir=str(tmp_path))
    model.fit(street, ctx)
    net = model.model.motion
    frames = street[0].frames
    pair = torch.cat([model._tensor(frames[0].image), model._tensor(frames[1].image)], 1)
    with torch.no_grad():
        logits = net.mask_head(net.trunk(pair - 0.5)[1][0])
    factor = net.mask_logit_factor(2)  # steps 0, 1, 2 trained
    assert factor == pytest.approx(1.002) and net.mask_logit_factor(10**9) == pytest.approx(5.0)
    expected = torch.sigmoid(logits * factor)[0].numpy()
    got = model.predict(street[0], ctx)[0].masks  # same resolution: the interpolation is the identity
    np.testing.assert_allclose(got, expected, atol=1e-6)
    assert not np.allclose(got, torch.sigmoid(logits * 5.0)[0].numpy(), atol=1e-3)


def test_checkpoint_config_key_and_variant_check(street, tmp_path):
    from sfmbench.errors import InputError, PluginError
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.train import train

    path = train(make_config("cpu_small", "stereo", **SMALL), street, tmp_path / "s", steps=1, progress=False)
    misfit = create_model("sfmnet_stereo", checkpoint=str(path))   # the default resolution, not the checkpoint's
    with pytest.raises(InputError, match="differs in height, width"):
        misfit.fit([], FitContext())
    model = create_model("sfmnet_stereo", checkpoint=str(path), overrides=SMALL)
    assert len(model.config()["checkpoint_sha256"]) == 64
    model.fit([], FitContext())
    assert model.predict(street[0], FitContext())[0].depth.shape == (H, W)
    wrong = create_model("sfmnet_seq_masks", checkpoint=str(path))
    with pytest.raises(InputError, match="variant stereo"):
        wrong.fit([], FitContext())
    with pytest.raises(PluginError, match="not found"):
        create_model("sfmnet_stereo", checkpoint=str(tmp_path / "missing.pt"))
    with pytest.raises(PluginError, match="profile"):
        create_model("sfmnet_stereo", profile="huge")


@pytest.mark.slow
def test_train_cli_on_tiny_builtin_scenes(tmp_path):
    synth = pytest.importorskip("sfmbench.data.synth")
    from sfmbench.cli.main import main

    root = synth.write_all(tmp_path / "data", preset="tiny", seed=0, formats=["kitti_raw"])["kitti_raw"]
    out = tmp_path / "run"
    args = ["train", "--dataset", "kitti_raw", "--data-root", str(root), "--variant", "seq_masks", "--steps", "2",
            "--out", str(out), "--no-progress", "--threads", "2"]
    assert main(args) == 0
    assert (out / "checkpoint.pt").is_file() and (out / "config.json").is_file()
    assert main(args + ["--resume"]) == 0
    stereo = tmp_path / "stereo"
    assert main(["train", "--dataset", "kitti_raw", "--data-root", str(root), "--variant", "stereo", "--steps", "1",
                 "--out", str(stereo), "--no-progress"]) == 0
    assert (stereo / "checkpoint.pt").is_file()
    ms = ["train", "--dataset", "kitti_raw", "--data-root", str(root), "--variant", "seq_masks", "--steps", "1",
          "--out", str(tmp_path / "ms"), "--no-progress", "--stereo-loss", "0.5"]
    assert main(ms) == 0
    assert json.loads((tmp_path / "ms" / "config.json").read_text())["config"]["weights"]["photometric_stereo"] == 0.5
    assert main(ms[:6] + ["stereo"] + ms[7:]) == 2  # the stereo variant has no temporal pair to add it to
    assert main(ms[:-1] + ["-1"]) == 2  # a negative weight
    assert main(["train", "--dataset", "kitti_raw", "--data-root", str(tmp_path / "nowhere"), "--variant", "stereo",
                 "--out", str(out)]) == 2


def test_the_supervision_names_the_stereo_pairs_in_the_loss():
    from sfmbench.types import Supervision

    plain = create_model("sfmnet_seq_masks", profile="smoke", steps=2, overrides=SMALL)
    assert plain.supervision == frozenset({Supervision.NONE})
    ms = create_model("sfmnet_seq_nomasks", profile="smoke", overrides={**SMALL, "weights": {"photometric_stereo": 1.0}})
    assert ms.supervision == frozenset({Supervision.STEREO})  # right frames in the loss are named
    depth = create_model("sfmnet_seq_nomasks", profile="smoke", mode="depth", overrides=SMALL)
    assert depth.supervision == frozenset({Supervision.DEPTH})
    assert create_model("sfmnet_stereo", profile="smoke").supervision == frozenset({Supervision.STEREO})


def test_depth_rows_say_flip_averaged_exactly_when_their_model_averages():
    """The suites' notes are hand-written: they must follow the preset (test_flip_average)."""
    from sfmbench.suites.presets import SUITES
    from sfmbench.suites.spec import Task

    checked = 0
    for suite in SUITES.values():
        if suite.task is not Task.DEPTH:
            continue
        for spec in suite.methods:
            if not spec.model.startswith("sfmnet_"):
                continue
            config = {**dict(spec.config), **dict(spec.profile_config.get("default", {})), "profile": "default"}
            method = create_model(spec.model, **config)
            assert ("flip-averaged" in spec.note) == method.net_config.test_flip_average, (suite.name, spec.variant)
            checked += 1
    assert checked >= 5
