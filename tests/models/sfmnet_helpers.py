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
