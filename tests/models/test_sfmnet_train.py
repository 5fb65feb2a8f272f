"""SfM-Net training: it learns (photometric loss, supervised depth), is deterministic, resumes
exactly, and trains with DDP on 2 CPU processes with identical weights on both ranks."""
from __future__ import annotations

import os
import socket

import numpy as np
import pytest
import torch

from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.data import StereoPairs
from sfmbench.models.sfmnet.losses import sfmnet_losses
from sfmbench.models.sfmnet.toy_scene import toy_street
from sfmbench.models.sfmnet.train import load_model, read_checkpoint, train, train_model

H, W = 32, 96
LEARN_STEPS = 300
# After LEARN_STEPS of log-depth supervision abs_rel must be below this fraction of the
# constant (median) predictor's; measured 0.146 vs 0.380 (0.38x) when written.
SUPERVISED_VS_CONSTANT = 0.6
# Self-supervised stereo: the photometric loss must fall below this fraction of its initial value
# (measured 0.142 -> 0.047).
PHOTOMETRIC_DROP = 0.6


@pytest.fixture(scope="module")
def street():
    return [toy_street(4, H, W, seed=s, name=f"toy{s}") for s in range(2)]


@pytest.fixture(autouse=True)
def _threads():
    old = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(old)


def _cfg(variant="stereo", mode="self", **kw):
    return make_config("cpu_small", variant, mode, height=H, width=W, **kw)


def _evaluate(path, seqs):
    model, cfg, _ = load_model(path)
    ds = StereoPairs(seqs, H, W)
    batch = {k: torch.stack([ds[i][k] for i in range(len(ds))]) for k in ds[0]}
    with torch.no_grad():
        depths = model.structure(batch["image_t"])
        _, terms, _ = sfmnet_losses(cfg, batch, depths, None)
    gt, pred = batch["depth_t"], depths[0]
    valid = gt > 0
    abs_rel = float(((pred - gt).abs() / gt)[valid].mean())
    const = gt[valid].median()
    const_abs_rel = float(((const - gt).abs() / gt)[valid].mean())
    return terms["photometric"], abs_rel, const_abs_rel


def test_short_run_lowers_photometric_loss(street, tmp_path):
    init = train(_cfg(), street, tmp_path / "init", steps=0, progress=False)
    trained = train(_cfg(), street, tmp_path / "run", steps=LEARN_STEPS, progress=False)
    photo0, _, _ = _evaluate(init, street)
    photo1, _, _ = _evaluate(trained, street)
    assert photo1 < PHOTOMETRIC_DROP * photo0, (photo0, photo1)
    assert (tmp_path / "run" / "loss_curve.png").stat().st_size > 1000
    assert (tmp_path / "run" / "config.json").is_file()


def test_depth_supervision_beats_constant_depth(street, tmp_path):
    path = train(_cfg(mode="depth"), street, tmp_path / "sup", steps=LEARN_STEPS, progress=False)
    _, abs_rel, const_abs_rel = _evaluate(path, street)
    assert abs_rel < SUPERVISED_VS_CONSTANT * const_abs_rel, (abs_rel, const_abs_rel)


@pytest.mark.parametrize("variant, min_reprojection", [("seq_masks", False), ("stereo", False),
                                                       ("seq_masks", True)])
def test_deterministic_for_a_seed(street, tmp_path, variant, min_reprojection):
    cfg = _cfg(variant, min_reprojection=min_reprojection)
    a = read_checkpoint(train(cfg, street, tmp_path / "a", seed=3, steps=3, progress=False))
    b = read_checkpoint(train(cfg, street, tmp_path / "b", seed=3, steps=3, progress=False))
    c = read_checkpoint(train(cfg, street, tmp_path / "c", seed=4, steps=3, progress=False))
    assert "photometric" in a["history"] and all(np.isfinite(a["history"]["total"]))
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert any(not torch.equal(a["model"][k], c["model"][k]) for k in a["model"] if a["model"][k].is_floating_point())


def test_checkpoint_resume_equals_uninterrupted(street, tmp_path):
    # a constant learning rate: the step decay depends on the run's total steps, so a 3-step
    # run is not the first half of a 6-step one (an interrupted 6-step run resumes exactly)
    cfg = _cfg("seq_nomasks", lr_decay_at=0.0)
    full = read_checkpoint(train(cfg, street, tmp_path / "full", seed=1, steps=6, progress=False))
    train(cfg, street, tmp_path / "part", seed=1, steps=3, progress=False)
    resumed = read_checkpoint(train(cfg, street, tmp_path / "part", seed=1, steps=6, resume=True, progress=False))
    assert resumed["step"] == 6 and len(resumed["history"]["total"]) == 6
    for k in full["model"]:
        assert torch.allclose(full["model"][k].double(), resumed["model"][k].double(), atol=1e-6, rtol=0), k
    np.testing.assert_allclose(full["history"]["total"], resumed["history"]["total"], rtol=1e-5)
    # a checkpoint of another configuration is refused
    from sfmbench.errors import InputError

    with pytest.raises(InputError, match="another configuration"):
        train(_cfg("seq_nomasks", lr=5e-4), street, tmp_path / "part", seed=1, steps=8, resume=True, progress=False)


def test_checkpoint_is_weights_only_loadable(street, tmp_path):
    path = train(_cfg(), street, tmp_path / "w", steps=1, progress=False)
    ckpt = torch.load(path, weights_only=True)
    assert ckpt["format"].startswith("sfmbench.sfmnet") and ckpt["step"] == 1
    assert '"variant": "stereo"' in ckpt["config_json"]


#: The `_cfg()` stereo fit on `street`, seed 3, 5 steps, as recorded with the code before its
#: first steps were timed (commit e34eb8b): every step's loss and the trained weights' L2 norm.
#: Timing the first steps and asking whether to go on must not change what training computes;
#: record anew only where training is meant to change (SFMNET_CODE_VERSION).
KNOWN_LOSSES = [0.14854301512241364, 0.14188021421432495, 0.13711072504520416, 0.13842156529426575,
                0.1346726417541504]
KNOWN_NORM = 33.11906892015493


def _norm(ckpt) -> float:
    return float(torch.sqrt(sum((v.double() ** 2).sum() for v in ckpt["model"].values() if v.is_floating_point())))


def test_a_confirmed_fit_trains_the_weights_of_one_never_asked(street, tmp_path):
    from sfmbench.longwork import TIMED_STEPS, estimate_line

    asked, said = [], []
    yes = lambda est: asked.append(est) or True  # noqa: E731
    a = read_checkpoint(train(_cfg(), street, tmp_path / "a", seed=3, steps=5, progress=False, confirm=yes,
                              log=said.append))
    b = read_checkpoint(train(_cfg(), street, tmp_path / "b", seed=3, steps=5, progress=False, log=lambda m: None))
    [est] = asked
    assert (est.label, est.steps, est.done, est.device) == ("sfmnet stereo", 5, TIMED_STEPS, "cpu") and est.s_per_step > 0
    assert said[0] == estimate_line(est)
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    np.testing.assert_allclose(a["history"]["total"], KNOWN_LOSSES, rtol=1e-5)
    assert _norm(a) == pytest.approx(KNOWN_NORM, rel=1e-7)
    # resumed, the estimate counts the steps left
    train(_cfg(), street, tmp_path / "r", seed=3, steps=2, progress=False, log=lambda m: None)
    train(_cfg(), street, tmp_path / "r", seed=3, steps=8, resume=True, progress=False, confirm=yes, log=lambda m: None)
    assert (asked[-1].steps, asked[-1].done) == (8, 2 + TIMED_STEPS)


def test_a_fit_not_confirmed_stops_after_the_timed_steps_and_saves_nothing(street, tmp_path):
    from sfmbench.longwork import TIMED_STEPS, RunDeclined

    asked = []
    no = lambda est: asked.append(est) and False  # noqa: E731
    with pytest.raises(RunDeclined, match="not confirmed"):
        train(_cfg(), street, tmp_path / "no", steps=50, progress=False, confirm=no, log=lambda m: None)
    assert [e.done for e in asked] == [TIMED_STEPS]
    assert not (tmp_path / "no" / "checkpoint.pt").exists()


def test_progress_without_a_terminal_is_no_bar(street, tmp_path, capfd):
    train(_cfg(), street, tmp_path / "p", steps=5, progress=True)
    err = capfd.readouterr().err
    assert "sfmnet stereo: 5 steps at " in err and "s/step" in err
    assert "it/s" not in err and "\r" not in err   # the tqdm bar is for terminals


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


DDP_VARIANTS = ("seq_masks", "seq_nomasks", "stereo")


def _ddp_worker(rank: int, world: int, port: int, out: str) -> None:
    import torch.distributed as dist

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world)
    seqs = [toy_street(4, H, W, seed=s, name=f"toy{s}") for s in range(2)]
    for variant in DDP_VARIANTS:
        _, model = train_model(_cfg(variant, batch_size=2), seqs, os.path.join(out, variant), seed=0, steps=3, progress=False)
        torch.save({k: v.detach().clone() for k, v in model.named_parameters()}, os.path.join(out, f"{variant}_rank{rank}.pt"))
    dist.destroy_process_group()


def test_ddp_two_cpu_processes_identical_weights(tmp_path):
    import torch.multiprocessing as mp

    mp.spawn(_ddp_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    seqs = [toy_street(4, H, W, seed=s, name=f"toy{s}") for s in range(2)]
    for variant in DDP_VARIANTS:
        r0 = torch.load(tmp_path / f"{variant}_rank0.pt", weights_only=True)
        r1 = torch.load(tmp_path / f"{variant}_rank1.pt", weights_only=True)
        init = train(_cfg(variant, batch_size=2), seqs, tmp_path / f"init_{variant}", seed=0, steps=0, progress=False)
        r_init = dict(load_model(init)[0].named_parameters())
        assert set(r0) == set(r1) == set(r_init)
        for k in r0:
            assert torch.equal(r0[k], r1[k]), (variant, k)
        assert any(not torch.equal(r0[k], r_init[k].detach()) for k in r0), f"{variant}: DDP run did not change the weights"
        assert read_checkpoint(tmp_path / variant / "checkpoint.pt")["step"] == 3


def test_learning_rate_step_decay():
    from sfmbench.models.sfmnet.train import learning_rate

    constant = _cfg(lr=1e-3, lr_decay_at=0.0)
    assert [learning_rate(constant, s, 10) for s in (0, 9)] == [1e-3, 1e-3]
    decayed = _cfg(lr=1e-3, lr_decay_at=0.6, lr_decay_factor=0.1)
    assert [learning_rate(decayed, s, 10) for s in (0, 5, 6, 9)] == pytest.approx([1e-3, 1e-3, 1e-4, 1e-4])
    with pytest.raises(ValueError, match="lr_decay_at"):
        _cfg(lr_decay_at=1.0)


def test_auto_mask_schedule():
    from sfmbench.models.sfmnet.train import auto_mask_on

    assert not any(auto_mask_on(_cfg("seq_nomasks", auto_mask=False, auto_mask_from_step=0), s) for s in range(10))
    assert all(auto_mask_on(_cfg("seq_nomasks", auto_mask=True, auto_mask_from_step=0), s) for s in range(10))
    later = _cfg("seq_nomasks", auto_mask=True, auto_mask_from_step=3)
    assert [auto_mask_on(later, s) for s in range(10)] == [False] * 3 + [True] * 7
    for bad in (-1, 0.5, True):
        with pytest.raises(ValueError, match="auto_mask_from_step"):
            _cfg("seq_nomasks", auto_mask_from_step=bad)


def test_progress_labels_are_distinct_for_every_loss_term():
    import dataclasses

    from sfmbench.models.sfmnet.config import LossWeights
    from sfmbench.models.sfmnet.train import _short

    names = [f.name for f in dataclasses.fields(LossWeights)]
    labels = [_short(n) for n in names]
    assert len(set(labels)) == len(names), dict(zip(names, labels))
    assert _short("photometric_stereo") == "photo_stereo" and _short("photometric") == "photo"
