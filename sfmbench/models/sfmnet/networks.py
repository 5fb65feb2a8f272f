"""SfM-Net networks: structure (depth) and motion (masks + rigid motions).

Both are conv/deconv U-Nets: per level a 3x3 conv with stride 1 then one with stride 2 (batch
norm + ReLU after each, optional in the motion net), a decoder of depth-to-space upsampling
(``pixel_shuffle``, factor 2) concatenated with the encoder's feature map at that resolution,
then a 3x3 conv. Decoder level ``s`` (0 = full resolution) feeds the heads at scale ``s``.

Structure head options (:class:`~.config.DepthHead`): the paper's ``min(ReLU(z) + 1, 100)``, or
a sigmoid disparity ``1 / (1/d_max + (1/d_min - 1/d_max) sigmoid(z))`` whose bias is set so the
initial depth is ``init_depth_m`` (a plausible ~10 m; the 0.5 sigmoid of a zero bias put
everything at ~2x d_min and collapsed training in the probes).

Motion head: K masks from a 1x1 conv, sigmoid of (logits x a factor growing with the step);
from the coarsest features, average-pooled (the flattened bottleneck would hold most of the
parameters), two fully connected layers, then for the camera and each object: 3 Euler sines
(scaled, clamped to [-1, 1]), a translation (prior + scale x output) and a pivot: a softmax heat
map over the full-resolution image whose expected pixel is back-projected at an FC-predicted
depth (softplus). Instead of the FC layers the rigid motions can come from an encoder of their
own (``pose_net="corr_encoder"``, the CPU preset's): one over the correlation volume of the two
frames' features (:class:`CorrPoseEncoder`).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from . import geometry as G
from .config import DepthHead, SfMNetConfig

UPSAMPLE = 2  # depth-to-space factor per decoder level
PIVOT_DEPTH_OFFSET_M = 1.0  # pivot z = softplus(.) + this, so a pivot never sits on the camera


LEAKY_SLOPE = 0.1  # negative slope of the leaky ReLU option


def _activation(kind: str) -> nn.Module:
    if kind == "relu":
        return nn.ReLU(inplace=True)
    if kind == "leaky_relu":
        return nn.LeakyReLU(LEAKY_SLOPE, inplace=True)
    raise ValueError(f"unknown activation {kind!r}; expected relu or leaky_relu")


def conv_block(cin: int, cout: int, stride: int, norm: bool, act: str = "relu") -> nn.Sequential:
    """3x3 conv (zero padding), batch norm when ``norm``, activation."""
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=not norm)]
    if norm:
        layers.append(nn.BatchNorm2d(cout))
    layers.append(_activation(act))
    return nn.Sequential(*layers)


class UNet(nn.Module):
    """Conv/deconv trunk: (B, Cin, H, W) -> (bottom (B, w[-1], H/2^L, W/2^L), [decoder features
    at scales 0..L-1, scale s of shape (B, w[s], H/2^s, W/2^s)])."""

    def __init__(self, in_channels: int, widths: tuple[int, ...], norm: bool, act: str = "relu"):
        super().__init__()
        self.widths = tuple(widths)
        levels = len(widths) - 1
        self.enc_same = nn.ModuleList()
        self.enc_down = nn.ModuleList()
        cin = in_channels
        for i in range(levels):
            self.enc_same.append(conv_block(cin, widths[i], 1, norm, act))
            self.enc_down.append(conv_block(widths[i], widths[i + 1], 2, norm, act))
            cin = widths[i + 1]
        self.bottom = conv_block(widths[-1], widths[-1], 1, norm, act)
        self.dec = nn.ModuleList()
        for i in reversed(range(levels)):
            cin = widths[i + 1] // (UPSAMPLE * UPSAMPLE) + widths[i]
            self.dec.append(conv_block(cin, widths[i], 1, norm, act))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        skips = []
        for same, down in zip(self.enc_same, self.enc_down):
            x = same(x)
            skips.append(x)
            x = down(x)
        bottom = self.bottom(x)
        d = bottom
        feats: list[torch.Tensor] = []
        for conv, skip in zip(self.dec, reversed(skips)):
            d = conv(torch.cat([F.pixel_shuffle(d, UPSAMPLE), skip], dim=1))
            feats.append(d)
        return bottom, feats[::-1]


class DepthOutput(nn.Module):
    """1x1 conv head: features (B, C, h, w) -> depth (B, 1, h, w) metres."""

    def __init__(self, channels: int, cfg: SfMNetConfig):
        super().__init__()
        self.kind = cfg.depth_head
        self.conv = nn.Conv2d(channels, 1, 1)
        self.min_disp = 1.0 / cfg.max_depth_m
        self.max_disp = 1.0 / cfg.min_depth_m
        self.max_depth = cfg.max_depth_m
        nn.init.normal_(self.conv.weight, std=1e-3)
        if self.kind is DepthHead.SIGMOID_DISPARITY:
            frac = (1.0 / cfg.init_depth_m - self.min_disp) / (self.max_disp - self.min_disp)
            nn.init.constant_(self.conv.bias, float(torch.logit(torch.tensor(frac))))
        else:
            nn.init.constant_(self.conv.bias, 1.0)  # the paper's bias of 1

    def forward(self, feat: torch.Tensor) -> torch.Tensor:
        z = self.conv(feat)
        if self.kind is DepthHead.SIGMOID_DISPARITY:
            disp = self.min_disp + (self.max_disp - self.min_disp) * torch.sigmoid(z)
            return 1.0 / disp
        return (F.relu(z) + 1.0).clamp(max=self.max_depth)


def normalized_depth(depth: torch.Tensor, init_depth_m: float) -> torch.Tensor:
    """``depth`` (B, 1, h, w) metres, positive, rescaled per map so that its mean disparity
    (mean of 1 / depth) is 1 / ``init_depth_m`` (``SfMNetConfig.normalize_disparity``); same shape."""
    if depth.ndim != 4 or depth.shape[1] != 1:
        raise ValueError(f"depth must be (B, 1, h, w), got {tuple(depth.shape)}")
    return depth * (1.0 / depth).mean(dim=(2, 3), keepdim=True) * init_depth_m


class StructureNet(nn.Module):
    """Image (B, 3, H, W) in [0, 1] -> list of depths, scale s: (B, 1, H/2^s, W/2^s) metres."""

    def __init__(self, cfg: SfMNetConfig):
        super().__init__()
        self.trunk = UNet(3, cfg.structure_widths, norm=True)
        self.heads = nn.ModuleList(DepthOutput(cfg.structure_widths[s], cfg) for s in range(cfg.scales))
        self.normalize = cfg.normalize_disparity
        self.init_depth = cfg.init_depth_m
        self.flip_average = cfg.test_flip_average

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        _, feats = self.trunk(image - 0.5)
        depths = [head(feats[s]) for s, head in enumerate(self.heads)]
        if self.normalize:
            depths = [normalized_depth(d, self.init_depth) for d in depths]
        return depths

    def test_depth(self, image: torch.Tensor) -> torch.Tensor:
        """Depth (B, 1, H, W) metres of the finest scale for evaluation: with
        ``test_flip_average`` the harmonic mean of the depth of the image and the mirrored depth
        of the mirrored image (the mean of the two disparities), else the plain prediction."""
        depth = self(image)[0]
        if not self.flip_average:
            return depth
        mirrored = torch.flip(self(torch.flip(image, dims=[-1]))[0], dims=[-1])
        return 2.0 / (1.0 / depth + 1.0 / mirrored)


def correlation(f0: torch.Tensor, f1: torch.Tensor, max_disp: int) -> torch.Tensor:
    """Local correlation volume (FlowNetC's, without patches): for every displacement (dy, dx)
    in [-max_disp, max_disp]^2 (feature pixels), the channel sum of f0(y, x) * f1(y + dy, x + dx);
    f1 is zero outside its borders.

    f0, f1: (B, C, h, w), same shape. Returns (B, (2 max_disp + 1)^2, h, w); channel
    ``(dy + d) * (2 d + 1) + (dx + d)`` holds displacement (dy, dx). With per-pixel unit-norm
    features each value is a cosine similarity in [-1, 1].
    """
    if f0.dim() != 4 or f0.shape != f1.shape:
        raise ValueError(f"correlation needs two (B, C, h, w) maps of one shape, got {tuple(f0.shape)} and {tuple(f1.shape)}")
    if max_disp < 0:
        raise ValueError(f"max_disp must be >= 0, got {max_disp}")
    h, w = f0.shape[-2:]
    d = max_disp
    padded = F.pad(f1, (d, d, d, d))
    return torch.cat([(f0 * padded[..., dy:dy + h, dx:dx + w]).sum(dim=1, keepdim=True)
                      for dy in range(2 * d + 1) for dx in range(2 * d + 1)], dim=1)


class CorrPoseEncoder(nn.Module):
    """Pose encoder over a correlation volume: (B, 6, H, W) = cat(I_t, I_t+1) ->
    (B, widths[-1], H / 2^(down + L), W / 2^(down + L)), L = len(widths).

    Both frames go through one shared feature net (``down`` stride-2 3x3 convs, then a 3x3
    conv to ``feature_width`` channels), unit-normalised per pixel; their correlation over
    displacements up to ``max_disp`` feature pixels (:func:`correlation`) and frame t's
    features are concatenated, then stride-2 3x3 convs of ``widths``. No norm. The volume
    measures the apparent motion directly instead of leaving the network to learn it from
    stacked frames.
    """

    def __init__(self, widths: tuple[int, ...], feature_width: int, max_disp: int, down: int, act: str):
        super().__init__()
        layers: list[nn.Module] = []
        cin = 3
        for i in range(down):
            layers += [nn.Conv2d(cin, 16 * 2 ** i, 3, stride=2, padding=1), _activation(act)]
            cin = 16 * 2 ** i
        layers.append(nn.Conv2d(cin, feature_width, 3, padding=1))
        self.features = nn.Sequential(*layers)
        self.max_disp = max_disp
        layers, cin = [], (2 * max_disp + 1) ** 2 + feature_width
        for cout in widths:
            layers += [nn.Conv2d(cin, cout, 3, stride=2, padding=1), _activation(act)]
            cin = cout
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() != 4 or x.shape[1] != 6:
            raise ValueError(f"pair must be (B, 6, H, W), got {tuple(x.shape)}")
        f0, f1 = F.normalize(self.features(torch.cat([x[:, :3], x[:, 3:]], dim=0)), dim=1).chunk(2, dim=0)
        return self.net(torch.cat([correlation(f0, f1, self.max_disp), f0], dim=1))


@dataclass
class MotionOutput:
    """Motion-net outputs for a pair. Shapes: masks (B, K, H, W) in [0, 1]; cam_rot (B, 3, 3);
    cam_trans (B, 3) m; cam_pivot (B, 3) m; obj_rot (B, K, 3, 3); obj_trans (B, K, 3) m;
    obj_pivot (B, K, 3) m; cam_sines (B, 3); obj_sines (B, K, 3)."""

    masks: torch.Tensor
    cam_rot: torch.Tensor
    cam_trans: torch.Tensor
    cam_pivot: torch.Tensor
    cam_sines: torch.Tensor
    obj_rot: torch.Tensor
    obj_trans: torch.Tensor
    obj_pivot: torch.Tensor
    obj_sines: torch.Tensor

    def cam1_from_cam0(self) -> torch.Tensor:
        """(B, 4, 4) camera motion of the pair."""
        return G.motion_matrix(self.cam_rot, self.cam_trans, self.cam_pivot)


class MotionNet(nn.Module):
    """Pair (B, 6, H, W) = cat(I_t, I_t+1) -> :class:`MotionOutput` (frame t's camera to t+1's)."""

    def __init__(self, cfg: SfMNetConfig):
        super().__init__()
        self.cfg = cfg
        self.k = cfg.k
        widths = cfg.motion_widths
        own_pose = cfg.pose_net == "corr_encoder"  # an encoder of its own
        # The U-Net trunk feeds the masks, the pivot heat maps and the "unet_fc" pose head; with
        # an own pose encoder, no masks and no camera pivot (seq_nomasks in the CPU preset)
        # nothing reads it, so it is not built (and costs no time).
        self.trunk = (UNet(6, widths, norm=cfg.motion_batchnorm, act=cfg.motion_activation)
                      if self.k or cfg.camera_pivot or not own_pose else None)
        n_motions = 1 + self.k
        self.n_motions = n_motions
        # per motion: 3 sines, 3 translation, 1 pivot depth
        self.fc = self.pose_encoder = None
        if own_pose:
            self.pose_encoder = CorrPoseEncoder(cfg.corr_pose_widths, cfg.corr_feature_width, cfg.corr_max_disp,
                                                cfg.corr_downsample, cfg.motion_activation)
            self.motion_head = nn.Conv2d(cfg.corr_pose_widths[-1], n_motions * 7, 1)
        else:
            self.fc = nn.Sequential(nn.Linear(widths[-1], cfg.fc_width), _activation(cfg.motion_activation),
                                    nn.Linear(cfg.fc_width, cfg.fc_width), _activation(cfg.motion_activation))
            self.motion_head = nn.Linear(cfg.fc_width, n_motions * 7)
        nn.init.zeros_(self.motion_head.weight)
        nn.init.zeros_(self.motion_head.bias)
        self.pivot_heat = nn.Conv2d(widths[0], n_motions, 1) if self.trunk is not None else None
        self.mask_head = nn.Conv2d(widths[0], self.k, 1) if self.k else None
        if self.mask_head is not None:
            nn.init.constant_(self.mask_head.bias, cfg.mask_init_logit)
        # He initialisation of the trunk and the FC layers: with PyTorch's default init and no
        # batch norm the pooled features varied across inputs by ~1e-6 and the predicted motion
        # stayed the same for every pair through training.
        he = [mod for mod in (self.trunk, self.fc, self.pose_encoder) if mod is not None]
        for m in [m for mod in he for m in mod.modules()]:
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                nn.init.kaiming_normal_(m.weight, a=LEAKY_SLOPE if cfg.motion_activation == "leaky_relu" else 0.0,
                                        nonlinearity="leaky_relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        self.register_buffer("translation_prior", torch.tensor(cfg.translation_prior_m, dtype=torch.float32))

    def mask_logit_factor(self, step: int) -> float:
        return min(self.cfg.mask_logit_max, 1.0 + self.cfg.mask_logit_growth * float(step))

    def forward(self, pair: torch.Tensor, intr_n: torch.Tensor, step: int = 0) -> MotionOutput:
        """``pair`` (B, 6, H, W) in [0, 1]; ``intr_n`` (B, 4) normalised intrinsics (for the
        pivots); ``step`` the training step (the masks' logit factor)."""
        b, c, h, w = pair.shape
        if c != 6:
            raise ValueError(f"pair must be (B, 6, H, W), got {tuple(pair.shape)}")
        cfg = self.cfg
        bottom, feats = self.trunk(pair - 0.5) if self.trunk is not None else (None, None)
        if self.pose_encoder is not None:
            raw = self.motion_head(self.pose_encoder(pair - 0.5)).mean(dim=(2, 3)).view(b, self.n_motions, 7)
        else:
            raw = self.motion_head(self.fc(bottom.mean(dim=(2, 3)))).view(b, self.n_motions, 7)
        masks = (torch.sigmoid(self.mask_head(feats[0]) * self.mask_logit_factor(step)) if self.k
                 else pair.new_zeros(b, 0, h, w))
        sines = (cfg.rotation_scale * raw[..., 0:3]).clamp(-1.0, 1.0)
        scale = torch.tensor([cfg.translation_scale] + [cfg.object_translation_scale] * self.k,
                             dtype=pair.dtype, device=pair.device).view(1, -1, 1)
        trans = scale * raw[..., 3:6]
        trans = torch.cat([trans[:, :1] + self.translation_prior.to(pair.dtype), trans[:, 1:]], dim=1)
        pivot_z = F.softplus(raw[..., 6]) + PIVOT_DEPTH_OFFSET_M  # (B, M)
        if self.pivot_heat is not None:
            # pivots: softmax heat map -> expected pixel -> back-projected at pivot_z
            heat = self.pivot_heat(feats[0]).view(b, self.n_motions, h * w).softmax(dim=-1)
            grid = G.pixel_grid(h, w, device=pair.device, dtype=pair.dtype).view(2, h * w)
            exp_xy = torch.einsum("bmn,cn->bmc", heat, grid)  # (B, M, 2) pixels
            cx, cy, fx, fy = (intr_n[:, i].view(b, 1) for i in range(4))
            px = (exp_xy[..., 0] / w - cx) / fx * pivot_z
            py = (exp_xy[..., 1] / h - cy) / fy * pivot_z
            pivots = torch.stack([px, py, pivot_z], dim=-1)
        else:  # only the camera motion, whose pivot is off (zeroed below)
            pivots = torch.stack([pivot_z, pivot_z, pivot_z], dim=-1)
        if not cfg.camera_pivot:
            # multiplied by zero rather than replaced, so every parameter stays in the graph
            # (DistributedDataParallel requires a gradient for each one)
            pivots = torch.cat([pivots[:, :1] * 0.0, pivots[:, 1:]], dim=1)
        rots = G.euler_sines_to_rotmat(sines)
        return MotionOutput(masks=masks, cam_rot=rots[:, 0], cam_trans=trans[:, 0], cam_pivot=pivots[:, 0],
                            cam_sines=sines[:, 0], obj_rot=rots[:, 1:], obj_trans=trans[:, 1:],
                            obj_pivot=pivots[:, 1:], obj_sines=sines[:, 1:])


class SfMNet(nn.Module):
    """Both networks in one module (one DDP wrapper, one state_dict).

    The stereo variant has no motion network: its camera motion is the known baseline.
    """

    def __init__(self, cfg: SfMNetConfig):
        super().__init__()
        self.cfg = cfg
        self.structure = StructureNet(cfg)
        self.motion = MotionNet(cfg) if cfg.variant.value != "stereo" else None

    def forward(self, image_t: torch.Tensor, image_t1: torch.Tensor | None, intr_n: torch.Tensor, step: int = 0,
                depth_of_t1: bool = False, image_tm1: torch.Tensor | None = None):
        """Returns (depths of t per scale, motion output or None, depths of t+1 per scale or None,
        motion output of the pair (t-1, t) in time order or None).

        ``image_t``, ``image_t1`` (B, 3, H, W) in [0, 1]; ``intr_n`` (B, 4); ``image_tm1``
        (B, 3, H, W): frame t-1, for the ``min_reprojection`` option (sequence variants); its
        pair goes through the same motion network here so that DistributedDataParallel sees
        every use of the weights.
        """
        depths = self.structure(image_t)
        motion = motion_prev = None
        depths_t1 = None
        if self.motion is not None and image_t1 is not None:
            motion = self.motion(torch.cat([image_t, image_t1], dim=1), intr_n, step)
        if self.motion is not None and image_tm1 is not None:
            motion_prev = self.motion(torch.cat([image_tm1, image_t], dim=1), intr_n, step)
        if depth_of_t1 and image_t1 is not None:
            depths_t1 = self.structure(image_t1)
        return depths, motion, depths_t1, motion_prev
