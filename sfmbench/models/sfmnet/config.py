"""SfM-Net configuration: presets as plain frozen data.

A configuration is fully described by :class:`SfMNetConfig` (JSON-serialisable through
:func:`config_to_dict` / :func:`config_from_dict`). Presets:

* ``cpu_small`` - the network that learns on 2 CPU cores in a few minutes: 64x208 input,
  widths 8..128, sigmoid-disparity head, SSIM photometric loss at 4 scales, edge-aware
  smoothness, and for the sequence variants a correlation-volume pose encoder, frame t-1 as a
  second source, auto-masking and (where nothing fixes the scale) a fixed mean disparity.
* ``paper`` - the paper-faithful configuration: 128x384, widths 32..1024, ReLU depth head with
  bias 1 clipped at 100, plain L1 photometric loss at full resolution, second-order depth
  smoothness, forward-backward depth consistency, batch norm in both networks, camera pivot
  predicted; for GPUs.

Every field is used by one of the two presets or by a suite row. Why the CPU preset is what it
is, and what each option that is no longer here measured, is recorded in
``docs/sfmnet_learning.md``.

Loss-weight modes (:data:`MODES`): ``self`` (images only), ``depth`` (+ masked depth
supervision), ``egomotion`` (+ camera-motion supervision).
"""
from __future__ import annotations

import dataclasses
import enum
import json
from dataclasses import dataclass, field, replace
from typing import Any


class Variant(str, enum.Enum):
    STEREO = "stereo"            # left/right pairs, known baseline as camera motion, no masks
    SEQ_MASKS = "seq_masks"      # consecutive frames, camera + K object motions
    SEQ_NOMASKS = "seq_nomasks"  # consecutive frames, camera motion only


class DepthHead(str, enum.Enum):
    PAPER_RELU = "paper_relu"                # depth = min(ReLU(z) + 1, 100) (paper)
    SIGMOID_DISPARITY = "sigmoid_disparity"  # depth = 1 / (d_min + (d_max - d_min) sigmoid(z))


MODES = ("self", "depth", "egomotion")
#: "unet_fc": the paper's FC layers over the motion U-Net's pooled coarsest features;
#: "corr_encoder": :class:`~.networks.CorrPoseEncoder` over the two frames' correlation volume
POSE_NETS = ("unet_fc", "corr_encoder")
ACTIVATIONS = ("relu", "leaky_relu")


@dataclass(frozen=True)
class LossWeights:
    """Weight of each loss term (0 switches it off); the terms are in :mod:`.losses`."""

    #: photometric error of frame t against the warped source (the paper's eq. 6)
    photometric: float = 1.0
    #: sequence variants: frame t against the right camera's frame t warped with the known rig
    #: baseline (monodepth2's "MS" training; a row that uses it names the stereo pairs)
    photometric_stereo: float = 0.0
    #: second-order smoothness of depth in metres (the paper's)
    smooth_depth2: float = 0.0
    #: edge-aware first-order smoothness of mean-normalised disparity (Godard et al.)
    smooth_disp_edge: float = 1e-3
    #: first-order smoothness of the full-resolution flow (the paper's)
    smooth_flow: float = 0.0
    #: first-order smoothness of the motion masks (the paper's)
    smooth_mask: float = 0.0
    #: forward-backward depth consistency |d_t + W_t - d_t+1(x + U, y + V)| in metres (the paper's)
    fb_consistency: float = 0.0
    #: masked L1 against ground-truth depth (mode ``depth``)
    depth_sup: float = 0.0
    #: |t| + angle(R) of the camera-motion error (mode ``egomotion``)
    egomotion_sup: float = 0.0


@dataclass(frozen=True)
class SfMNetConfig:
    variant: Variant = Variant.SEQ_NOMASKS
    mode: str = "self"
    preset: str = "cpu_small"
    # --- input -----------------------------------------------------------------------
    height: int = 64
    width: int = 208
    # --- networks --------------------------------------------------------------------
    structure_widths: tuple[int, ...] = (8, 16, 32, 64, 128)
    motion_widths: tuple[int, ...] = (8, 16, 32, 64, 128)
    fc_width: int = 128
    num_masks: int = 3
    depth_head: DepthHead = DepthHead.SIGMOID_DISPARITY
    min_depth_m: float = 0.5
    max_depth_m: float = 100.0
    #: initial depth of the sigmoid-disparity head (its bias is set so sigmoid gives 1/this)
    init_depth_m: float = 10.0
    #: divide each predicted disparity map by its mean and multiply by 1 / init_depth_m: a
    #: monocular fit cannot then drift along the unobservable scale. It contradicts a metric
    #: scale, so it is refused with a stereo pair or a metric supervision term
    #: (:func:`metric_scale_terms`); the CPU preset turns it on exactly when nothing fixes the scale
    normalize_disparity: bool = False
    #: batch norm in the motion network (the paper: yes)
    motion_batchnorm: bool = False
    #: activation of the motion network (:data:`ACTIVATIONS`; the paper: "relu")
    motion_activation: str = "leaky_relu"
    #: where the rigid motions come from (:data:`POSE_NETS`)
    pose_net: str = "unet_fc"
    #: "corr_encoder": stride-2 convs of the feature net before the correlation, feature
    #: channels, the largest displacement in feature pixels, and the widths of the stride-2
    #: convs over the volume
    corr_downsample: int = 2
    corr_feature_width: int = 32
    corr_max_disp: int = 3
    corr_pose_widths: tuple[int, ...] = (64, 128, 256, 256)
    #: predict a pivot for the camera motion too (the paper does; it only re-parameterises t)
    camera_pivot: bool = False
    #: translation = prior + scale * network output (metres); the prior is a motion prior,
    #: named in every table row that uses a non-zero one
    translation_prior_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translation_scale: float = 0.01
    object_translation_scale: float = 0.01
    rotation_scale: float = 0.01
    #: initial mask logit (bias of the mask head); the growing logit factor multiplies it too
    mask_init_logit: float = -2.0
    #: mask logits multiplied by min(mask_logit_max, 1 + mask_logit_growth * step)
    mask_logit_growth: float = 1e-3
    mask_logit_max: float = 5.0
    # --- losses and options from the field since -----------------------------------------
    #: photometric error 0.85 DSSIM + 0.15 L1 (monodepth) instead of the paper's L1
    ssim: bool = True
    #: photometric and smoothness terms at ``num_scales`` scales of the depth decoder, scale s on
    #: the images average-pooled by 2^s (at most the number of down-samplings); else one scale
    multi_scale: bool = True
    num_scales: int = 4
    #: monodepth2's auto-masking: a pixel counts in the photometric term only where the warped
    #: source explains it better than the unwarped one (the minimum over both neighbours with
    #: ``min_reprojection``), which drops what moves with the camera and a standing camera's frames
    auto_mask: bool = False
    #: auto-masking starts at this step (0-based, whatever the run's length): before the pose
    #: network has locked on, a wrong motion makes most pixels worse than standing still
    auto_mask_from_step: int = 0
    #: sequence variants: frame t-1 as a second source beside t+1 and the per-pixel minimum of
    #: the two photometric errors (monodepth2). The pair (t-1, t) goes through the motion
    #: network in time order and its inverted camera motion warps frame t-1
    min_reprojection: bool = False
    #: random horizontal flips + colour jitter of training pairs (data.augment_pair)
    augment: bool = True
    #: depth supervision on log depth (True) or metres (False, the paper's L1)
    depth_sup_log: bool = True
    weights: LossWeights = field(default_factory=LossWeights)
    #: at test time, average the disparity predicted for the image with the mirrored disparity
    #: of the mirrored image (Godard et al. 2017's post-processing, without its border ramp)
    test_flip_average: bool = False
    # --- optimisation ----------------------------------------------------------------
    batch_size: int = 4
    lr: float = 1e-3
    #: step decay of the learning rate: multiplied by ``lr_decay_factor`` from the step
    #: ``lr_decay_at`` x (total steps of the run) on (0 = constant learning rate)
    lr_decay_at: float = 0.0
    lr_decay_factor: float = 0.1
    grad_clip: float = 10.0
    steps: int = 600

    def __post_init__(self) -> None:
        object.__setattr__(self, "variant", Variant(self.variant))
        object.__setattr__(self, "depth_head", DepthHead(self.depth_head))
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        levels = len(self.structure_widths) - 1
        if len(self.motion_widths) != len(self.structure_widths):
            raise ValueError("structure_widths and motion_widths must have the same length")
        if any(w % 4 for w in self.structure_widths + self.motion_widths):
            raise ValueError("widths must be multiples of 4 (depth-to-space upsampling)")
        div = 2 ** levels
        if self.height % div or self.width % div:
            raise ValueError(f"input {self.height}x{self.width} must be divisible by {div} for {levels} down-samplings")
        if not 1 <= self.num_scales <= levels:
            raise ValueError(f"num_scales must be in 1..{levels}")
        if self.pose_net not in POSE_NETS:
            raise ValueError(f"pose_net must be one of {POSE_NETS}, got {self.pose_net!r}")
        if self.motion_activation not in ACTIVATIONS:
            raise ValueError(f"motion_activation must be one of {ACTIVATIONS}, got {self.motion_activation!r}")
        if not self.corr_pose_widths:
            raise ValueError("corr_pose_widths must name at least one layer")
        if self.corr_downsample < 0 or self.corr_max_disp < 0 or self.corr_feature_width < 1:
            raise ValueError("need corr_downsample >= 0, corr_max_disp >= 0 and corr_feature_width >= 1")
        if isinstance(self.auto_mask_from_step, bool) or not isinstance(self.auto_mask_from_step, int) \
                or self.auto_mask_from_step < 0:
            raise ValueError(f"need an integer auto_mask_from_step >= 0, got {self.auto_mask_from_step!r}")
        if self.variant is Variant.STEREO and self.min_reprojection:
            raise ValueError("min_reprojection applies to the sequence variants (a stereo pair has one source)")
        if not 0.0 <= self.lr_decay_at < 1.0 or not 0.0 < self.lr_decay_factor <= 1.0:
            raise ValueError("need 0 <= lr_decay_at < 1 and 0 < lr_decay_factor <= 1")
        if not 0 < self.min_depth_m < self.init_depth_m < self.max_depth_m:
            raise ValueError("need 0 < min_depth_m < init_depth_m < max_depth_m")
        negative = [f.name for f in dataclasses.fields(self.weights) if getattr(self.weights, f.name) < 0]
        if negative:
            raise ValueError(f"loss weights must be >= 0, got negative {negative}")
        metric = metric_scale_terms(self.weights)
        if self.normalize_disparity and (self.variant is Variant.STEREO or metric):
            why = "the stereo variant's known baseline" if self.variant is Variant.STEREO else f"the metric scale of {metric}"
            raise ValueError(f"normalize_disparity fixes the mean disparity at 1 / init_depth_m, which contradicts {why}; "
                             "set normalize_disparity=False")
        if self.variant is Variant.STEREO and self.weights.photometric_stereo:
            raise ValueError("weights.photometric_stereo applies to the sequence variants (the stereo variant's "
                             "photometric term already warps the right frame)")

    @property
    def k(self) -> int:
        """Number of object masks actually used by the variant."""
        return self.num_masks if self.variant is Variant.SEQ_MASKS else 0

    @property
    def scales(self) -> int:
        return self.num_scales if self.multi_scale else 1


def metric_scale_terms(weights: LossWeights) -> list[str]:
    """What in the loss fixes the metric scale: the switched-on terms among the stereo pair's
    known baseline (``photometric_stereo``), depth supervision and camera-motion supervision."""
    return [name for name in ("photometric_stereo", "depth_sup", "egomotion_sup") if getattr(weights, name) > 0]


def _with_weights(base: LossWeights, weights: LossWeights | Any | None) -> LossWeights:
    """``base`` replaced by ``weights`` (a LossWeights) or updated by it (a mapping of term -> weight)."""
    if weights is None:
        return base
    return weights if isinstance(weights, LossWeights) else replace(base, **dict(weights))


def _weights_for_mode(mode: str, base: LossWeights) -> LossWeights:
    """``base`` with the supervision term of ``mode`` at weight 1."""
    if mode == "self":
        return base
    if mode == "depth":
        return replace(base, depth_sup=1.0)
    if mode == "egomotion":
        return replace(base, egomotion_sup=1.0)
    raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")


#: KITTI-like street motion prior (metres per frame forward) of the CPU preset's sequence
#: variants: a camera driving forward sees the scene come towards it, so cam1_from_cam0 has
#: translation (0, 0, -forward). Every suite row switches it off (``translation_prior_m``).
STREET_FORWARD_PRIOR_M = 0.6
STREET_TRANSLATION_PRIOR_M = (0.0, 0.0, -STREET_FORWARD_PRIOR_M)
#: the CPU preset's choices (docs/sfmnet_learning.md records what each one buys)
CPU_ROTATION_SCALE = 0.1
CPU_TRANSLATION_SCALE = 0.05
CPU_MASK_INIT_LOGIT = -1.0
CPU_LR_DECAY_AT = 0.7
CPU_AUTO_MASK_FROM_STEP = 150


def cpu_small(variant: str | Variant = Variant.SEQ_NOMASKS, mode: str = "self",
              weights: LossWeights | Any | None = None, **overrides: Any) -> SfMNetConfig:
    """The CPU preset (see module docstring); ``weights`` replaces (a LossWeights) or updates (a
    mapping) the mode's loss weights; ``overrides`` replace fields."""
    variant = Variant(variant)
    sequence = variant is not Variant.STEREO
    base = LossWeights(photometric=1.0, smooth_disp_edge=1e-3,
                       smooth_mask=0.05 if variant is Variant.SEQ_MASKS else 0.0)
    w = _with_weights(_weights_for_mode(mode, base), weights)
    fields = dict(
        variant=variant, mode=mode, preset="cpu_small", test_flip_average=True, weights=w,
        # the mean disparity fixed wherever nothing in the loss fixes the scale
        normalize_disparity=overrides.pop("normalize_disparity", sequence and not metric_scale_terms(w)),
        lr_decay_at=CPU_LR_DECAY_AT,
        translation_prior_m=STREET_TRANSLATION_PRIOR_M if sequence else (0.0, 0.0, 0.0),
        # the stereo variant has no motion network: its fields keep the dataclass defaults
        **({"rotation_scale": CPU_ROTATION_SCALE, "translation_scale": CPU_TRANSLATION_SCALE,
            "pose_net": "corr_encoder"} if sequence else {}),
        **({"mask_init_logit": CPU_MASK_INIT_LOGIT, "object_translation_scale": CPU_TRANSLATION_SCALE}
           if variant is Variant.SEQ_MASKS else {}),
        min_reprojection=sequence,
        auto_mask=sequence,
        auto_mask_from_step=CPU_AUTO_MASK_FROM_STEP if sequence else 0,
    )
    # one construction, so that the checks see the overrides with the preset's fields
    return SfMNetConfig(**{**fields, **overrides})


def paper(variant: str | Variant = Variant.SEQ_MASKS, mode: str = "self", weights: LossWeights | Any | None = None,
          **overrides: Any) -> SfMNetConfig:
    """The paper-faithful preset (see module docstring); ``weights`` as in :func:`cpu_small`."""
    variant = Variant(variant)
    base = LossWeights(photometric=1.0, smooth_depth2=0.1, smooth_disp_edge=0.0, smooth_flow=0.1,
                       smooth_mask=0.1 if variant is Variant.SEQ_MASKS else 0.0, fb_consistency=0.1)
    fields = dict(
        variant=variant, mode=mode, preset="paper", height=128, width=384,
        structure_widths=(32, 64, 128, 256, 512, 1024), motion_widths=(32, 64, 128, 256, 512, 1024),
        fc_width=512, depth_head=DepthHead.PAPER_RELU, motion_activation="relu", min_depth_m=1.0, motion_batchnorm=True,
        camera_pivot=True, ssim=False, augment=False, multi_scale=False, auto_mask=False, depth_sup_log=False,
        weights=_with_weights(_weights_for_mode(mode, base), weights), lr=1e-4, steps=100_000,
    )
    return SfMNetConfig(**{**fields, **overrides})


PRESETS = {"cpu_small": cpu_small, "paper": paper}


def make_config(preset: str = "cpu_small", variant: str | Variant = Variant.SEQ_NOMASKS, mode: str = "self",
                **overrides: Any) -> SfMNetConfig:
    """Preset by name, with field overrides (``weights`` may be a dict of term -> weight)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
    return PRESETS[preset](variant, mode, **overrides)


def config_to_dict(cfg: SfMNetConfig) -> dict[str, Any]:
    """JSON-ready dict (enums as their values, tuples as lists)."""
    def conv(v):
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        return v
    return conv(cfg)


#: the tag of the repository where the options that are no longer fields can still be run
RESEARCH_RECORD_TAG = "research-record-2026-12"


def config_from_dict(d: dict[str, Any]) -> SfMNetConfig:
    """The configuration of :func:`config_to_dict`'s dict; a field or loss weight that this
    version does not have (a checkpoint of an older sfmbench) is an error naming it."""
    d = dict(d)
    names = {f.name for f in dataclasses.fields(SfMNetConfig)}
    weight_names = {f.name for f in dataclasses.fields(LossWeights)}
    unknown = sorted(set(d) - names) + sorted(f"weights.{k}" for k in set(d.get("weights", {})) - weight_names)
    if unknown:
        raise ValueError(f"unknown SfMNetConfig fields {unknown}: a configuration of another sfmbench version (the "
                         f"options that are no longer here run at the git tag {RESEARCH_RECORD_TAG})")
    if "weights" in d:
        d["weights"] = LossWeights(**d["weights"])
    for key in ("structure_widths", "motion_widths", "translation_prior_m", "corr_pose_widths"):
        if key in d:
            d[key] = tuple(d[key])
    return SfMNetConfig(**d)


def config_to_json(cfg: SfMNetConfig) -> str:
    return json.dumps(config_to_dict(cfg), indent=2, sort_keys=True)
