"""SfM-Net (Vijayanarasimhan et al., 2017, arXiv:1704.07804) in PyTorch.

Where the paper is in the code:

============================================  =================================================
The paper                                     The code
============================================  =================================================
back-projection with normalised intrinsics    :func:`.geometry.backproject`
X = d (x/w - cx, y/h - cy, f) / f
masked object motions                         :func:`.geometry.apply_object_motions`
X' = X + sum_k m_k (R_k (X - p_k) + t_k - X)
camera motion X'' = R_c (X' - p_c) + t_c      :func:`.geometry.rigid_transform`,
                                              :func:`.geometry.motion_matrix`
rotations from three Euler sines, Rx Ry Rz    :func:`.geometry.euler_sines_to_rotmat`
projection and optical flow                   :func:`.geometry.project`, :func:`.geometry.flow_from_points`
spatial-transformer warp of I_t+1 back to I_t :func:`.geometry.warp_backward`
structure network: conv/deconv, depth         :class:`.networks.StructureNet`, :class:`.networks.UNet`,
ReLU + bias 1, clipped at 100                 :class:`.networks.DepthOutput`
motion network: K sigmoid masks (logits x a   :class:`.networks.MotionNet`, :class:`.networks.MotionOutput`
growing factor), two FC layers, pivots as
softmax heat maps
L1 photometric error                          :func:`.losses.photometric_error`, :func:`.losses.sfmnet_losses`
forward-backward depth consistency            :func:`.losses.fb_depth_consistency`
|d_t + W_t - d_t+1(x + U, y + V)|
smoothness of depth (second order), flow and  :func:`.losses.smoothness_second_order`,
masks                                         :func:`.losses.smoothness_first_order`
depth and camera-motion supervision           :func:`.losses.depth_supervision`, :func:`.losses.egomotion_supervision`
variants: stereo pairs, sequence with / with- :class:`.config.Variant`; :mod:`.method` (the registry rows)
out motion masks
the paper's sizes and loss weights            :func:`.config.paper`
============================================  =================================================

The paper's optional flow supervision is not here: no preset or table row uses it (it runs at
the git tag ``research-record-2026-12``).

Choices where the paper leaves one open: the pivot is read as SE3-Nets do, ``R (X - p) + p + t``
(the printed ``R (X - p) + t`` would only re-parameterise t; :mod:`.geometry`); the motion
network pools its coarsest features before the FC layers (the flattened bottleneck would hold
most of the parameters). What the field added since, in the CPU preset (:func:`.config.cpu_small`):
a sigmoid-disparity head, SSIM at four scales, edge-aware disparity smoothness, a
correlation-volume pose encoder, frame t-1 as a second source (per-pixel minimum), auto-masking,
a fixed mean disparity for the fully self-supervised rows, and flip-averaged test depth. What each
buys, and every option that was tried and removed, is in ``docs/sfmnet_learning.md``.

Modules, one job each: :mod:`.geometry` (differentiable geometry), :mod:`.networks`,
:mod:`.losses` (every term and the weighted total), :mod:`.config` (presets ``cpu_small`` /
``paper``, modes ``self`` / ``depth`` / ``egomotion``), :mod:`.data` (training pairs from
:class:`sfmbench.types.Sequence`), :mod:`.train` (single process or DDP under torchrun,
checkpoints), :mod:`.method` (the registry methods ``sfmnet_stereo``, ``sfmnet_seq_masks``,
``sfmnet_seq_nomasks``), :mod:`.toy_scene` (an analytic street for unit tests).
"""
