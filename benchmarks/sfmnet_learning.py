"""Does SfM-Net learn depth on the built-in street scenes? (a benchmark script, not a test)

Trains each SfM-Net variant through the registry (``create_model("sfmnet_<variant>",
profile=...)``) on the built-in KITTI-raw training split and scores depth on the test split
against the ``const_depth`` and ``layout_prior`` floors:

* ``si_log``: scale-invariant log RMSE per image (Eigen et al., lambda = 1), averaged over
  test frames; depth caps 1e-3..80 m on the ground truth.
* ``si_log_moving``: the same per-image log residual, with the image's mean log ratio removed
  over *all* valid pixels, but its RMS taken over moving-object pixels only (exact instance
  masks from ``sfmbench_gt``): how wrong the moving objects are relative to the scene.
* ``moving_log_bias``: the mean of that residual over the moving-object pixels (natural log;
  > 0: the moving objects are predicted too far relative to the scene, as monocular training
  puts a vehicle that moves with the camera; +0.69 is twice too far).
* ``si_log_static``: si_log over the pixels that are not on moving objects only (the image's
  scale taken from those pixels too): the depth of the rigid scene, which the camera motion
  alone explains.
* ``vs_layout``: si_log relative to the layout prior's (target: <= 0.70).
* ``static_log_slope`` and ``static_depth_bins`` (:func:`static_depth_bins`): the static
  pixels' error by true depth (its bias, RMS and share of the squared error per bin) and the
  slope of centred log prediction on centred log truth (below 1: the depth range is compressed).
* ``si_log_if_right`` (:func:`si_log_if_right`): ``si_log`` with the moving objects, the far
  static scene (>= 40 m true depth) or both set to the truth at the image's scale: how far the
  parts that two frames leave open (a freely moving object's depth, the far scene near the
  focus of expansion) stand between a run and the target.
* ``moving_by_image_motion`` (:func:`moving_by_image_motion`): the moving-object pixels split by
  their true image motion (``sfmbench_gt`` flow, pixels a frame at the recorded resolution):
  below 2 px (little image motion, as of a vehicle driving ahead at the camera's speed, which
  no motion cue places) and the rest (which object motions could explain); pooled bias and RMS
  of the residual of ``si_log_moving``.
* ``mask_any_frac`` (runs with motion masks): fraction of test pixels where some mask is above
  0.5; near 0 means the masks collapsed and the variant ran as ``seq_nomasks`` does, unless
  ``mask_mean`` (the mean mask value) is well above 0 with a small ``mask_spatial_sd`` (the
  per-image standard deviation of each mask, averaged): masks spread evenly over the image add
  one more global motion instead of segmenting.
  ``mask_on_moving`` / ``mask_on_static``: the same fraction over the moving-object pixels and
  over the rest (masks that found the moving objects have the first far above the second).
* ``rot_err_deg``, ``t_dir_err_deg`` (runs that predict camera motion): mean rotation angle of
  ``inv(gt) est`` and mean angle between the estimated and ground-truth translation directions
  (``metrics.pose.translation_direction_error_deg``) over the test pairs; ``t_dir_y`` is the
  mean vertical component of the estimated unit translation (y down), ``t_dir_y_rmse`` the
  RMS of its difference from the ground truth's per pair. The built-in streets' cameras are
  pitched by up to 2.5 degrees, so the truth is not 0 (the 6 test drives' mean is printed with
  the floors): a network that explains the road's depth gradient by tilting its heading, or
  that never learns the pitch, shows it here. The floors printed beside them: the identity
  rotation's error and a constant straight-ahead heading's (:func:`pose_floors`).

Usage::

    python benchmarks/sfmnet_learning.py [--data-root DIR] [--profile default] [--steps N]
        [--runs stereo,seq_nomasks,seq_masks,seq_masks_stereo_loss,...] [--seed 0 | --seeds 0,1,2] [--work DIR]
        [--json OUT.json] [--data-preset default|more_train]

Without ``--data-root`` the built-in scenes (``--data-preset``, ``default`` unless told, seed 0)
are written to ``--work``/data (``--work``/data_PRESET for another preset). ``more_train`` has
the same test frames and four times the training drives. Runs (name -> variant, overrides,
what the table row must say) are listed in :data:`RUNS`.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

MIN_DEPTH_M, MAX_DEPTH_M = 1e-3, 80.0
TARGET_RATIO = 0.70

#: name -> (registry model, config, what it uses beyond the images)
_NO_PRIOR = {"translation_prior_m": [0.0, 0.0, 0.0]}
_PRIOR = "motion prior: t = (0,0,-0.6 m) + 0.05 x net"
#: stereo warm start: the structure net starts from sfmnet_stereo (trained first, same steps),
#: and is frozen for the first WARM_FROZEN_STEPS steps while the pose network catches up
WARM_FROZEN_STEPS = 200
_WARM = {"warm_start": "stereo", "overrides": {**_NO_PRIOR, "structure_frozen_steps": WARM_FROZEN_STEPS}}
#: stereo pairs in the loss beside the temporal pair (monodepth2's "MS"): no motion prior
_STEREO_LOSS = {**_NO_PRIOR, "weights": {"photometric_stereo": 1.0}}
#: the true camera motion in the loss (a diagnostic), and with frame t+1 as the only source and no
#: auto-masking (nothing but the masks can then explain a moving object)
_GTCAM = {**_NO_PRIOR, "camera_motion_gt": True}
_GTCAM_PLAIN = {**_GTCAM, "min_reprojection": False, "auto_mask": False}
_PLAIN = "frame t+1 as the only source, no auto-masking"
_STEREO_LOSS_USES = "stereo pairs in the loss (known baseline)"
#: seq_masks' object translations as per-pixel fields, regularised (sparsity, smoothness)
_DENSE_OVERRIDES = {"object_motion_head": "dense_translation",
                    "weights": {"object_motion_sparsity": 1e-2, "object_motion_smooth": 1e-3}}
_DENSE = "object translations per pixel, sparse and smooth"
_CAMFRAME = "object motions relative to the camera"


def _ablation(variant: str, what: str, **overrides) -> tuple[str, dict, str]:
    """A fully self-supervised run of ``sfmnet_<variant>`` (no motion prior) with ``overrides``;
    its table row says "none; <what>"."""
    return f"sfmnet_{variant}", {"overrides": {**_NO_PRIOR, **overrides}}, f"none; {what}"


def _gtcam(variant: str, what: str | None, base: dict, **overrides) -> tuple[str, dict, str]:
    """A run of ``variant`` with the true camera motion in the loss (``base``: :data:`_GTCAM` or
    :data:`_GTCAM_PLAIN`) and further ``overrides``; ``what`` names them in the row."""
    uses = "ground-truth camera motion in the loss" + (f"; {what}" if what else "")
    return f"sfmnet_{variant}", {"overrides": {**base, **overrides}}, uses


#: the true moving objects in the loss with the ground-contact prior on them, its horizon held at the
#: predicted camera motion's focus of expansion (the ceiling of a segmentation; a diagnostic)
_GT_CONTACT_FOE = {**_NO_PRIOR, "object_masks_gt": True, "contact_regions": "object_masks",
                   "contact_horizon": "camera_motion", "weights": {"contact_prior": 0.1}}
_GT_CONTACT_FOE_USES = ("ground-truth moving-object masks in the loss; ground-contact prior 0.1 on them, its horizon at "
                        "the predicted camera motion's")
RUNS: dict[str, tuple[str, dict, str]] = {
    "stereo": ("sfmnet_stereo", {}, "stereo baseline (known)"),
    "seq_nomasks": ("sfmnet_seq_nomasks", {"overrides": _NO_PRIOR}, "none (fully self-supervised)"),
    "seq_masks": ("sfmnet_seq_masks", {"overrides": _NO_PRIOR}, "none (fully self-supervised)"),
    "seq_nomasks_stereo_init": ("sfmnet_seq_nomasks", _WARM, "structure net warm-started by the stereo variant"),
    "seq_masks_stereo_init": ("sfmnet_seq_masks", _WARM, "structure net warm-started by the stereo variant"),
    "seq_nomasks_stereo_loss": ("sfmnet_seq_nomasks", {"overrides": _STEREO_LOSS}, _STEREO_LOSS_USES),
    "seq_masks_stereo_loss": ("sfmnet_seq_masks", {"overrides": _STEREO_LOSS}, _STEREO_LOSS_USES),
    "seq_nomasks_prior": ("sfmnet_seq_nomasks", {}, _PRIOR),
    "seq_masks_prior": ("sfmnet_seq_masks", {}, _PRIOR),
    "seq_nomasks_unet_fc": _ablation("seq_nomasks", "pose from FC over the motion U-Net (the paper's head)",
                                     pose_net="unet_fc"),
    "seq_nomasks_depthsup": ("sfmnet_seq_nomasks", {"mode": "depth", "overrides": _NO_PRIOR}, "depth supervision"),
    "seq_nomasks_no_normdisp": _ablation("seq_nomasks", "disparity not normalised", normalize_disparity=False),
    "seq_masks_no_normdisp": _ablation("seq_masks", "disparity not normalised", normalize_disparity=False),
    "seq_masks_one_source": _ablation("seq_masks", "frame t+1 as the only source", min_reprojection=False),
    "seq_nomasks_one_source": _ablation("seq_nomasks", "frame t+1 as the only source", min_reprojection=False),
    "seq_nomasks_corr_coords": _ablation("seq_nomasks", "pose encoder with camera coordinates", corr_coords=True),
    "seq_masks_corr_coords": _ablation("seq_masks", "pose encoder with camera coordinates", corr_coords=True),
    # what each of the preset's photometric and depth-head choices buys, one switched back at a time
    "stereo_no_ssim": ("sfmnet_stereo", {"overrides": {"ssim": False}},
                       "stereo baseline (known); plain L1 photometric error"),
    "seq_nomasks_no_ssim": _ablation("seq_nomasks", "plain L1 photometric error", ssim=False),
    "seq_masks_no_ssim": _ablation("seq_masks", "plain L1 photometric error", ssim=False),
    "stereo_no_smooth": ("sfmnet_stereo", {"overrides": {"weights": {"smooth_disp_edge": 0.0}}},
                         "stereo baseline (known); no disparity smoothness"),
    "seq_nomasks_no_smooth": _ablation("seq_nomasks", "no disparity smoothness", weights={"smooth_disp_edge": 0.0}),
    "stereo_relu_head": ("sfmnet_stereo", {"overrides": {"depth_head": "paper_relu"}},
                         "stereo baseline (known); the paper's ReLU depth head"),
    "seq_nomasks_relu_head": _ablation("seq_nomasks", "the paper's ReLU depth head", depth_head="paper_relu"),
    "seq_nomasks_smooth_x3": _ablation("seq_nomasks", "disparity smoothness 3e-3", weights={"smooth_disp_edge": 3e-3}),
    "seq_nomasks_smooth_x10": _ablation("seq_nomasks", "disparity smoothness 1e-2", weights={"smooth_disp_edge": 1e-2}),
    "seq_nomasks_norm_logmean": _ablation("seq_nomasks", "each depth map's mean log depth fixed (not its mean disparity)",
                                          normalize_statistic="mean_log_depth"),
    "seq_nomasks_norm_median": _ablation("seq_nomasks", "each depth map's median log depth fixed (not its mean disparity)",
                                         normalize_statistic="median_log_depth"),
    "seq_nomasks_gtdrop": ("sfmnet_seq_nomasks", {"overrides": {**_NO_PRIOR, "moving_pixels_gt_dropped": True}},
                           "true moving pixels out of the photometric term (diagnostic)"),
    "seq_nomasks_lr_x2": _ablation("seq_nomasks", "learning rate 2e-3", lr=2e-3),
    "seq_nomasks_lr_x05": _ablation("seq_nomasks", "learning rate 5e-4", lr=5e-4),
    "seq_nomasks_smooth_x03": _ablation("seq_nomasks", "disparity smoothness 3e-4", weights={"smooth_disp_edge": 3e-4}),
    "seq_masks_mask_logit0": _ablation("seq_masks", "masks start at 0.5", mask_init_logit=0.0),
    "seq_nomasks_small_pose": _ablation("seq_nomasks", "pose convs of half the width",
                                        corr_pose_widths=[32, 64, 128, 128]),
    "seq_nomasks_no_automask": _ablation("seq_nomasks", "auto-masking off", auto_mask=False),
    "seq_masks_no_automask": _ablation("seq_masks", "auto-masking off", auto_mask=False),
    "seq_nomasks_automask_450": _ablation("seq_nomasks", "auto-masking from step 450", auto_mask_from_step=450),
    "seq_masks_automask_450": _ablation("seq_masks", "auto-masking from step 450", auto_mask_from_step=450),
    "seq_nomasks_smooth2": _ablation("seq_nomasks", "second-order disparity smoothness 1e-3",
                                     weights={"smooth_disp_edge": 0.0, "smooth_disp2_edge": 1e-3}),
    "seq_nomasks_smooth2_x10": _ablation("seq_nomasks", "second-order disparity smoothness 1e-2",
                                         weights={"smooth_disp_edge": 0.0, "smooth_disp2_edge": 1e-2}),
    "seq_nomasks_upscale2": _ablation("seq_nomasks", "finest photometric term at 2 x the input resolution",
                                      photometric_upscale=2),
    "seq_masks_upscale2": _ablation("seq_masks", "finest photometric term at 2 x the input resolution",
                                    photometric_upscale=2),
    "seq_nomasks_scales2": _ablation("seq_nomasks", "photometric terms at 2 scales", num_scales=2),
    "seq_nomasks_scales1": _ablation("seq_nomasks", "photometric term at the input scale only", num_scales=1),
    "seq_nomasks_automask_margin": _ablation("seq_nomasks", "auto-masking with a 10 % margin", auto_mask_margin=0.1),
    "seq_nomasks_batch8_margin": _ablation("seq_nomasks", "batch 8; auto-masking with a 10 % margin", batch_size=8,
                                           auto_mask_margin=0.1),
    "seq_nomasks_batch8": _ablation("seq_nomasks", "batch 8", batch_size=8),
    "seq_nomasks_wide": _ablation("seq_nomasks", "structure net widths 16..256", structure_widths=(16, 32, 64, 128, 256)),
    "seq_nomasks_structure_coords": _ablation("seq_nomasks", "image row as a fourth input of the structure net",
                                              structure_coords=True),
    "seq_nomasks_egosup": ("sfmnet_seq_nomasks", {"mode": "egomotion", "overrides": _NO_PRIOR},
                           "camera-motion supervision"),
    # diagnostics: the depth (and masks) trained against the true camera motion; the pose net
    # gets no signal, so these rows' camera-motion errors are those of an untrained network
    "seq_nomasks_gtcam": _gtcam("seq_nomasks", None, _GTCAM),
    "seq_masks_gtcam": _gtcam("seq_masks", None, _GTCAM),
    # ... with frame t+1 as the only source (its object motions then explain every pixel), and
    # also without auto-masking
    "seq_masks_gtcam_one_source": _gtcam("seq_masks", "frame t+1 as the only source", _GTCAM, min_reprojection=False),
    "seq_masks_gtcam_plain": _gtcam("seq_masks", _PLAIN, _GTCAM_PLAIN),
    # ... and the masks without the growing logit factor and the mask smoothness, or with 10 x
    # the object translations' output scale and masks starting at 0.5
    "seq_masks_gtcam_plain_free": _gtcam("seq_masks", f"{_PLAIN}; masks without logit growth or smoothness",
                                         _GTCAM_PLAIN, mask_logit_growth=0.0, weights={"smooth_mask": 0.0}),
    "seq_masks_gtcam_plain_obj10": _gtcam("seq_masks", f"{_PLAIN}; object translations at 10 x output scale, masks "
                                          "from 0.5", _GTCAM_PLAIN, object_translation_scale=0.5, mask_init_logit=0.0),
    # object motions pooled from per-pixel estimates with each mask as weights
    "seq_masks_objpool": _ablation("seq_masks", "object motions mask-pooled from per-pixel estimates",
                                   object_motion_head="mask_pooled"),
    "seq_masks_gtcam_plain_objpool": _gtcam("seq_masks", f"{_PLAIN}; object motions mask-pooled from per-pixel "
                                            "estimates", _GTCAM_PLAIN, object_motion_head="mask_pooled"),
    # object translations per pixel (Li et al. 2020's residual translation field, gated by the
    # masks) with that paper's regularisers of the object displacement field
    "seq_masks_dense": _ablation("seq_masks", _DENSE, **_DENSE_OVERRIDES),
    "seq_masks_dense_masks_on": _ablation("seq_masks", f"{_DENSE}; masks start at 0.73", mask_init_logit=1.0,
                                          **_DENSE_OVERRIDES),
    "seq_masks_dense_masks_on_sparse10": _ablation(
        "seq_masks", f"{_DENSE} (x 10); masks start at 0.73", mask_init_logit=1.0,
        **{**_DENSE_OVERRIDES, "weights": {"object_motion_sparsity": 0.1, "object_motion_smooth": 1e-2}}),
    "seq_masks_gtcam_plain_dense": _gtcam("seq_masks", f"{_PLAIN}; {_DENSE}", _GTCAM_PLAIN, **_DENSE_OVERRIDES),
    # the true moving-object masks in the loss (a diagnostic: can the object motions and the depth
    # use a segmentation at all?): the mask-pooled head (each object's motion pooled under its
    # mask), that head relative to the camera, and the preset's global head
    "seq_masks_gtmasks_objpool": ("sfmnet_seq_masks", {"overrides": {**_NO_PRIOR, "object_masks_gt": True,
                                                                    "object_motion_head": "mask_pooled"}},
                                  "ground-truth moving-object masks in the loss; object motions mask-pooled"),
    "seq_masks_gtmasks_camframe_objpool": (
        "sfmnet_seq_masks", {"overrides": {**_NO_PRIOR, "object_masks_gt": True, "object_motion_head": "mask_pooled",
                                           "object_motion_frame": "camera"}},
        "ground-truth moving-object masks in the loss; object motions mask-pooled and relative to the camera"),
    "seq_masks_gtmasks_global": ("sfmnet_seq_masks", {"overrides": {**_NO_PRIOR, "object_masks_gt": True}},
                                 "ground-truth moving-object masks in the loss"),
    # object motions relative to the camera (zero output: the object rides along with the
    # camera), the masks starting low because at zero output they now hold pixels still
    "seq_masks_camframe": _ablation("seq_masks", f"{_CAMFRAME}; masks start at 0.047", object_motion_frame="camera",
                                    mask_init_logit=-3.0),
    "seq_masks_camframe_m2": _ablation("seq_masks", f"{_CAMFRAME}; masks start at 0.12", object_motion_frame="camera",
                                       mask_init_logit=-2.0),
    # ... with the object translations held near zero (riding along) unless masked pixels pay
    "seq_masks_camframe_l1": _ablation("seq_masks", f"{_CAMFRAME}; masks start at 0.12; object translation L1 1e-2",
                                       object_motion_frame="camera", mask_init_logit=-2.0,
                                       weights={"object_translation_l1": 1e-2}),
    "seq_masks_camframe_pooled_l1": _ablation(
        "seq_masks", f"{_CAMFRAME}, mask-pooled from per-pixel estimates; masks start at 0.12; object translation L1 "
        "1e-2", object_motion_frame="camera", object_motion_head="mask_pooled", mask_init_logit=-2.0,
        weights={"object_translation_l1": 1e-2}),
    # ... with per-pixel object translations (each pixel's residual gets its own gradient)
    "seq_masks_camframe_dense_l1": _ablation(
        "seq_masks", f"{_CAMFRAME}, translations per pixel; masks start at 0.12; object translation L1 1e-2",
        object_motion_frame="camera", object_motion_head="dense_translation", mask_init_logit=-2.0,
        weights={"object_translation_l1": 1e-2}),
    "seq_masks_camframe_dense_l1_m1": _ablation(
        "seq_masks", f"{_CAMFRAME}, translations per pixel; object translation L1 1e-2",
        object_motion_frame="camera", object_motion_head="dense_translation", weights={"object_translation_l1": 1e-2}),
    "seq_masks_camframe_l1x10": _ablation("seq_masks", f"{_CAMFRAME}; masks start at 0.12; object translation L1 0.1",
                                          object_motion_frame="camera", mask_init_logit=-2.0,
                                          weights={"object_translation_l1": 0.1}),
    # a trimmed photometric term: each image's highest-error pixels drop out of the photometric
    # term (meant for the moving vehicles', whose depth the loss pushes too far)
    "seq_nomasks_trim10": _ablation("seq_nomasks", "photometric term trimmed by 10 %", photometric_trim=0.1),
    "seq_nomasks_trim20": _ablation("seq_nomasks", "photometric term trimmed by 20 %", photometric_trim=0.2),
    # monodepth2's multi-scale rule: every scale's depth upsampled to the input images
    "seq_nomasks_fullres": _ablation("seq_nomasks", "every scale's photometric term at the input resolution",
                                     multi_scale_full_res=True),
    # the true masks with the stereo term, which makes a moving object's depth observable: can
    # seq_masks then beat seq_nomasks_stereo_loss on the moving pixels, given the segmentation?
    "seq_masks_stereo_loss_gtmasks": ("sfmnet_seq_masks", {"overrides": {**_STEREO_LOSS, "object_masks_gt": True}},
                                      f"{_STEREO_LOSS_USES}; ground-truth moving-object masks in the loss"),
    # the photometric gradient of depth boosted where the warp's parallax is small (far, near the
    # focus of expansion), up to 4 x
    "seq_nomasks_parallax4": _ablation("seq_nomasks", "depth gradient boosted up to 4 x where parallax is small",
                                       parallax_grad_boost=4.0),
    # a constant learning rate (the preset decays it x 0.1 for the last 30 %, chosen on stereo)
    "seq_nomasks_no_lr_decay": _ablation("seq_nomasks", "constant learning rate", lr_decay_at=0.0),
    "seq_masks_no_lr_decay": _ablation("seq_masks", "constant learning rate", lr_decay_at=0.0),
    "seq_nomasks_stride2": _ablation("seq_nomasks", "pairs of frames 2 apart", frame_stride=2),
    "seq_masks_stride2": _ablation("seq_masks", "pairs of frames 2 apart", frame_stride=2),
    "seq_nomasks_ground": _ablation("seq_nomasks", "flat-ground bound 1", weights={"ground_bound": 1.0}),
    "seq_nomasks_ground10": _ablation("seq_nomasks", "flat-ground bound 10", weights={"ground_bound": 10.0}),
    # the upright-faces prior (sfmbench/models/sfmnet/upright.py): lifted pixels take the depth of
    # the lifted pixel under them (vertical faces), at three weights (0.03: about the photometric
    # term's gradient on those pixels)
    "seq_nomasks_upright": _ablation("seq_nomasks", "upright-faces prior 0.03", weights={"upright_faces": 0.03}),
    "seq_nomasks_upright003": _ablation("seq_nomasks", "upright-faces prior 0.003", weights={"upright_faces": 0.003}),
    "seq_nomasks_upright03": _ablation("seq_nomasks", "upright-faces prior 0.3", weights={"upright_faces": 0.3}),
    # the straight-ground prior (sfmbench/models/sfmnet/ground.py): the road's row quantiles pulled to
    # the line held at the camera motion's horizon, against the compressed depth range
    "seq_nomasks_straight": _ablation("seq_nomasks", "straight-ground prior 0.1", weights={"ground_straight": 0.1}),
    "seq_nomasks_straight001": _ablation("seq_nomasks", "straight-ground prior 0.01",
                                         weights={"ground_straight": 0.01}),
    # smoothness that stops more at image edges (a vehicle's outline against the far scene behind it)
    "seq_nomasks_edge3": _ablation("seq_nomasks", "edge-aware smoothness weighted by exp(-3 |dI|)", smooth_edge_gamma=3.0),
    "seq_nomasks_edge10": _ablation("seq_nomasks", "edge-aware smoothness weighted by exp(-10 |dI|)",
                                    smooth_edge_gamma=10.0),
    # the same priors with the motion masks: a mask with its own motion lets the depth meet the prior at
    # no photometric cost on a vehicle that rides along, where the camera motion alone cannot
    "seq_masks_upright": _ablation("seq_masks", "upright-faces prior 0.03", weights={"upright_faces": 0.03}),
    "seq_masks_ground": _ablation("seq_masks", "flat-ground bound 1", weights={"ground_bound": 1.0}),
    # the paper's forward-backward depth consistency |d_t + W_t - d_t+1(x + U, y + V)| (metres): a vehicle
    # that rides along keeps its depth from frame to frame, which the camera motion alone cannot explain
    # (it brings a static point one camera step nearer), and an object motion under a mask can
    "seq_nomasks_fb": _ablation("seq_nomasks", "forward-backward depth consistency 0.1", weights={"fb_consistency": 0.1}),
    "seq_masks_fb": _ablation("seq_masks", "forward-backward depth consistency 0.1", weights={"fb_consistency": 0.1}),
    "seq_nomasks_fb001": _ablation("seq_nomasks", "forward-backward depth consistency 0.01",
                                   weights={"fb_consistency": 0.01}),
    "seq_masks_fb001": _ablation("seq_masks", "forward-backward depth consistency 0.01", weights={"fb_consistency": 0.01}),
    "seq_nomasks_reflect": _ablation("seq_nomasks", "structure net padded by reflection", structure_padding="reflect"),
    "seq_nomasks_batch8_no_lr_decay": _ablation("seq_nomasks", "batch 8; constant learning rate", batch_size=8,
                                                lr_decay_at=0.0),
    # the ground-contact prior (sfmbench/models/sfmnet/contact.py): on the components of the pixels
    # that auto-masking drops, and (a diagnostic) on the true moving objects
    "seq_nomasks_contact": _ablation("seq_nomasks", "ground-contact prior 0.1 on the unexplained pixels",
                                     weights={"contact_prior": 0.1}),
    "seq_masks_gtmasks_contact": ("sfmnet_seq_masks", {"overrides": {**_NO_PRIOR, "object_masks_gt": True,
                                                                    "contact_regions": "object_masks",
                                                                    "weights": {"contact_prior": 0.1}}},
                                  "ground-truth moving-object masks in the loss; ground-contact prior 0.1 on them"),
    "seq_nomasks_contact_one_sided": _ablation("seq_nomasks", "one-sided ground-contact prior 0.1 on the unexplained "
                                               "pixels", weights={"contact_prior": 0.1}, contact_one_sided=True),
    "seq_nomasks_contact_columns": _ablation("seq_nomasks", "one-sided ground-contact prior 0.1 per column of the "
                                             "unexplained regions", weights={"contact_prior": 0.1},
                                             contact_one_sided=True, contact_per_column=True),
    "seq_nomasks_contact_near": _ablation("seq_nomasks", "one-sided ground-contact prior 0.1 on the unexplained "
                                          "regions whose contact lies in the ground line's rows",
                                          weights={"contact_prior": 0.1}, contact_one_sided=True,
                                          contact_fitted_rows_only=True),
    "seq_masks_gtmasks_contact_near": (
        "sfmnet_seq_masks", {"overrides": {**_NO_PRIOR, "object_masks_gt": True, "contact_regions": "object_masks",
                                           "contact_fitted_rows_only": True, "weights": {"contact_prior": 0.1}}},
        "ground-truth moving-object masks in the loss; ground-contact prior 0.1 on those with a contact in the "
        "ground line's rows"),
    "seq_masks_gtmasks_contact_one_sided": (
        "sfmnet_seq_masks", {"overrides": {**_NO_PRIOR, "object_masks_gt": True, "contact_regions": "object_masks",
                                           "contact_one_sided": True, "weights": {"contact_prior": 0.1}}},
        "ground-truth moving-object masks in the loss; one-sided ground-contact prior 0.1 on them"),
    # the same priors with the ground line held at the horizon of the predicted camera motion
    # (SfMNetConfig.contact_horizon), which the depth network cannot bend
    "seq_nomasks_contact_foe": _ablation("seq_nomasks", "ground-contact prior 0.1 on the unexplained pixels, its "
                                         "horizon at the predicted camera motion's", weights={"contact_prior": 0.1},
                                         contact_horizon="camera_motion"),
    "seq_nomasks_contact_foe_far": _ablation("seq_nomasks", "ground-contact prior 0.1 on the unexplained pixels that a "
                                             "farther static point explains, its horizon at the predicted camera "
                                             "motion's", weights={"contact_prior": 0.1}, contact_horizon="camera_motion",
                                             contact_regions="unexplained_far"),
    "seq_masks_gtmasks_contact_foe": ("sfmnet_seq_masks", {"overrides": _GT_CONTACT_FOE}, _GT_CONTACT_FOE_USES),
    "seq_masks_gtmasks_contact_foe_no_lr_decay": ("sfmnet_seq_masks", {"overrides": {**_GT_CONTACT_FOE, "lr_decay_at": 0.0}},
                                                  f"{_GT_CONTACT_FOE_USES}; a constant learning rate"),
    # the pixels whose best static explanation lies under the ground (losses.under_ground_static_pixels)
    # dropped from the photometric term, and also as the contact prior's regions
    "seq_nomasks_drop_under": _ablation("seq_nomasks", "auto-masking also drops pixels a static point under the ground "
                                        "explains", auto_mask_under_ground=True),
    "seq_nomasks_drop_under_contact": _ablation("seq_nomasks", "auto-masking also drops pixels a static point under the "
                                                "ground explains; ground-contact prior 0.1 on them, its horizon at the "
                                                "predicted camera motion's", auto_mask_under_ground=True,
                                                weights={"contact_prior": 0.1}, contact_horizon="camera_motion",
                                                contact_regions="under_ground"),
    # the motions compete per pixel instead of blending (SfMNetConfig.mask_competition), from the
    # step auto-masking starts at, the masks trained on the claims
    # (margin 0.05, before the object hypotheses detached the depth: at step 400 of seed 0 the objects
    # claimed 59 % of the pixels, at random: precision 0.14
    # on the moving objects, which are 13 % of the pixels; benchmarks/sfmnet_claims_probe.py; margin 0.4,
    # stopped at step 853: 37-38 % at steps 400 and 600, precision 0.10-0.11)
    "seq_masks_compete": _ablation("seq_masks", "motions compete per pixel (margin 0.2), masks trained on the claims",
                                   mask_competition=True, mask_competition_from_step=150, mask_competition_margin=0.2,
                                   weights={"mask_assignment": 0.1}),
    # and only where no rescaled depth (x 0.5 .. 2) explains the pixel as well, comparing 7 x 7 windows
    "seq_masks_compete_strict": _ablation("seq_masks", "motions compete per pixel (margin 0.2, 7 x 7 windows) with "
                                          "the camera motion at depths x 0.5 / 0.71 / 1.41 / 2 too, masks trained on "
                                          "the claims", mask_competition=True, mask_competition_from_step=150,
                                          mask_competition_margin=0.2,
                                          mask_competition_depth_scales=(0.5, 0.71, 1.41, 2.0),
                                          mask_competition_window=7, weights={"mask_assignment": 0.1}),
}


def mask_stats(masks: list[np.ndarray | None], movings: list[np.ndarray | None]) -> dict[str, float]:
    """What the predicted motion masks cover (empty for a method without masks).

    masks: per image (K, H, W) in [0, 1] or None; movings: per image (H, W) bool or None.
    Averaged over the images with masks: ``mask_any_frac`` (share of pixels where some mask is
    above 0.5: collapsed masks make a masks-vs-no-masks difference meaningless), ``mask_mean``
    (mean mask value) and ``mask_spatial_sd`` (each mask's standard deviation over the image,
    averaged over the K masks): masks below 0.5 everywhere may still be on, and spread evenly
    they act as one more global motion rather than as a segmentation. Over the images that
    also mark moving pixels: ``mask_on_moving`` / ``mask_on_static``, the share of the moving /
    the other pixels where some mask is above 0.5 (NaN without such images).
    """
    with_masks = [(m, mv) for m, mv in zip(masks, movings) if m is not None]
    if not with_masks:
        return {}
    on = [((m > 0.5).any(axis=0), mv) for m, mv in with_masks if mv is not None and mv.any()]
    return {"mask_any_frac": float(np.mean([(m > 0.5).any(axis=0).mean() for m, _ in with_masks])),
            "mask_mean": float(np.mean([m.mean() for m, _ in with_masks])),
            "mask_spatial_sd": float(np.mean([m.reshape(m.shape[0], -1).std(axis=1).mean() for m, _ in with_masks])),
            "mask_on_moving": float(np.mean([a[mv].mean() for a, mv in on])) if on else math.nan,
            "mask_on_static": float(np.mean([a[~mv].mean() for a, mv in on])) if on else math.nan}


def _moving_instances(root: Path, seq_name: str, frame_name: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """From sfmbench_gt (Nones where the frame has no file): the frame's moving-object instance
    ids (H, W) int32 (the generator's ``instance_mask``: k > 0 on moving body k only, 0 for static
    surfaces, :func:`sfmbench.data.synth.gt.instance_mask`), and the magnitude of the true flow to
    the next frame (H, W) in pixels (None where the file has no flow)."""
    from sfmbench.runner.scoring import SYNTH_GT_FOLDER

    path = root / SYNTH_GT_FOLDER / seq_name / f"{frame_name}.npz"
    if not path.is_file():
        return None, None
    with np.load(path) as z:
        inst = z["instance_mask"].astype(np.int32)
        flow = np.linalg.norm(z["flow"], axis=-1) if "flow" in z else None
    return inst, flow


def _moving_truth(root: Path, seq_name: str, frame_names: list[str]) -> tuple[list, list]:
    """Per frame (None where a frame has no file): the moving-object pixels (H, W) bool, and the
    magnitude of the true flow (:func:`_moving_instances`)."""
    movings, flows = [], []
    for name in frame_names:
        inst, flow = _moving_instances(root, seq_name, name)
        movings.append(None if inst is None else inst > 0)
        flows.append(flow)
    return movings, flows


def with_moving_instances(sequences: list, root: Path, with_flow: bool = False) -> list:
    """The sequences with each frame's ``instance_mask`` set to its moving instances from
    sfmbench_gt (for the ``object_masks_gt`` diagnostic; frames load lazily as before; a frame
    without a file keeps none), and with ``with_flow`` its ``flow`` (H, W, 2) to the next frame
    from there too (where the file has one)."""
    from dataclasses import replace

    from sfmbench.runner.data import map_frames
    from sfmbench.runner.scoring import SYNTH_GT_FOLDER

    def wrap(seq):
        def attach(frame):
            inst, _ = _moving_instances(root, seq.name, frame.name)
            if inst is None:
                return frame
            frame = frame.with_(instance_mask=inst)
            if with_flow:
                with np.load(root / SYNTH_GT_FOLDER / seq.name / f"{frame.name}.npz") as z:
                    frame = frame.with_(flow=z["flow"]) if "flow" in z else frame
            return frame

        return replace(seq, frames=map_frames(seq.frames, attach))

    return [wrap(seq) for seq in sequences]


def _valid(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels scored (ground truth within the caps, a positive finite prediction)."""
    return np.isfinite(gt) & (gt > MIN_DEPTH_M) & (gt < MAX_DEPTH_M) & np.isfinite(pred) & (pred > 0)


def _log_residual(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W) log pred - log gt minus its mean over ``valid`` (non-empty); 0 elsewhere."""
    r = np.zeros(gt.shape)
    r[valid] = np.log(pred[valid]) - np.log(gt[valid])
    r[valid] -= r[valid].mean()
    return r


def score(preds: list[np.ndarray], gts: list[np.ndarray], movings: list[np.ndarray | None]) -> dict[str, float]:
    """Per-image si-log and moving-pixel residual RMS, averaged (see module docstring)."""
    from sfmbench.metrics.depth import si_log_rmse

    si, si_static, mov, bias, n_mov = [], [], [], [], 0
    for pred, gt, moving in zip(preds, gts, movings):
        if pred.shape != gt.shape:
            raise ValueError(f"prediction {pred.shape} vs ground truth {gt.shape}")
        valid = _valid(pred, gt)
        if not valid.any():
            continue
        si.append(si_log_rmse(gt[valid], pred[valid]))
        static = valid & ~moving if moving is not None else valid
        if static.any():
            si_static.append(si_log_rmse(gt[static], pred[static]))
        if moving is not None and (moving & valid).any():
            resid = _log_residual(pred, gt, valid)[moving & valid]
            mov.append(float(np.sqrt(np.mean(resid ** 2))))
            bias.append(float(resid.mean()))
            n_mov += int((moving & valid).sum())
    return {"si_log": float(np.mean(si)), "si_log_static": float(np.mean(si_static)) if si_static else math.nan,
            "si_log_moving": float(np.mean(mov)) if mov else math.nan,
            "moving_log_bias": float(np.mean(bias)) if bias else math.nan, "n_images": len(si), "n_moving_pixels": n_mov}


#: edges (metres) of the true-depth bins of :func:`static_depth_bins`
DEPTH_BINS_M = (0.0, 3.0, 5.0, 10.0, 20.0, 40.0, MAX_DEPTH_M)
#: static pixels at least this far (true depth, metres) count as "far" in :func:`si_log_if_right`:
#: the last depth bin's, whose bias the table rows quote as the 40-80 m bias
FAR_M = DEPTH_BINS_M[-2]


def si_log_if_right(preds: list[np.ndarray], gts: list[np.ndarray], movings: list[np.ndarray | None],
                    far_m: float = FAR_M) -> dict[str, float]:
    """What ``si_log`` would be were some pixels right: the parts no two-frame cue fixes.

    preds, gts: per image (H, W) depth in metres; movings: per image (H, W) bool or None (no
    moving pixel). Per image the prediction on a set of valid pixels is replaced by the truth
    times the image's own scale, exp(mean log(pred / gt)) over its other valid pixels (the
    set then has zero residual after the scale-invariant mean removal only if the rest is
    right too), then ``si_log`` of :func:`score`. Sets: ``moving`` (the moving objects, whose
    depth scale a free object motion leaves open), ``far`` (static pixels with true depth >=
    ``far_m``: near the focus of expansion a forward-moving camera sees no parallax) and
    ``moving_and_far``. An image whose valid pixels all lie in the set is scored 0.
    """
    if far_m <= 0:
        raise ValueError(f"need far_m > 0, got {far_m!r}")
    fixed: dict[str, list[np.ndarray]] = {"moving": [], "far": [], "moving_and_far": []}
    for pred, gt, moving in zip(preds, gts, movings):
        if pred.shape != gt.shape:
            raise ValueError(f"prediction {pred.shape} vs ground truth {gt.shape}")
        valid = _valid(pred, gt)
        mv = valid & moving if moving is not None else np.zeros(gt.shape, bool)
        far = valid & ~mv & (gt >= far_m)
        for name, sel in (("moving", mv), ("far", far), ("moving_and_far", mv | far)):
            rest = valid & ~sel
            scale = np.exp(np.mean(np.log(pred[rest]) - np.log(gt[rest]))) if rest.any() else 1.0
            fixed[name].append(np.where(sel, gt * scale, pred))
    return {name: score(f, gts, movings)["si_log"] for name, f in fixed.items()}


def static_depth_bins(preds: list[np.ndarray], gts: list[np.ndarray], movings: list[np.ndarray | None],
                      edges: tuple[float, ...] = DEPTH_BINS_M) -> dict:
    """Where the static scene's error sits, by true depth.

    preds, gts: per image (H, W) depth in metres; movings: per image (H, W) bool or None. Per
    image the log residual r = log pred - log gt over its static valid pixels (as for
    ``si_log_static``), minus its mean over them; then pooled over all images' pixels:

    * ``bins``: per true-depth bin [lo, hi) of ``edges``: ``frac`` (share of the pooled
      pixels), ``bias`` (mean r: < 0 predicted too near relative to the scene), ``rms``
      and ``share`` (of the pooled sum of r^2, so the shares add up to 1);
    * ``log_slope``: least-squares slope of the centred log prediction on the centred log truth
      (sum x y / sum x^2, x and y centred per image): 1 for a depth map right up to scale,
      below 1 when the predicted depth range is compressed (near too far, far too near).
    """
    if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])):
        raise ValueError(f"edges must be increasing with at least two entries, got {edges}")
    res, depths, xs = [], [], []
    for pred, gt, moving in zip(preds, gts, movings):
        if pred.shape != gt.shape:
            raise ValueError(f"prediction {pred.shape} vs ground truth {gt.shape}")
        ok = _valid(pred, gt)
        if moving is not None:
            ok &= ~moving
        if not ok.any():
            continue
        lp, lg = np.log(pred[ok]), np.log(gt[ok])
        r = lp - lg
        res.append(r - r.mean())
        depths.append(gt[ok])
        xs.append(lg - lg.mean())
    if not res:
        return {"bins": [], "log_slope": math.nan}
    r, d, x = np.concatenate(res), np.concatenate(depths), np.concatenate(xs)
    total = float((r ** 2).sum())
    bins = []
    for lo, hi in zip(edges, edges[1:]):
        sel = (d >= lo) & (d < hi)
        n = int(sel.sum())
        bins.append({"lo_m": lo, "hi_m": hi, "frac": n / len(r),
                     "bias": float(r[sel].mean()) if n else math.nan,
                     "rms": float(np.sqrt((r[sel] ** 2).mean())) if n else math.nan,
                     "share": float((r[sel] ** 2).sum() / total) if n and total > 0 else math.nan})
    y = x + r  # centred log prediction
    xx = float((x ** 2).sum())
    return {"bins": bins, "log_slope": float((x * y).sum() / xx) if xx > 0 else math.nan}


#: moving-object pixels whose true image motion is below this (pixels a frame at the recorded
#: resolution) barely move in the image (a vehicle driving ahead at the camera's speed): two
#: frames say little about their depth
SLOW_MOVER_PX = 2.0


def moving_by_image_motion(preds: list[np.ndarray], gts: list[np.ndarray], movings: list[np.ndarray | None],
                           flows_px: list[np.ndarray | None], limit_px: float = SLOW_MOVER_PX) -> dict:
    """The moving-object pixels' residual, split by their true image motion.

    preds, gts: per image (H, W) depth in metres; movings: per image (H, W) bool or None;
    flows_px: per image (H, W) magnitude of the true flow to the next frame in pixels (NaN or
    None where unknown). Per image the residual r = log pred - log gt minus its mean over the
    image's valid pixels (as for ``si_log_moving``); pooled over the images' moving pixels with
    a known flow: ``slow`` (flow < ``limit_px``) and ``fast`` (the rest), each with ``n``
    (pixels), ``bias`` (mean r) and ``rms`` (NaN where empty).
    """
    if not limit_px > 0:
        raise ValueError(f"limit_px must be > 0, got {limit_px}")
    groups: dict[str, list[np.ndarray]] = {"slow": [], "fast": []}
    for pred, gt, moving, flow in zip(preds, gts, movings, flows_px):
        if pred.shape != gt.shape or (flow is not None and flow.shape != gt.shape):
            raise ValueError(f"prediction {pred.shape}, flow {None if flow is None else flow.shape} vs ground truth "
                             f"{gt.shape}")
        valid = _valid(pred, gt)
        if moving is None or flow is None or not valid.any():
            continue
        r = _log_residual(pred, gt, valid)
        known = moving & valid & np.isfinite(flow)
        groups["slow"].append(r[known & (flow < limit_px)])
        groups["fast"].append(r[known & (flow >= limit_px)])
    out: dict = {"limit_px": limit_px}
    for name, parts in groups.items():
        v = np.concatenate(parts) if parts else np.zeros(0)
        out[name] = {"n": int(v.size), "bias": float(v.mean()) if v.size else math.nan,
                     "rms": float(np.sqrt((v ** 2).mean())) if v.size else math.nan}
    return out


def _test_pairs(test):
    """(sequence index, frame index i, ground-truth cam1_from_cam0 of (i, i+1)) for every
    consecutive test pair whose frames have poses."""
    from sfmbench.models.sfmnet.data import consecutive_pairs, relative_pose

    for k, seq in enumerate(test):
        for i, j in consecutive_pairs(seq):
            motion = relative_pose(seq.frames[i], seq.frames[j])
            if motion is not None:
                yield k, i, motion


def pose_floors(test) -> dict[str, float]:
    """The camera-motion errors of guessing without images: the identity rotation, and a
    constant straight-ahead heading (translation along -z, the street prior's direction); with
    the ground truth's mean vertical unit translation (``gt_t_dir_y``)."""
    from sfmbench.metrics.pose import rotation_angle_deg, translation_direction_error_deg

    gt = np.array([m for _, _, m in _test_pairs(test)])
    if not len(gt):
        return {}
    ahead = np.tile([0.0, 0.0, -1.0], (len(gt), 1))
    return {"identity_rot_err_deg": float(rotation_angle_deg(gt[:, :3, :3]).mean()),
            "straight_ahead_t_dir_err_deg": float(np.nanmean(translation_direction_error_deg(gt[:, :3, 3], ahead))),
            "gt_t_dir_y": float(_unit(gt[:, :3, 3])[:, 1].mean())}


def _unit(t: np.ndarray) -> np.ndarray:
    """(N, 3) translations -> unit vectors (a zero translation stays zero)."""
    return t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)


def motion_errors(gt: np.ndarray, est: np.ndarray) -> dict[str, float]:
    """rot_err_deg, t_dir_err_deg, t_dir_y and t_dir_y_rmse (see the module docstring) of
    (N, 4, 4) estimated against ground-truth cam1_from_cam0; the heading error is NaN when every
    estimated translation is zero."""
    from sfmbench.metrics.pose import rotation_angle_deg, translation_direction_error_deg

    rot = rotation_angle_deg(np.linalg.inv(gt)[:, :3, :3] @ est[:, :3, :3])
    t_dir = translation_direction_error_deg(gt, est)  # NaN per pair with a zero translation
    unit, unit_gt = _unit(est[:, :3, 3]), _unit(gt[:, :3, 3])
    return {"rot_err_deg": float(rot.mean()),
            "t_dir_err_deg": float(np.nanmean(t_dir)) if np.isfinite(t_dir).any() else math.nan,
            "t_dir_y": float(unit[:, 1].mean()),
            "t_dir_y_rmse": float(np.sqrt(((unit[:, 1] - unit_gt[:, 1]) ** 2).mean()))}


def pose_diagnosis(test, per_seq_preds) -> dict[str, float]:
    """Camera-motion errors of the consecutive test pairs (:func:`motion_errors`); empty when
    the method predicts no camera motion or the frames have no ground-truth poses."""
    found = [(m, per_seq_preds[k][i].cam1_from_cam0) for k, i, m in _test_pairs(test)
             if per_seq_preds[k][i].cam1_from_cam0 is not None]
    if not found:
        return {}
    gt, est = np.stack([g for g, _ in found]), np.stack([e for _, e in found])
    return {**motion_errors(gt, est), "n_pairs": len(gt)}


def seed_summary(rows: list[dict], layout: float) -> list[list]:
    """Per method (in first-seen order): number of seeds, mean and [min, max] of si_log and of
    the moving-pixel error, mean / layout, and whether the mean meets the target."""
    out = []
    for method in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == method]
        si = np.array([r["si_log"] for r in rs])
        mv = np.array([r["si_log_moving"] for r in rs])
        out.append([method, len(rs), f"{si.mean():.3f}", f"{si.min():.3f}-{si.max():.3f}", f"{si.mean() / layout:.2f}",
                    f"{mv.mean():.3f}", f"{mv.min():.3f}-{mv.max():.3f}",
                    "met" if si.mean() <= TARGET_RATIO * layout else "missed"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", default=None, help="kitti_raw root with splits/train.txt and test.txt")
    ap.add_argument("--work", default="runs/sfmnet_learning", help="work folder (checkpoints, built-in data)")
    ap.add_argument("--data-preset", default="default",
                    help="built-in scene preset written when --data-root is not given (more_train: the "
                         "default's test frames with 4 x the training drives)")
    ap.add_argument("--profile", default="default", choices=("smoke", "default", "paper"))
    ap.add_argument("--steps", type=int, default=None, help="override the profile's steps")
    ap.add_argument("--runs", default="stereo,seq_nomasks,seq_masks,seq_nomasks_stereo_loss,seq_masks_stereo_loss,"
                    "seq_nomasks_stereo_init,seq_masks_stereo_init", help=f"comma list of: {', '.join(RUNS)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", default=None,
                    help="comma list of training seeds (overrides --seed): every run once per seed, then the "
                         "mean and range per run, the target judged on the mean (one seed is noisy by ~0.02)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None, help="write the table as JSON here")
    args = ap.parse_args(argv)

    import torch

    from sfmbench.data import load_dataset
    from sfmbench.models.base import FitContext
    from sfmbench.registry import create_model

    torch.set_num_threads(args.threads)
    work = Path(args.work)
    if args.data_root is None:
        from sfmbench.data.synth import write_all

        folder = "data" if args.data_preset == "default" else f"data_{args.data_preset}"
        root = write_all(work / folder, preset=args.data_preset, seed=0, formats=["kitti_raw"])["kitti_raw"]
    elif args.data_preset != "default":
        raise SystemExit("--data-preset chooses the built-in scenes; it cannot apply to --data-root")
    else:
        root = Path(args.data_root)
    train_stereo = load_dataset("kitti_raw", root, split="train")
    train_seq = load_dataset("kitti_raw", root, split="train", with_next=True)
    test = load_dataset("kitti_raw", root, split="test")
    gts, movings, flows = [], [], []
    for seq in test:
        frames = list(seq.frames)
        gts += [f.depth for f in frames]
        moving, flow = _moving_truth(root, seq.name, [f.name for f in frames])
        movings += moving
        flows += flow
    print(f"data: {root} | train {sum(len(s) for s in train_stereo)} frames / {len(train_stereo)} drives, "
          f"test {len(gts)} frames, moving-object pixels marked in {sum(m is not None and m.any() for m in movings)} frames")

    seeds = [int(x) for x in args.seeds.split(",")] if args.seeds else [args.seed]
    rows = []

    def run_method(label, model_name, config, uses, train_set, seed=seeds[0]):
        ctx = FitContext(seed=seed, device="cpu", work_dir=str(work / "checkpoints"), profile=args.profile)
        model = create_model(model_name, **config)
        t0 = time.perf_counter()
        model.fit(train_set, ctx)
        fit_s = time.perf_counter() - t0
        per_seq = [model.predict(seq, ctx) for seq in test]
        outs = [p for preds in per_seq for p in preds]
        bins = static_depth_bins([p.depth for p in outs], gts, movings)
        row = {"method": label, "uses": uses, "seed": seed, **score([p.depth for p in outs], gts, movings),
               "static_log_slope": bins["log_slope"], "static_depth_bins": bins["bins"],
               "moving_by_image_motion": moving_by_image_motion([p.depth for p in outs], gts, movings, flows),
               "si_log_if_right": si_log_if_right([p.depth for p in outs], gts, movings),
               **pose_diagnosis(test, per_seq), "fit_s": round(fit_s, 1)}
        row |= mask_stats([p.masks for p in outs], movings)
        rows.append(row)
        print(json.dumps(row), flush=True)

    run_method("const_depth", "const_depth", {}, "median training depth", train_stereo)
    run_method("layout_prior", "layout_prior", {}, "per-pixel mean log training depth", train_stereo)
    for name in [r.strip() for r in args.runs.split(",") if r.strip()]:
        if name not in RUNS:
            raise SystemExit(f"unknown run {name!r}; known: {', '.join(RUNS)}")
        model_name, config, uses = RUNS[name]
        for seed in seeds:
            cfg = dict(config, profile=args.profile, seed=seed)
            if args.steps is not None:
                cfg["steps"] = args.steps
                if "warm_start" in cfg:
                    cfg["warm_start_steps"] = args.steps
            train_set = train_stereo if name.startswith("stereo") else train_seq
            if any(config.get("overrides", {}).get(k) for k in ("object_masks_gt", "moving_pixels_gt_dropped")):
                train_set = with_moving_instances(train_set, root)
            run_method(f"sfmnet_{name}", model_name, cfg, uses, train_set, seed)

    layout = next(r["si_log"] for r in rows if r["method"] == "layout_prior")
    for r in rows:
        r["vs_layout"] = r["si_log"] / layout
    from tabulate import tabulate

    print(tabulate([[r["method"], r["uses"], r["seed"], f"{r['si_log']:.3f}", f"{r['vs_layout']:.2f}", f"{r['si_log_static']:.3f}", f"{r['si_log_moving']:.3f}",
                     f"{r['moving_log_bias']:+.3f}",
                     f"{r['mask_any_frac']:.3f} ({r['mask_mean']:.2f} +- {r['mask_spatial_sd']:.2f})" if "mask_any_frac" in r else "",
                     f"{r['mask_on_moving']:.3f} / {r['mask_on_static']:.3f}" if "mask_on_moving" in r else "",
                     f"{r['rot_err_deg']:.2f} / {r['t_dir_err_deg']:.2f} / {r['t_dir_y']:+.3f} / "
                     f"{r['t_dir_y_rmse']:.3f}" if "rot_err_deg" in r else "",
                     r["fit_s"]] for r in rows],
                   headers=["method", "uses beyond images", "seed", "si_log", "/ layout", "si_log static px", "si_log moving px",
                            "moving px bias", "masked px (mean +- sd)", "masked moving / static", "rot / t dir err deg / t_y / t_y rmse", "fit s"],
                   tablefmt="github"))
    print(f"target: si_log <= {TARGET_RATIO:.2f} x layout_prior = {TARGET_RATIO * layout:.3f}")
    print("\nstatic pixels by true depth (pooled, each image's mean log ratio removed): "
          "share of pixels, bias / rms of the log residual, share of the squared residual")
    print(tabulate([[r["method"], r["seed"], f"{r['static_log_slope']:.2f}"]
                    + [f"{b['frac']:.3f}: {b['bias']:+.2f} / {b['rms']:.2f} / {b['share']:.2f}" if b["frac"] else "-"
                       for b in r["static_depth_bins"]] for r in rows],
                   headers=["method", "seed", "log slope"]
                   + [f"{b['lo_m']:g}-{b['hi_m']:g} m" for b in rows[0]["static_depth_bins"]], tablefmt="github"))
    split = rows[0]["moving_by_image_motion"]
    print(f"\nmoving-object pixels by true image motion (pooled residual bias / rms): below "
          f"{split['limit_px']:g} px a frame ({split['slow']['n']} px: little image motion) and the rest "
          f"({split['fast']['n']} px)")
    print(tabulate([[r["method"], r["seed"]] + [f"{r['moving_by_image_motion'][k]['bias']:+.2f} / "
                                               f"{r['moving_by_image_motion'][k]['rms']:.2f}" for k in ("slow", "fast")]
                    for r in rows], headers=["method", "seed", "slow", "fast"], tablefmt="github"))
    floors = pose_floors(test)
    if floors:
        print(f"camera-motion floors (no image used): identity rotation {floors['identity_rot_err_deg']:.2f} deg, "
              f"straight-ahead heading {floors['straight_ahead_t_dir_err_deg']:.2f} deg; "
              f"true mean vertical unit translation t_y {floors['gt_t_dir_y']:+.3f}")
    if len(seeds) > 1:
        print(f"\nover seeds {seeds}:")
        print(tabulate(seed_summary(rows, layout), headers=["method", "seeds", "si_log mean", "si_log range", "/ layout",
                                                             "moving px mean", "moving px range", "target (mean)"],
                       tablefmt="github"))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
