"""SfM-Net variants as registry methods: ``sfmnet_stereo``, ``sfmnet_seq_masks``, ``sfmnet_seq_nomasks``.

Create through the registry, e.g. ``create_model("sfmnet_stereo", profile="default")``.
Configuration keys (all optional):

``profile``  ``smoke`` | ``default`` | ``paper``. ``smoke``: the CPU preset, :data:`SMOKE_STEPS`
             steps (checks plumbing, learns nothing). ``default``: the CPU preset
             (``config.cpu_small``) for :data:`DEFAULT_STEPS` steps, a few minutes on 2 CPU
             threads. ``paper``: the paper-faithful preset (``config.paper``, for GPUs).
``steps``    override the profile's number of training steps.
``mode``     loss-weight mode ``self`` | ``depth`` | ``egomotion`` (default ``self``).
``checkpoint`` path to a checkpoint written by ``sfmbench train``/``train()``: ``fit`` loads it
             instead of training (its configuration must be this variant's).
``device``   torch device string; default: the harness's ``FitContext.device``.
``seed``     training seed; default: ``FitContext.seed``.
``overrides`` dict of :class:`~.config.SfMNetConfig` field overrides (e.g.
             ``{"translation_prior_m": [0, 0, 0]}`` for the prior-free sequence variant).

Stereo pairs in the loss (monodepth2's "MS" setting): ``overrides={"weights":
{"photometric_stereo": 1.0}}`` adds the photometric error of frame t against the right
camera's frame t warped with the known baseline; the supervision is then ``stereo``.

Outputs per frame i (``predict``): depth of frame i at the frame's own resolution (bilinear
upsampling of the network's full-resolution output, averaged in disparity with the mirrored
image's when the configuration's ``test_flip_average`` is on, as in the CPU preset; the flow
uses that depth too); for the pair (i, i+1), sequence variants
add ``cam1_from_cam0`` (4x4, metres in the network's scale), masks (K x H x W, seq_masks) and
flow (H x W x 2 pixels of the input resolution). The stereo variant predicts depth only.

Scale: the stereo variant is metric (known baseline). The sequence variants are monocular
and reported up to scale. Where nothing in their loss fixes the scale (no stereo term, no
depth or camera-motion supervision), the CPU preset fixes each depth map's mean disparity at
1 / ``init_depth_m`` (``normalize_disparity``), so their depth and translation have an arbitrary
common scale, even with the street motion prior (``translation_prior_m = (0, 0, -0.6)``, a
named motion prior, not a learned scale).

Lens distortion: the networks assume a pinhole camera (the paper's eq. 1) and take the frames
as stored. ``Intrinsics.distortion`` (TUM freiburg1/2) is not used: neither the input images nor
the supervision depth are undistorted, so on those sequences the warp is off by the lens
distortion, most towards the image edges (the README's TUM paragraph gives the size).
"""
from __future__ import annotations

import hashlib
import json
import tempfile
from collections.abc import Sequence as SequenceABC
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from ...errors import InputError
from ...io.hashing import file_sha256
from ...scale import Scale
from ...types import Capability, Prediction, Sequence, Supervision
from ..base import FitContext, Method
from .config import MODES, SfMNetConfig, Variant, config_to_dict, make_config
from .data import normalized_intrinsics, resize_image
from .losses import pair_geometry
from .train import load_model, train

PROFILES = ("smoke", "default", "paper")
SMOKE_STEPS = 5
DEFAULT_STEPS = 1500
#: Bumped whenever code changes what training produces for the same configuration (network
#: initialisation, loss details); part of ``config()``, so cached results and checkpoints of
#: older code are not reused.
SFMNET_CODE_VERSION = 4
_PRESET_OF_PROFILE = {"smoke": "cpu_small", "default": "cpu_small", "paper": "paper"}


#: the configuration fields in which a given checkpoint may differ from its row's: how it was
#: optimised, not what the networks are or what signal they were trained on
OPTIMISATION_FIELDS = frozenset({"steps", "lr", "lr_decay_at", "lr_decay_factor", "batch_size", "grad_clip", "augment",
                                 "auto_mask_from_step"})


def checkpoint_misfit(trained: SfMNetConfig, row: SfMNetConfig) -> list[str]:
    """The fields (``weights.<term>`` for loss weights) in which a checkpoint's configuration
    ``trained`` differs from the row's ``row``, apart from :data:`OPTIMISATION_FIELDS`."""
    a, b = config_to_dict(trained), config_to_dict(row)
    out = [k for k in sorted(a.keys() | b.keys()) if k not in OPTIMISATION_FIELDS | {"weights"} and a.get(k) != b.get(k)]
    wa, wb = a["weights"], b["weights"]
    return out + [f"weights.{k}" for k in sorted(wa.keys() | wb.keys()) if wa.get(k) != wb.get(k)]


class _SfMNetMethod(Method):
    variant: Variant = Variant.SEQ_NOMASKS
    learns = True
    threads_change_results = True   # torch CPU training and inference

    def __init__(self, profile: str = "default", steps: int | None = None, mode: str = "self",
                 checkpoint: str | None = None, device: str | None = None, seed: int | None = None,
                 overrides: dict[str, Any] | None = None):
        if profile not in PROFILES:
            raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.profile, self.mode = profile, mode
        self.net_config: SfMNetConfig = make_config(_PRESET_OF_PROFILE[profile], self.variant, mode, **dict(overrides or {}))
        default_steps = {"smoke": SMOKE_STEPS, "default": DEFAULT_STEPS, "paper": self.net_config.steps}[profile]
        self.steps = int(default_steps if steps is None else steps)
        self.checkpoint = Path(checkpoint) if checkpoint else None
        if self.checkpoint is not None and not self.checkpoint.is_file():
            raise InputError(f"{self.name}: checkpoint {self.checkpoint} not found")
        #: the checkpoint's content hash, read once (it is part of every config())
        self._checkpoint_sha256 = file_sha256(self.checkpoint) if self.checkpoint is not None else None
        self.device, self.seed = device, seed
        self.model = None
        self.checkpoint_path: Path | None = None
        if self.variant is Variant.STEREO:
            self.supervision = frozenset({Supervision.STEREO})
        else:
            self.supervision = frozenset({{"self": Supervision.NONE, "depth": Supervision.DEPTH,
                                           "egomotion": Supervision.EGOMOTION}[mode]})
            # the right frames in the loss (weights.photometric_stereo) make the known stereo
            # baseline part of the training signal
            if self.net_config.weights.photometric_stereo > 0:
                self.supervision = (self.supervision - {Supervision.NONE}) | {Supervision.STEREO}

    def config(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "code_version": SFMNET_CODE_VERSION, "profile": self.profile, "mode": self.mode, "steps": self.steps,
                               "seed": self.seed, "net": config_to_dict(self.net_config)}
        if self.checkpoint is not None:
            out["checkpoint_sha256"] = self._checkpoint_sha256
        return out

    # ------------------------------------------------------------------ fit
    def fit(self, train_sequences: SequenceABC[Sequence], ctx: FitContext) -> None:
        device = self.device or ctx.device
        if self.checkpoint is not None:
            self._load(self.checkpoint, device)
            return
        seed = ctx.seed if self.seed is None else self.seed
        key = hashlib.sha256(json.dumps(self.config() | {"seed": seed}, sort_keys=True).encode()).hexdigest()[:12]
        root = Path(ctx.work_dir) if ctx.work_dir else Path(tempfile.mkdtemp(prefix="sfmnet_"))
        out_dir = root / f"{self.name}_{key}"
        path = train(self.net_config, train_sequences, out_dir, seed=seed, device=device, steps=self.steps,
                     resume=True, progress=ctx.log is None, log=ctx.log, confirm=ctx.confirm)
        self._load(path, device)

    def _load(self, path: Path, device: str) -> None:
        model, cfg, ckpt = load_model(path, device)
        if cfg.variant is not self.variant:
            raise InputError(f"{path}: checkpoint is for variant {cfg.variant.value}, not {self.variant.value}")
        differ = checkpoint_misfit(cfg, self.net_config)
        if differ:
            raise InputError(f"{path}: checkpoint does not fit {self.name}'s configuration (profile {self.profile}, "
                             f"mode {self.mode}): it differs in {', '.join(differ)}; give the row's configuration "
                             "(e.g. --profile, --models with its options) or a checkpoint trained with it")
        self.model, self.net_config, self._device = model, cfg, device
        # the masks' logit factor grows with the training step: predict with the factor of the
        # last step trained, the masks the loss saw (not the schedule's cap, never reached in a
        # short run: 1.3 after 300 steps against a cap of 5)
        self._mask_step = max(int(ckpt.get("step", 0)) - 1, 0)
        self.checkpoint_path = Path(path)

    # ------------------------------------------------------------------ predict
    def _tensor(self, image: np.ndarray) -> torch.Tensor:
        cfg = self.net_config
        small = resize_image(image, cfg.width, cfg.height)
        return torch.from_numpy(small).permute(2, 0, 1).float().div(255.0).unsqueeze(0).to(self._device)

    @torch.no_grad()
    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        if self.model is None:
            raise RuntimeError(f"{self.name}: call fit() (or give checkpoint=PATH) before predict()")
        cfg, model = self.net_config, self.model
        intr_n = torch.from_numpy(normalized_intrinsics(sequence.intrinsics, cfg.width, cfg.height)).unsqueeze(0).to(self._device)
        preds: list[Prediction] = []
        frames = sequence.frames
        n = len(frames)
        cur = frames[0] if n else None
        img_next = None  # frame i's network input when the pair (i-1, i) already decoded it
        for i in range(n):
            nxt = frames[i + 1] if i + 1 < n else None
            h, w = cur.height, cur.width
            img_t = img_next if img_next is not None else self._tensor(cur.image)
            img_next = None
            depth_t = model.structure.test_depth(img_t)  # flip-averaged with test_flip_average
            depth = F.interpolate(depth_t, size=(h, w), mode="bilinear", align_corners=False)[0, 0]
            kwargs: dict[str, Any] = {"depth": depth.cpu().numpy().astype(np.float32)}
            if nxt is not None and model.motion is not None:
                img_t1 = img_next = self._tensor(nxt.image)
                motion = model.motion(torch.cat([img_t, img_t1], 1), intr_n, step=self._mask_step)
                geo = pair_geometry(depth_t, img_t1, intr_n, cfg, motion)
                flow = F.interpolate(geo.flow, size=(h, w), mode="bilinear", align_corners=False)[0]
                flow[0] *= w / cfg.width
                flow[1] *= h / cfg.height
                kwargs["flow"] = flow.permute(1, 2, 0).cpu().numpy().astype(np.float32)
                kwargs["cam1_from_cam0"] = motion.cam1_from_cam0()[0].double().cpu().numpy()
                if motion.masks.shape[1]:
                    masks = F.interpolate(motion.masks, size=(h, w), mode="bilinear", align_corners=False)[0]
                    kwargs["masks"] = masks.clamp(0, 1).cpu().numpy().astype(np.float32)
            kwargs["info"] = {"depth_scale": self.depth_scale.value, "pose_scale": self.pose_scale.value}
            preds.append(Prediction(**kwargs))
            cur = nxt
        return preds


class SfMNetStereo(_SfMNetMethod):
    """Stereo pairs with the known fixed baseline as camera motion, no masks (Garg et al.'s setting)."""

    name = "sfmnet_stereo"
    variant = Variant.STEREO
    capabilities = frozenset({Capability.DEPTH})
    depth_scale = Scale.METRIC
    pose_scale = Scale.METRIC


class SfMNetSeqMasks(_SfMNetMethod):
    """Consecutive frames; camera motion and K object motions with motion masks."""

    name = "sfmnet_seq_masks"
    variant = Variant.SEQ_MASKS
    capabilities = frozenset({Capability.DEPTH, Capability.POSE, Capability.MASKS, Capability.FLOW})
    depth_scale = Scale.UP_TO_SCALE
    pose_scale = Scale.UP_TO_SCALE


class SfMNetSeqNoMasks(_SfMNetMethod):
    """Consecutive frames; camera motion only."""

    name = "sfmnet_seq_nomasks"
    variant = Variant.SEQ_NOMASKS
    capabilities = frozenset({Capability.DEPTH, Capability.POSE, Capability.FLOW})
    depth_scale = Scale.UP_TO_SCALE
    pose_scale = Scale.UP_TO_SCALE
