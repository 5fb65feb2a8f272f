"""SfM-Net (Vijayanarasimhan et al., 2017) in PyTorch.

Modules, one job each:

* :mod:`.geometry` - differentiable back-projection (the paper's normalised intrinsics),
  Euler-sine rotations, masked object motions and camera motion (pivot readings named in
  :class:`.geometry.PivotMode`), projection, flow, backward warping.
* :mod:`.networks` - structure and motion networks (:class:`.networks.SfMNet`).
* :mod:`.losses` - every loss term and the weighted total :func:`.losses.sfmnet_losses`.
* :mod:`.ground` - the flat-ground bound and the straight-ground prior on depth (the ``ground_bound``
  and ``ground_straight`` terms, off in the presets).
* :mod:`.contact` - the ground-contact prior on objects' depth (the ``contact_prior`` term, off
  in the presets) and the regions it applies to.
* :mod:`.upright` - the upright-faces prior on off-ground depth (the ``upright_faces`` term, off
  in the presets).
* :mod:`.config` - :class:`.config.SfMNetConfig`, presets ``cpu_small`` / ``paper``, modes
  ``self`` / ``depth`` / ``egomotion``.
* :mod:`.data` - torch datasets of frame pairs / stereo pairs from :class:`sfmbench.types.Sequence`.
* :mod:`.train` - :func:`.train.train` (single process or DDP under torchrun), checkpoints.
* :mod:`.method` - the registry methods ``sfmnet_stereo``, ``sfmnet_seq_masks``,
  ``sfmnet_seq_nomasks``.
* :mod:`.toy_scene` - an analytic street for unit tests.

Choices where the paper leaves one open (all named options in :class:`.config.SfMNetConfig`):

* Pivot reading: ``PivotMode.ABOUT_PIVOT`` (SE3-Nets, ``R (X - p) + p + t``) by default; the
  printed ``R (X - p) + t`` is ``PivotMode.PAPER_PRINTED``. The camera pivot is off in the CPU
  preset (it only re-parameterises the translation) and on in the paper preset.
* Depth head: ``sigmoid_disparity`` with its bias set for an initial depth of 10 m in the CPU
  preset (with the paper's ReLU head nothing learned in the probes); ``paper_relu`` in the
  paper preset.
* Photometric loss: 0.85 DSSIM + 0.15 L1 at 4 scales on average-pooled images (CPU preset); L1
  at full resolution (paper preset). Smoothness: edge-aware first order on mean-normalised
  disparity (CPU) or second-order depth (paper).
* Auto-masking (monodepth2: a pixel counts only where the warped source beats the unwarped
  one): on in the CPU preset's sequence variants from step 150 (``auto_mask``,
  ``auto_mask_from_step``), off for stereo and in the paper preset. It drops what moves with the
  camera (the built-in streets' lead vehicle, which monocular training otherwise puts about
  twice too far); from step 0 it stalled the pose network on two of three seeds.
* Sequence variants in the CPU preset: frame t-1 as a second source with monodepth2's
  per-pixel minimum (``min_reprojection``); the pair (t-1, t) goes through the motion net in
  time order and its inverted camera motion warps t-1. Without it the fully self-supervised
  pose net tilted its heading upwards, twice as far as the built-in test drives' cameras are
  pitched on average, and the depth of the road and the far street came out distorted
  (benchmarks/sfmnet_learning.py reports heading and rotation errors).
* Scale of the fully self-supervised sequence variants in the CPU preset: each depth map's
  mean disparity is fixed at 1 / ``init_depth_m`` (``normalize_disparity``), on exactly when no
  loss term fixes the metric scale (refused with one). Without it the built-in streets' scene
  shrank to 0.39 of its size while the pixels with little parallax (far, near the image
  centre) kept their initial depth, which compressed the depth range; with it the fully
  self-supervised depth error fell by about a third (benchmarks/sfmnet_learning.py).
* Test time in the CPU preset: depth averaged in disparity with the mirrored image's
  (``test_flip_average``, Godard et al.'s post-processing without the border ramp).
* Motion network without batch norm, leaky ReLU, He init in the CPU preset; camera motion =
  prior + scale x network output (rotation x0.1, translation x0.05); the sequence variants'
  default prior is 0.6 m forward a frame (cam1_from_cam0 translation (0, 0, -0.6)), a named
  motion prior; ``translation_prior_m = (0, 0, 0)`` is the fully self-supervised setting.
* Pose: in the CPU preset from its own encoder over a local correlation volume of the two
  frames' features (``pose_net="corr_encoder"``, FlowNetC's correlation before SfMLearner-style
  stride-2 convs). The paper's FC layers over the motion U-Net's coarsest features
  (``"unet_fc"``, paper preset) predicted the same yaw for every pair even under ego-motion
  supervision; a plain conv encoder over the stacked pair (``"conv_encoder"``, SfMLearner's
  shape) learned the 40 built-in training drives and barely beat the identity rotation on the
  test drives, even with ground-truth depth (benchmarks/sfmnet_pose_learning.py).
* Learning rate x0.1 for the last 30 % of the steps in the CPU preset (``lr_decay_at``).
* Mask logits start at ``mask_init_logit`` (-2 in the dataclass, -1 in the CPU preset's
  ``seq_masks``, with object translations at 0.05 x output) and are multiplied by
  ``min(5, 1 + 1e-3 step)``. Known weakness (measured): at -2 / 0.01 the masks collapsed to
  zero on the built-in streets; at -1 / 0.05 with frame t+1 as the only source they stayed
  alive and lowered the moving-pixel depth error against ``seq_nomasks`` in every seed tried
  (with an earlier pose encoder), but covered a smaller share of the moving pixels than of the
  static ones, so they did not segment the moving objects; with the CPU preset's
  ``min_reprojection`` they collapse (no test pixel above 0.5) and ``seq_masks`` has the higher
  moving-pixel error (docs/sfmnet_learning.md).
* Stereo pairs in the loss of the sequence variants (``weights.photometric_stereo``,
  monodepth2's "MS" training): off in the presets (the paper's rows are monocular); a row that
  uses it is named ``stereo``-supervised.
* Sequence variants' warm start (method option ``warm_start="stereo"``): the structure net
  starts from ``sfmnet_stereo``; off by default (the paper's rows are fully self-supervised).
"""
