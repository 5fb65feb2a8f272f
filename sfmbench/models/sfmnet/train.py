"""SfM-Net training: library function :func:`train`, single process or DDP under torchrun.

* Deterministic on CPU for a seed: weights from ``torch.manual_seed(seed)``, data order from a
  :class:`~torch.utils.data.DistributedSampler` seeded with ``seed`` (``set_epoch`` per pass),
  no data-loader workers, ``torch.use_deterministic_algorithms(True)``. The batch of step ``s``
  is a function of ``(seed, s)`` only, so a resumed run continues exactly where it stopped.
* Checkpoints (``checkpoint.pt``): a dict of tensors and plain values only (loads with
  ``torch.load(weights_only=True)``): ``format``, ``config_json`` (the full configuration),
  ``seed``, ``step``, ``model`` (state_dict), ``optimizer``, ``history``. Written atomically
  every ``checkpoint_every`` steps and at the end, by rank 0.
* Next to it: ``config.json`` and ``loss_curve.png`` (matplotlib, Agg).
* Under ``torchrun --nproc_per_node N`` (``WORLD_SIZE`` > 1 in the environment) the model is
  wrapped in DistributedDataParallel (gloo on CPU, nccl on CUDA) and each rank reads its shard.
* Long work is honest (:mod:`sfmbench.longwork`): the first ``TIMED_STEPS`` steps are timed (and
  kept: the weights are those of an untimed run), the estimate of the steps asked is printed and
  passed to ``confirm``, which may stop the fit (``RunDeclined``) before it commits to them; then a
  tqdm bar when stderr is a terminal, else a progress line every ``PROGRESS_EVERY_S`` seconds.
  Rank 0 measures and asks.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable
from collections.abc import Sequence as SequenceABC
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist

from ...errors import InputError
from ...io.atomic import atomic_path, write_json
from ...longwork import ProgressLines, StepEstimate, StepTimer, check_estimate, is_terminal
from ...types import Sequence
from .config import SfMNetConfig, Variant, config_from_dict, config_to_dict, config_to_json
from .data import augment_pair, make_dataset
from .losses import sfmnet_losses
from .networks import SfMNet

CHECKPOINT_NAME = "checkpoint.pt"
CHECKPOINT_FORMAT = "sfmbench.sfmnet/1"
DEFAULT_CHECKPOINT_EVERY = 200
_AUG_SEED_STRIDE = 1_000_003  # augmentation generator seed = f(seed, step, rank), so resume is exact


def _short(term: str) -> str:
    """Progress-bar label of a loss term (distinct for every LossWeights field)."""
    return term.replace("photometric", "photo").replace("smooth_", "sm_").replace("_sup", "_s")


def _to_stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _step_seconds(t_start: float, device: str) -> float:
    """Seconds since ``t_start`` once the device has done the work queued (CUDA runs
    asynchronously: without the wait a timed step would be its launch, not its work)."""
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)
    return time.perf_counter() - t_start


class _TerminalBar:
    """A tqdm bar of the steps, with the loss terms (for a stderr that is a terminal)."""

    def __init__(self, label: str, total: int, done: int):
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=done, desc=label, dynamic_ncols=True)

    def update(self, done: int, terms: dict[str, float] | None = None) -> None:
        self.bar.update(done - self.bar.n)
        if terms:
            self.bar.set_postfix({_short(k): f"{v:.4f}" for k, v in terms.items()}, refresh=False)

    def close(self) -> None:
        self.bar.close()


def _progress_display(label: str, total: int, done: int, say: Callable[[str], None]):
    """A tqdm bar where stderr is a terminal, else progress lines (logs get a line now and then,
    not a bar redrawn on every step)."""
    if is_terminal(sys.stderr):
        return _TerminalBar(label, total, done)
    return ProgressLines(label, total, done, say)


def _dist_env() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    return rank, world


def _init_distributed(device: str) -> tuple[int, int, bool]:
    """(rank, world size, whether this call initialised the process group)."""
    rank, world = _dist_env()
    if world <= 1:
        return 0, 1, False
    if dist.is_initialized():
        return dist.get_rank(), dist.get_world_size(), False
    backend = "nccl" if device.startswith("cuda") else "gloo"
    dist.init_process_group(backend=backend)
    return dist.get_rank(), dist.get_world_size(), True


def collate(samples: list[dict[str, torch.Tensor]], device: str) -> dict[str, torch.Tensor]:
    return {k: torch.stack([s[k] for s in samples]).to(device) for k in samples[0]}


class StepBatches:
    """Batch indices for every global step, from a seeded DistributedSampler (deterministic)."""

    def __init__(self, n: int, batch_size: int, seed: int, rank: int, world: int):
        from torch.utils.data import DistributedSampler

        self.sampler = DistributedSampler(range(n), num_replicas=world, rank=rank, shuffle=True, seed=seed, drop_last=False)
        self.per_rank = len(self.sampler)
        self.batch_size = min(batch_size, self.per_rank)
        self.per_epoch = self.per_rank // self.batch_size
        self._epoch = -1
        self._order: list[int] = []

    def indices(self, step: int) -> list[int]:
        epoch, pos = divmod(step, self.per_epoch)
        if epoch != self._epoch:
            self.sampler.set_epoch(epoch)
            self._order = list(self.sampler)
            self._epoch = epoch
        return self._order[pos * self.batch_size : (pos + 1) * self.batch_size]


def auto_mask_on(config: SfMNetConfig, step: int) -> bool:
    """Whether auto-masking applies at ``step`` (0-based): with ``config.auto_mask``, from
    ``config.auto_mask_from_step`` on (a function of the step only, so a resumed run keeps it)."""
    return config.auto_mask and step >= config.auto_mask_from_step


def learning_rate(config: SfMNetConfig, step: int, total_steps: int) -> float:
    """Learning rate of ``step`` (0-based) in a run of ``total_steps``: ``config.lr``, times
    ``config.lr_decay_factor`` from ``floor(lr_decay_at * total_steps)`` on when decay is set.
    A function of (step, total steps) only, so a resumed run follows the same schedule."""
    if config.lr_decay_at and step >= int(config.lr_decay_at * total_steps):
        return config.lr * config.lr_decay_factor
    return config.lr


def save_checkpoint(path: Path, model: torch.nn.Module, optimizer, cfg: SfMNetConfig, seed: int, step: int,
                    history: dict[str, list[float]]) -> None:
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config_json": config_to_json(cfg),
        "seed": int(seed),
        "step": int(step),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer": optimizer.state_dict() if optimizer is not None else {},
        "history": {k: [float(x) for x in v] for k, v in history.items()},
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint dict (tensors and plain values only; weights_only=True)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"SfM-Net checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt file, or one holding objects we refuse to unpickle
        raise InputError(f"{path}: not a readable SfM-Net checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{path}: expected an SfM-Net checkpoint of format {CHECKPOINT_FORMAT}")
    return ckpt


def load_model(path: str | Path, device: str = "cpu") -> tuple[SfMNet, SfMNetConfig, dict[str, Any]]:
    """(model in eval mode on ``device``, its configuration, the checkpoint dict)."""
    ckpt = read_checkpoint(path)
    cfg = config_from_dict(json.loads(ckpt["config_json"]))
    model = SfMNet(cfg)
    model.load_state_dict(ckpt["model"])
    return model.to(device).eval(), cfg, ckpt


def save_loss_curve(path: Path, history: dict[str, list[float]], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    steps = history.get("step", [])
    for name, values in history.items():
        if name in ("step", "seconds") or not values:
            continue
        ax.plot(steps[: len(values)], values, label=name, lw=1.5 if name == "total" else 0.8)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def train(config: SfMNetConfig, train_sequences: SequenceABC[Sequence], out_dir: str | Path, seed: int = 0,
          device: str = "cpu", steps: int | None = None, resume: bool = False, progress: bool = True,
          checkpoint_every: int = DEFAULT_CHECKPOINT_EVERY, log: Callable[[str], None] | None = None,
          confirm: Callable[[StepEstimate], bool] | None = None) -> Path:
    """Train SfM-Net on ``train_sequences`` and return the checkpoint path (``out_dir/checkpoint.pt``).

    ``steps`` overrides ``config.steps``. With ``resume`` an existing checkpoint in ``out_dir``
    with the same configuration continues (steps done are not repeated); a different
    configuration is an error. The learning-rate decay (``lr_decay_at``) is a fraction of the
    run's total steps: an interrupted run resumed with the same ``steps`` continues exactly,
    one resumed with more steps follows the longer run's schedule from there.

    ``confirm``: asked with the estimate measured on the first steps (printed through ``log``,
    else to stderr); when it says no the fit stops with ``RunDeclined`` (nothing is saved). None:
    the estimate is printed and the fit goes on.
    """
    return train_model(config, train_sequences, out_dir, seed, device, steps, resume, progress, checkpoint_every, log,
                       confirm)[0]


def train_model(config: SfMNetConfig, train_sequences: SequenceABC[Sequence], out_dir: str | Path, seed: int = 0,
                device: str = "cpu", steps: int | None = None, resume: bool = False, progress: bool = True,
                checkpoint_every: int = DEFAULT_CHECKPOINT_EVERY, log: Callable[[str], None] | None = None,
                confirm: Callable[[StepEstimate], bool] | None = None) -> tuple[Path, SfMNet]:
    """:func:`train`, also returning this rank's trained model (for DDP checks)."""
    out = Path(out_dir)
    ckpt_path = out / CHECKPOINT_NAME
    total_steps = int(config.steps if steps is None else steps)
    if total_steps < 0:
        raise ValueError(f"steps must be >= 0, got {total_steps}")
    rank, world, owns_group = _init_distributed(device)
    display = None
    try:
        torch.manual_seed(seed)
        torch.use_deterministic_algorithms(True, warn_only=True)
        dataset = make_dataset(config.variant.value, train_sequences, config.height, config.width,
                               with_right=config.weights.photometric_stereo > 0, with_prev=config.min_reprojection)
        batches = StepBatches(len(dataset), config.batch_size, seed, rank, world)
        model = SfMNet(config).to(device)
        optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
        start = 0
        history: dict[str, list[float]] = {"step": [], "total": [], "seconds": []}
        if resume and ckpt_path.is_file():
            ckpt = read_checkpoint(ckpt_path)
            saved = config_from_dict(json.loads(ckpt["config_json"]))
            if config_to_dict(saved) | {"steps": 0} != config_to_dict(config) | {"steps": 0} or ckpt["seed"] != seed:
                raise InputError(f"{ckpt_path}: checkpoint was trained with another configuration or seed; "
                                 "use a new --out folder or drop --resume")
            model.load_state_dict(ckpt["model"])
            optimizer.load_state_dict(ckpt["optimizer"])
            start = int(ckpt["step"])
            history = {k: list(v) for k, v in ckpt["history"].items()}
        net: torch.nn.Module = model
        if world > 1:
            from torch.nn.parallel import DistributedDataParallel

            net = DistributedDataParallel(model, device_ids=[torch.device(device).index] if device.startswith("cuda") else None)
        model.train()
        label = f"sfmnet {config.variant.value}"
        say = log if log is not None else _to_stderr
        timer = StepTimer() if rank == 0 else None
        t0 = time.perf_counter()
        want_t1_depth = config.weights.fb_consistency > 0
        for step in range(start, total_steps):
            t_step = time.perf_counter()
            samples = [dataset[i] for i in batches.indices(step)]
            if config.augment:
                gen = torch.Generator().manual_seed(_AUG_SEED_STRIDE * (seed * _AUG_SEED_STRIDE + step) + rank)
                samples = [augment_pair(s, config.variant is Variant.STEREO, gen) for s in samples]
            batch = collate(samples, device)
            depths, motion, depths_t1, motion_prev = net(batch["image_t"], batch["image_t1"], batch["intr_n"], step,
                                                         want_t1_depth, batch.get("image_tm1"))
            loss, terms, _ = sfmnet_losses(config, batch, depths, motion, depths_t1, motion_prev,
                                           auto_mask=auto_mask_on(config, step))
            if not math.isfinite(float(loss.detach())):
                raise FloatingPointError(f"SfM-Net loss became {float(loss)} at step {step} ({terms})")
            for group in optimizer.param_groups:
                group["lr"] = learning_rate(config, step, total_steps)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            optimizer.step()
            history["step"].append(step)
            history["total"].append(float(loss.detach()))
            history["seconds"].append(time.perf_counter() - t0)
            for name, value in terms.items():
                history.setdefault(name, []).append(value)
            done = step + 1
            if display is not None:
                display.update(done, terms)
            elif timer is not None and not timer.complete and timer.add(_step_seconds(t_step, device)) \
                    and done < total_steps:
                # the timed steps are training steps: the estimate comes before the rest is committed
                check_estimate(StepEstimate(label, total_steps, done, timer.s_per_step(), device=device), say, confirm)
                if progress:
                    display = _progress_display(label, total_steps, done, say)
            if rank == 0 and (done % checkpoint_every == 0) and done < total_steps:
                save_checkpoint(ckpt_path, model, optimizer, config, seed, done, history)
        if display is not None:
            display.close()
            display = None
        if rank == 0:
            if start < total_steps or not ckpt_path.is_file():
                save_checkpoint(ckpt_path, model, optimizer, config, seed, max(start, total_steps), history)
            write_json(out / "config.json", {"config": config_to_dict(config), "seed": seed, "steps": total_steps,
                                             "world_size": world, "device": device})
            if history["step"]:
                save_loss_curve(out / "loss_curve.png", history, f"SfM-Net {config.variant.value} ({config.mode})")
            if log is not None:
                last = {k: v[-1] for k, v in history.items() if v and k not in ("step", "seconds")}
                log(f"sfmnet {config.variant.value}: {total_steps} steps, last {last}")
        if world > 1:
            dist.barrier()
        return ckpt_path, model
    finally:
        if display is not None:  # interrupted
            display.close()
        if owns_group and dist.is_initialized():
            dist.destroy_process_group()
