"""Helpers shared by the SfM-Net tests (registered in conftest.py as ``sfmbench_test_sfmnet``)."""
from __future__ import annotations

import torch

from sfmbench.models.sfmnet.data import FLIP_PROBABILITY
from sfmbench.models.sfmnet.networks import MotionOutput


def camera_motion(cam1_from_cam0: torch.Tensor, height: int, width: int, k: int = 0) -> MotionOutput:
    """A motion-net output that moves the camera by ``cam1_from_cam0`` (B, 4, 4) (no pivot) and
    has ``k`` masks of zeros whose objects stay still (identity rotation, no translation); the
    dtype and batch size are those of ``cam1_from_cam0``."""
    b, dt = cam1_from_cam0.shape[0], cam1_from_cam0.dtype
    z = lambda *shape: torch.zeros(*shape, dtype=dt)  # noqa: E731
    return MotionOutput(masks=z(b, k, height, width), cam_rot=cam1_from_cam0[:, :3, :3],
                        cam_trans=cam1_from_cam0[:, :3, 3], cam_pivot=z(b, 3), cam_sines=z(b, 3),
                        obj_rot=torch.eye(3, dtype=dt).expand(b, k, 3, 3), obj_trans=z(b, k, 3),
                        obj_pivot=z(b, k, 3), obj_sines=z(b, k, 3))


def flipping_seed() -> int:
    """The first generator seed for which :func:`~sfmbench.models.sfmnet.data.augment_pair` flips
    the sample (its first uniform draw below ``FLIP_PROBABILITY``)."""
    return next(s for s in range(100) if torch.rand(4, generator=torch.Generator().manual_seed(s))[0] < FLIP_PROBABILITY)


def pooled_photometric(batch: dict, depth: torch.Tensor, cfg, motion, factor: int):
    """The photometric error (B, 1, h, w) of frame t against frame t+1 warped with ``depth`` (at
    the images' size pooled by ``factor``; 1: the input scale) and ``motion``, and the warp's
    validity: what the loss computes at that scale before any masking (the intrinsics rescaled
    to that size)."""
    import torch.nn.functional as F

    from sfmbench.models.sfmnet import geometry as G
    from sfmbench.models.sfmnet import losses as L

    t, t1 = F.avg_pool2d(batch["image_t"], factor), F.avg_pool2d(batch["image_t1"], factor)
    intr = G.rescale_normalized_intrinsics(batch["intr_n"], tuple(batch["image_t"].shape[-2:]), tuple(t.shape[-2:]))
    geo = L.pair_geometry(depth, t1, intr, cfg, motion)
    return L.photometric_error(t, geo.warped, cfg.ssim, cfg.ssim_alpha), geo.valid


def losses_with_term(term: str, weight: float, depth: torch.Tensor, height: int, width: int, seed: int = 5):
    """The SfM-Net loss of ``depth`` (1, 1, height, width) float64 on the first pair of a toy street
    (its true camera motion, one scale, no min-reprojection or auto-masking), with the weight of
    ``term`` at 0 and at ``weight``: (total_off, terms_off, total_on, terms_on, batch, motion)."""
    import dataclasses

    from sfmbench.models.sfmnet import losses as L
    from sfmbench.models.sfmnet.config import make_config
    from sfmbench.models.sfmnet.data import SequencePairs
    from sfmbench.models.sfmnet.toy_scene import toy_street

    street = toy_street(3, height, width, seed=seed)
    batch = {k: v.unsqueeze(0).double() for k, v in SequencePairs([street], height, width)[0].items()}
    motion = camera_motion(batch["cam1_from_cam0"], height, width)
    off = make_config("cpu_small", "seq_nomasks", height=height, width=width, min_reprojection=False, auto_mask=False,
                      multi_scale=False)
    on = dataclasses.replace(off, weights=dataclasses.replace(off.weights, **{term: weight}))
    total_off, terms_off, _ = L.sfmnet_losses(off, batch, [depth], motion)
    total_on, terms_on, _ = L.sfmnet_losses(on, batch, [depth], motion)
    return total_off, terms_off, total_on, terms_on, batch, motion
