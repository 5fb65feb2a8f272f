"""SfM-Net configuration: presets as plain frozen data.

A configuration is fully described by :class:`SfMNetConfig` (JSON-serialisable through
:func:`config_to_dict` / :func:`config_from_dict`). Presets:

* ``cpu_small`` - the network that learns on 2 CPU cores in a few minutes: 64x208 input,
  widths 8..128 (structure) and 8..128 (motion), sigmoid-disparity head, the sequence
  variants' pose from a correlation-volume encoder (``pose_net="corr_encoder"``), and the options
  the field added since the paper switched on (see :class:`SfMNetConfig` for each).
* ``paper`` - the paper-faithful configuration: 128x384, widths 32..1024, ReLU depth head with
  bias 1 clipped at 100, plain L1 photometric loss at full resolution, second-order depth
  smoothness, batch norm in both networks, camera pivot predicted; for GPUs.

Loss-weight modes (:data:`MODES`): ``self`` (images only), ``depth`` (+ masked depth
supervision), ``egomotion`` (+ camera-motion supervision). Flow supervision has a weight too
(``w_flow_sup``) but no named mode, as in the paper's experiments.
"""
from __future__ import annotations

import dataclasses
import enum
import json
from dataclasses import dataclass, field, replace
from typing import Any

from .contact import CONTACT_HORIZONS, CONTACT_REGIONS
from .geometry import PivotMode
from .upright import UPRIGHT_MAX_STEP, UPRIGHT_MIN_LIFT


class Variant(str, enum.Enum):
    STEREO = "stereo"            # left/right pairs, known baseline as camera motion, no masks
    SEQ_MASKS = "seq_masks"      # consecutive frames, camera + K object motions
    SEQ_NOMASKS = "seq_nomasks"  # consecutive frames, camera motion only


class DepthHead(str, enum.Enum):
    PAPER_RELU = "paper_relu"                # depth = min(ReLU(z) + 1, 100) (paper)
    SIGMOID_DISPARITY = "sigmoid_disparity"  # depth = 1 / (d_min + (d_max - d_min) sigmoid(z))


MODES = ("self", "depth", "egomotion")
#: The fields that fix the structure network's weights' shapes and meaning: a warm start
#: (``train(init_structure_from=...)``) needs them equal in both configurations.
STRUCTURE_SHAPE_FIELDS = ("height", "width", "structure_widths", "depth_head", "num_scales", "multi_scale",
                          "min_depth_m", "max_depth_m", "structure_coords", "structure_padding")
POSE_NETS = ("unet_fc", "conv_encoder", "corr_encoder")
#: torch's padding modes for the structure net's 3x3 convolutions
PADDINGS = ("zeros", "reflect", "replicate")
OBJECT_MOTION_HEADS = ("global", "mask_pooled", "dense_translation")
NORMALIZE_STATISTICS = ("mean_disparity", "mean_log_depth", "median_log_depth")
OBJECT_MOTION_FRAMES = ("scene", "camera")


@dataclass(frozen=True)
class LossWeights:
    """Weight of each loss term (0 switches it off)."""

    photometric: float = 1.0
    #: sequence variants: photometric error of frame t against the right camera's frame t
    #: warped with the known rig baseline (monodepth2's "MS" training, stereo pairs as
    #: self-supervision beside the temporal pair; the table row must name the stereo pairs)
    photometric_stereo: float = 0.0
    #: second-order depth smoothness (paper), on depth in metres
    smooth_depth2: float = 0.0
    #: edge-aware first-order smoothness of mean-normalised disparity (Godard et al.)
    smooth_disp_edge: float = 1e-3
    #: edge-aware second-order smoothness of mean-normalised disparity (planar surfaces free);
    #: off in the presets: in place of the first-order term, fully self-supervised seq_nomasks on
    #: the built-in streets (1500 steps, seed 0) scored 0.268 (1e-3) and 0.332 (1e-2) against 0.262
    smooth_disp2_edge: float = 0.0
    smooth_flow: float = 0.0
    smooth_mask: float = 0.0
    #: mean mask value (L1 sparsity: a pixel is static unless an object motion pays for it;
    #: not in the paper, cf. the sparsity of Li et al. 2020's residual motion field); off in
    #: the presets: 0.02 and 0.1 drove every mask to 0 within 800 steps on the built-in streets
    mask_sparsity: float = 0.0
    #: seq_masks: Li et al. 2020's regularisers of the object displacement field D(x) = X' - X
    #: (what the masked object motions add to frame t's points before the camera motion, at
    #: full resolution, t+1 source) divided by the norm of the camera translation of the pair
    #: (no gradient through it; the field is then in units of the camera's motion): square-root
    #: sparsity (:func:`~.losses.sqrt_sparsity`) and the L2-gradient total variation
    #: (:func:`~.losses.smoothness_l2_gradient`); meant for ``object_motion_head=
    #: "dense_translation"``, whose free per-pixel translation could otherwise explain any depth
    #: error; off in the presets
    object_motion_sparsity: float = 0.0
    object_motion_smooth: float = 0.0
    #: seq_masks: L1 norm of each predicted object translation t_k (metres, mean over the objects
    #: and, for per-pixel translations, the pixels) divided by the norm of the pair's camera
    #: translation (no gradient through it): the object motions stay at their zero (a static
    #: object, or with ``object_motion_frame="camera"`` one that rides along with the camera)
    #: unless their masked pixels pay for moving; it keeps them from learning a copy of the
    #: camera motion, which lowers the loss a little on every pixel while the masks are spread
    #: evenly. Off in the presets: with ``object_motion_frame="camera"``, 1e-2 held the object
    #: translations at 0.000 m (fully self-supervised seq_masks, built-in streets, 1500 steps,
    #: seed 0: 0.260) but the masks stayed even (0.04); 0.1 scored 0.316 (heading 4.9 deg off)
    object_translation_l1: float = 0.0
    #: a flat-ground bound (:func:`~.ground.ground_bound`): the finest disparity map's pixels in
    #: the image's lower rows that lie farther than the ground of their row (a line fitted to
    #: the prediction's own row quantiles, no gradient) are pulled to it; scale-free, no label,
    #: for forward-looking street cameras without roll; off in the presets: on the built-in
    #: streets the trained seq_nomasks (seed 0) put only 5 % of its moving objects' lower-row
    #: pixels under that line (too far, but still in front of the ground), and the term lost
    #: (fully self-supervised, 1500 steps, seed 0: weight 1 0.274, 10 0.293, against 0.262;
    #: moving 0.445 / 0.459 against 0.402)
    ground_bound: float = 0.0
    #: a straight-ground prior (:func:`~.ground.ground_straightness`): the row quantiles of the
    #: finest disparity map's lower rows (the ground's disparity, row by row) are pulled to the
    #: line held at the horizon of the pair's camera motion (no gradient), so that the road's
    #: disparity stays linear in the row and vanishes at the focus of expansion; scale-free, no
    #: label, for forward-looking street cameras without roll, sequence variants; off in the
    #: presets: it lost (fully self-supervised seq_nomasks, built-in streets, 1500 steps, seed 0:
    #: weight 0.1 0.365, depth range slope 0.57; 0.01 0.275, the term left at the preset's 0.063;
    #: against 0.262 and slope 0.75)
    ground_straight: float = 0.0
    #: a ground-contact prior (:func:`~.contact.contact_prior`): each region of frame t
    #: (``SfMNetConfig.contact_regions``) has its mean log disparity pulled to the ground's at
    #: its lowest row (the line of :mod:`.ground`, fitted to the prediction, no gradient);
    #: scale-free, no label, for forward-looking street cameras without roll; off in the presets:
    #: on the unexplained pixels (fully self-supervised seq_nomasks, 1500 steps, seed 0, weight
    #: 0.1) the moving objects came right (0.367, log bias +0.02 against 0.402 / +0.26) but the
    #: static scene collapsed (0.470, slope 0.37, 40-80 m bias -1.40; whole image 0.464 against
    #: 0.262): most unexplained regions are static (a third of their pixels lie on the moving
    #: objects), and a line fitted to the prediction itself lets the network meet the term by
    #: flattening the ground as well as by moving the objects
    contact_prior: float = 0.0
    #: an upright-faces prior (:func:`~.upright.upright_faces`): below the horizon of the pair's
    #: camera motion, each pixel that stands up from the ground of its row (the line of
    #: :mod:`.ground` held at that horizon, no gradient) takes the log disparity of the lifted
    #: pixel under it, unless the two differ by an occlusion edge (``upright_min_lift``,
    #: ``upright_max_step``): vertical faces keep their depth up a column; scale-free, no label,
    #: for forward-looking street cameras without roll, sequence variants; off in the presets:
    #: fully self-supervised seq_nomasks on the built-in streets (1500 steps) scored 0.398 (weight
    #: 0.3, seed 0), 0.303 / 0.294 (0.03, seeds 0 / 1) and 0.258 / 0.329 / 0.253 (0.003, seeds
    #: 0 / 1 / 2) against 0.262 / 0.271 / 0.276
    upright_faces: float = 0.0
    #: ``SfMNetConfig.mask_competition``: binary cross-entropy of each predicted mask against the
    #: pixels its object motion claims (:func:`~.losses.mask_assignment_loss`); the masks' only
    #: photometric signal in that mode
    mask_assignment: float = 0.0
    #: forward-backward depth consistency |d_t + W_t - d_t+1(x + U, y + V)| (metres); 0.1 in the
    #: paper preset, off in the CPU preset: fully self-supervised on the built-in streets (1500
    #: steps, seed 0) it lost at 0.1 (seq_nomasks 0.483, seq_masks 0.624: no camera motion and a
    #: flat depth map, the term's trivial minimum) and at 0.01 (0.344 / 0.340 against 0.262 /
    #: 0.271, the riding-along vehicles farther), and the masks did not grow
    fb_consistency: float = 0.0
    depth_sup: float = 0.0
    egomotion_sup: float = 0.0
    flow_sup: float = 0.0


@dataclass(frozen=True)
class SfMNetConfig:
    variant: Variant = Variant.SEQ_NOMASKS
    mode: str = "self"
    preset: str = "cpu_small"
    # --- input -----------------------------------------------------------------------
    height: int = 64
    width: int = 208
    # --- networks --------------------------------------------------------------------
    #: the CPU preset's; twice the channels (16..256) did not help fully self-supervised
    #: seq_nomasks on the built-in streets (1500 steps, seed 0: 0.259 against 0.262)
    structure_widths: tuple[int, ...] = (8, 16, 32, 64, 128)
    motion_widths: tuple[int, ...] = (8, 16, 32, 64, 128)
    fc_width: int = 128
    num_masks: int = 3
    depth_head: DepthHead = DepthHead.SIGMOID_DISPARITY
    min_depth_m: float = 0.5
    max_depth_m: float = 100.0
    #: initial depth of the sigmoid-disparity head (its bias is set so sigmoid gives 1/this)
    init_depth_m: float = 10.0
    #: divide each predicted disparity map by its mean and multiply by 1 / init_depth_m, so
    #: the mean disparity is fixed: monocular training then cannot drift along the unobservable
    #: scale (depth collapsing while translation stays small); depth is up to scale anyway. It
    #: contradicts a metric scale, so it is refused with a stereo pair or a metric supervision
    #: term in the loss (:func:`metric_scale_terms`). The CPU preset turns it on exactly when
    #: nothing fixes the scale (sequence variants, no such term): without it, fully
    #: self-supervised seq_nomasks on the built-in streets (1500 steps) shrank the scene to 0.39
    #: of its size while the pixels with little parallax (far, near the image centre) stayed near
    #: their initial 10 m, every prediction below 8.2 m (slope of log prediction on log truth
    #: 0.48); with it, seeds 0 / 1 / 2 scored 0.262 / 0.271 / 0.276 against 0.393 / 0.407 /
    #: 0.369 (SI log RMSE), slope 0.76 on seed 0
    normalize_disparity: bool = False
    #: what ``normalize_disparity`` holds fixed in each map: "mean_disparity" - its mean
    #: disparity at 1 / init_depth_m (the presets); "mean_log_depth" - its mean log depth at
    #: log(init_depth_m) (the geometric mean of depth at init_depth_m), which a near object of
    #: large disparity moves less; "median_log_depth" - its median log depth there. Measured on
    #: the built-in streets (fully self-supervised seq_nomasks, 1500 steps, against the preset's
    #: 0.262 / 0.271 / 0.276, mean 0.270): "mean_log_depth" 0.278 / 0.280 / 0.264 on seeds 0 / 1 / 2
    #: (mean 0.274; static 0.254 / 0.263 / 0.243, moving 0.427 / 0.375 / 0.393), "median_log_depth"
    #: 0.311 on seed 0 (static 0.293): no better; the near pixels
    #: (0-3 m) came out as far with every statistic (log bias +0.94 to +1.03 against the preset's
    #: +0.97 / +1.00)
    normalize_statistic: str = "mean_disparity"
    #: give the structure network the image row as a fourth input channel (-1 at the top, 1 at
    #: the bottom; CoordConv, Liu et al. 2018): a monocular depth network leans on the vertical
    #: position (van Dijk & de Croon 2019); the channel is meant to let it learn "lower is
    #: nearer" early, so that the pose network need not explain the road's depth gradient by
    #: tilting its heading. Only the row: the horizontal flip augmentation keeps the network
    #: mirror-symmetric. Off in the presets: on the built-in streets (1500 steps, SI log RMSE) it
    #: helped fully self-supervised seq_nomasks in every seed (0.469 / 0.476 / 0.524 against
    #: 0.506 / 0.522 / 0.543) but the heading tilt stayed, and it hurt seq_masks (0.604 against
    #: 0.560) and stereo (0.234 against 0.222-0.227) on seed 0 (plain prediction, one source);
    #: with the CPU preset as it is now, fully self-supervised seq_nomasks seed 0: 0.315 against 0.262
    structure_coords: bool = False
    #: the structure net's 3x3 convolutions pad with zeros (the CPU and paper presets) or by
    #: reflection (monodepth2's choice, against border artefacts) or replication of the border.
    #: Reflection lost on the built-in streets (fully self-supervised seq_nomasks, 1500 steps,
    #: seeds 0 / 1: 0.279 / 0.304 against 0.262 / 0.271), the border's 0-3 m pixels included
    #: (log bias +1.18 / +1.14 against +0.97 / +1.00)
    structure_padding: str = "zeros"
    #: batch norm in the motion network (the paper: yes; the working CPU recipe: no)
    motion_batchnorm: bool = False
    #: activation of the motion network: "leaky_relu" (CPU preset: with ReLU and no batch norm
    #: 80 % of the pooled features died within 400 steps and the pose stopped depending on the
    #: pair) or "relu" (paper)
    motion_activation: str = "leaky_relu"
    #: where the rigid motions come from: "unet_fc" (the paper: two FC layers over the motion
    #: U-Net's coarsest features, here average-pooled) or "conv_encoder" (a separate plain conv
    #: encoder over the pair, a 1x1 conv head and a spatial mean, as in SfMLearner/monodepth2),
    #: or "corr_encoder" (:class:`~.networks.CorrPoseEncoder`: a shared feature net on each
    #: frame, their local correlation volume, then stride-2 convs, a 1x1 conv head and a spatial
    #: mean). Why the last: on the 40 built-in training drives the stacked-frame "conv_encoder"
    #: learned the training pairs rather than motion. Trained alone for 1500 steps on the
    #: photometric loss with ground-truth depth (benchmarks/sfmnet_pose_learning.py), its yaw
    #: followed the truth on the training pairs (slope of predicted on true yaw 0.64) but not on
    #: the test drives (0.20; rotation error 0.89 deg, the identity's 1.00); the correlation
    #: encoder in the same run: test slope 0.72 (0.92 at step 750), rotation error 0.55 deg (0.48)
    pose_net: str = "unet_fc"
    #: channel widths of the "conv_encoder" pose network (each layer a stride-2 conv)
    pose_widths: tuple[int, ...] = (16, 32, 64, 128, 256, 256)
    #: "corr_encoder": stride-2 convs of the feature net before the correlation (2: at 1/4 of the
    #: input resolution), feature channels, the largest displacement in feature pixels (3: +-12
    #: input pixels at 1/4), and the widths of the stride-2 convs over the volume
    corr_downsample: int = 2
    corr_feature_width: int = 32
    corr_max_disp: int = 3
    corr_pose_widths: tuple[int, ...] = (64, 128, 256, 256)
    #: "corr_encoder": give each stride-2 conv over the volume the pixels' normalised camera
    #: coordinates as two more channels (CoordConv; see :class:`~.networks.CorrPoseEncoder`),
    #: so that the pose can depend on where a flow vector lies, not only on its mean: the
    #: built-in streets' cameras are pitched by up to 2.5 deg, which tilts the heading by as
    #: much; without coordinates fully self-supervised seq_nomasks (1500 steps, seed 0) predicted
    #: no tilt (mean vertical unit translation -0.0003 against the test drives' +0.021; RMS error
    #: of that component 0.025, of the horizontal 0.006) and the roll at 0.12 x the truth. Off in
    #: the presets: with it (seed 0) the tilt stayed (-0.0003 and +0.003), the roll rose to 0.24 x,
    #: seq_nomasks scored 0.269 against 0.262 (heading error 1.48 against 1.35 deg) and seq_masks
    #: 0.268 against 0.271 (1.30 against 1.28 deg)
    corr_coords: bool = False
    #: where seq_masks' K object motions come from: "global" - the same head as the camera
    #: motion (pooled over the whole pair: the FC head or the pose encoder's spatial mean), so
    #: an object's motion cannot depend on where its mask lies; "mask_pooled" - a 1x1 conv on
    #: the motion U-Net's full-resolution features predicts every pixel's 7 motion parameters
    #: per object, averaged with the object's mask as weights (sum m_k f_k / sum m_k), so a mask
    #: on a region gets that region's motion and the masks a signal to group pixels that move
    #: alike (the camera motion stays global). Off in the presets: fully self-supervised
    #: seq_masks on the built-in streets (1500 steps) scored 0.258 / 0.285 / 0.265 over seeds
    #: 0-2 against the preset's 0.271 / 0.304 / 0.292 (moving objects 0.371 / 0.404 / 0.414
    #: against 0.418 / 0.438 / 0.423; seq_nomasks 0.400-0.402), but not by segmenting: the masks
    #: stayed spread evenly (0.066-0.074 everywhere) and the object motions near zero, where the
    #: global head's serve as a global correction of the camera motion (seed 2: 5 % more forward
    #: translation), so seq_masks became seq_nomasks (0.262 / 0.271 / 0.276); "dense_translation"
    #: - each object's translation is a field over the image, t_k(x) = the global head's t_k + a
    #: per-pixel residual from a 1x1 conv on those features (Li et al. 2020's residual
    #: translation field, here gated by the masks; rotations and pivots stay global), so each
    #: pixel's motion gets its own gradient; unregularised it can explain any depth error,
    #: hence the weights ``object_motion_sparsity`` and ``object_motion_smooth``. Off in the
    #: presets: fully self-supervised seq_masks on the built-in streets (1500 steps, weights 1e-2
    #: and 1e-3) scored 0.251 / 0.323 / 0.328 over seeds 0-2 (mean 0.301 against the preset's
    #: 0.289), the field dead by the end (0.01-0.04 camera translations on every pixel) and the
    #: masks even (0.05); with the masks starting at 0.73 the field took over the heading (17 deg
    #: off; 0.412, and 0.453 with 10 x the weights)
    object_motion_head: str = "global"
    #: what seq_masks' predicted object motion M_k is relative to: "scene" - the paper's form, M_k
    #: moves frame t's points before the camera motion C, X'' = C(X + sum_k m_k (M_k(X) - X)), so
    #: the network's zero output is a static object; "camera" - M_k maps frame t's points into
    #: frame t+1's camera directly, X'' = C(X) + sum_k m_k (M_k(X) - C(X)) (the scene form with
    #: the object motion C^-1 M_k), so the zero output is an object that rides along with the
    #: camera and keeps its place in the image, as a vehicle driving ahead in the ego lane at the
    #: camera's speed does: a mask on such a vehicle lowers the photometric error from the first
    #: step, before any object motion has been learned, and the warp of a fully masked pixel no
    #: longer depends on its depth, so the loss stops pushing the vehicle far away. Off in the
    #: presets: fully self-supervised seq_masks on the built-in streets (1500 steps, seed 0) never
    #: grew the masks on the vehicles (even 0.04 everywhere, with masks starting at 0.12) and
    #: scored 0.260 against the preset's 0.271 (moving objects 0.420 against 0.418), the object
    #: translations learning a copy of the static scene's motion (0.58 m towards the camera) unless
    #: ``object_translation_l1`` held them (then 0.260, moving 0.444): on those vehicles the loss
    #: prefers a too-far depth to holding the pixels still (benchmarks/sfmnet_photometric_push.py)
    object_motion_frame: str = "scene"
    #: seq_masks: the motions compete per pixel instead of blending. Each pixel's photometric
    #: error is that of one hypothesis: the camera motion alone, or the camera motion after
    #: object motion k applied to the whole image; object k claims a pixel where its error is the
    #: lowest of the objects' and below (1 - ``mask_competition_margin``) x the camera-only error
    #: (:func:`~.losses.competition_assignment`). The gradient reaches the chosen hypothesis only,
    #: so an object motion learns from the pixels it explains, not from the whole image at the
    #: mask's weight; the depth learns from the camera-only warp where no object claims the pixel
    #: and not at all where one does (:func:`~.losses.competing_warps`) (in the paper's blend every object motion gets the gradient of every pixel,
    #: most of them static, and the masks collapsed in every run on the built-in streets). The
    #: masks no longer enter the loss's warp: ``weights.mask_assignment`` trains them to predict
    #: the claims, and at test time they blend the motions as in the paper (the flow, the MoSeg
    #: masks). Not in the paper; the competition of hypotheses is Ranjan et al. 2019's
    #: (Competitive Collaboration). The t-1 source (``min_reprojection``) keeps the camera
    #: motion alone. Off in the presets: on the built-in streets (fully self-supervised, 1500
    #: steps, seed 0, from step 150, ``mask_assignment`` 0.1) the objects claimed pixels at random,
    #: not the moving objects (margin 0.2: 46 % of the training pixels, precision 0.18 on the
    #: moving objects, which are 14 % of them; benchmarks/sfmnet_claims_probe.py), the masks stayed
    #: even (0.14) and the run scored 0.286 (moving objects 0.439) against the preset's 0.271
    #: (0.418): a camera-only warp at the self-supervised depth misses a static pixel by as much as
    #: a moving one (the probe's ``--oracle``)
    mask_competition: bool = False
    #: the relative margin by which an object motion must beat the camera motion to claim a pixel
    #: (an object motion near zero ties with the camera-only warp everywhere), in [0, 1)
    mask_competition_margin: float = 0.05
    #: an object claims a pixel only where it also beats the camera motion alone with the depth
    #: multiplied by each of these factors (:func:`~.losses.competing_warps`): a static pixel whose
    #: depth is off is explained by a rescaled depth, a moving one off its epipolar line is not.
    #: () = the camera-only warp at the predicted depth alone. Positive factors. Offline on the
    #: margin-0.2 run's step-600 checkpoint, (0.5, 0.71, 1.41, 2) cut the claims from 46 to 20 %
    #: of the pixels but left their precision on the moving objects at 0.18 (0.16 without)
    mask_competition_depth_scales: tuple[float, ...] = ()
    #: the claims compare the hypotheses' mean errors over each pixel's window x window
    #: neighbourhood (odd; 1 = the pixel's own error): a rigid motion explains a patch, a chance
    #: match one pixel. Offline (as above, with the depth scales) 7 and 15 gave precisions of
    #: 0.19 and 0.18; trained with both (seq_masks_compete_strict, margin 0.2, 7) the object
    #: motions died (nothing claimed from step 600 on, masks 0 at the end; 0.287 against 0.271)
    mask_competition_window: int = 1
    #: the competition starts at this step (0-based); before it the loss warps with the camera
    #: motion alone, as seq_nomasks does (cf. ``auto_mask_from_step``: before the pose has locked
    #: on, an object motion could stand in for the camera's)
    mask_competition_from_step: int = 0
    pivot_mode: PivotMode = PivotMode.ABOUT_PIVOT
    #: predict a pivot for the camera motion too (the paper does; it only re-parameterises t)
    camera_pivot: bool = False
    #: translation = prior + scale * network output (metres); the prior is a motion prior,
    #: named in every table row that uses a non-zero one
    translation_prior_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translation_scale: float = 0.01
    object_translation_scale: float = 0.01
    rotation_scale: float = 0.01
    #: initial mask logit (bias of the mask head); the growing logit factor (below) multiplies
    #: it too, so a negative start is pushed towards zero: -2 (sigmoid 0.12, "most pixels
    #: static") ended with every mask below 1e-3 after 1500 steps on the built-in streets in
    #: some runs (the CPU preset starts seq_masks at -1)
    mask_init_logit: float = -2.0
    #: mask logits multiplied by min(mask_logit_max, 1 + mask_logit_growth * step)
    mask_logit_growth: float = 1e-3
    mask_logit_max: float = 5.0
    # --- losses and options from the field since -----------------------------------------
    ssim: bool = True
    ssim_alpha: float = 0.85
    #: the edge-aware first-order smoothness (``weights.smooth_disp_edge``) weighs each disparity
    #: difference by exp(-smooth_edge_gamma |dI|) (Godard et al.: 1), larger: smoothness stops
    #: more at image edges, such as a vehicle's outline against the far scene behind it. The
    #: preset keeps 1: fully self-supervised seq_nomasks on the built-in streets (1500 steps)
    #: scored 0.267 / 0.288 / 0.283 with 3 (seeds 0 / 1 / 2, against 0.262 / 0.271 / 0.276; the
    #: moving pixels better on seed 0 only) and 0.277 with 10 (seed 0)
    smooth_edge_gamma: float = 1.0
    multi_scale: bool = True
    #: photometric (and smoothness) terms at this many scales of the depth decoder, scale s on
    #: the images average-pooled by 2^s (at most the number of down-samplings). The CPU preset
    #: keeps 4: fully self-supervised seq_nomasks on the built-in streets (1500 steps, seed 0)
    #: scored 0.340 with 2 (its depth range more compressed than the preset's: slope 0.65) and never
    #: left the constant-depth floor with 1 (its pose diverged), against 0.262 with 4
    num_scales: int = 4
    #: the finest photometric term on images at this multiple of the input resolution, with the
    #: finest depth map upsampled bilinearly in disparity (monodepth2 computes every scale's
    #: photometric error at the input resolution; this goes one step further, to the recorded
    #: images' detail): the flow of far pixels near the focus of expansion is a fraction of a
    #: pixel at 64x208; the coarser terms use the images average-pooled to their own scale and
    #: the networks the images pooled to the input resolution. 1 = off. Refused with the terms
    #: that compare the finest geometry with maps at the input resolution (flow supervision,
    #: flow smoothness, forward-backward consistency). Off in the presets: with 2, fully
    #: self-supervised seq_masks on the built-in streets (1500 steps) scored 0.259 / 0.281 / 0.270
    #: over seeds 0-2 against 0.271 / 0.304 / 0.292 (static scene 0.230 / 0.258 / 0.246 against
    #: 0.245 / 0.281 / 0.265), but seq_nomasks 0.260 / 0.271 / 0.275 against 0.262 / 0.271 /
    #: 0.276 (static 0.229 / 0.238 / 0.252 against 0.237 / 0.249 / 0.254, moving objects worse:
    #: 0.438 / 0.456 / 0.412 against 0.402 / 0.400 / 0.400); the far scene's bias stayed
    #: (-0.46..-0.55); the seq_masks fits took about 1.8 x as long
    photometric_upscale: int = 1
    #: monodepth2's multi-scale rule: every scale's photometric term warps the finest images (the
    #: input's, or ``photometric_upscale`` x it) with that scale's depth map upsampled bilinearly
    #: in disparity (:func:`~.losses.upsample_depth`), in place of the images average-pooled to
    #: the scale's own resolution; the smoothness terms stay per scale. Godard et al. 2019 found
    #: it removes the coarse scales' texture-copy holes. Off in the presets: fully self-supervised
    #: seq_nomasks on the built-in streets (1500 steps) scored 0.291 / 0.390 on seeds 0 / 1 against
    #: 0.262 / 0.271 (static scene 0.256 / 0.356 against 0.237 / 0.249), at 1.8 x the fit time
    multi_scale_full_res: bool = False
    #: monodepth2's auto-masking: a pixel counts in the photometric term only where the warped
    #: source explains it better than the unwarped one (the minimum over both neighbours with
    #: ``min_reprojection``), which drops what moves with the camera (the street scenes' lead
    #: vehicle, which monocular training otherwise puts far away) and a standing camera's frames
    auto_mask: bool = False
    #: auto-masking starts at step ``auto_mask_from_step`` (0-based, whatever the run's length):
    #: before the pose network has locked on, a wrong motion makes most pixels worse than
    #: standing still, they drop out, and nothing corrects that motion. A step count, not a
    #: fraction of the run, because locking on takes a number of steps: from 10 % of a 300-step
    #: run (step 30) fully self-supervised seq_nomasks never left the constant-depth floor
    auto_mask_from_step: int = 0
    #: auto-masking keeps a pixel only where the warped error is below (1 - margin) x the
    #: unwarped one (0: monodepth2's rule, "below"). A margin drops the pixels that the warp
    #: explains barely better than standing still, as a vehicle driving ahead at the camera's
    #: speed once it is predicted far away (its warp then nearly equals the identity, the pixel
    #: stays in, and the loss pushes it farther); it also drops far static texture whose flow
    #: is a fraction of a pixel. In [0, 1). Off in the presets: with 0.1, fully self-supervised
    #: seq_nomasks on the built-in streets (1500 steps) scored 0.268 / 0.300 / 0.281 over seeds
    #: 0-2 against 0.262 / 0.271 / 0.276 (moving objects 0.370 / 0.460 / 0.386 against 0.400-0.402,
    #: the static scene worse in every seed: 0.247 / 0.271 / 0.262 against 0.237 / 0.249 / 0.254)
    auto_mask_margin: float = 0.0
    #: auto-masking also drops the pixels whose best static explanation is impossible: a depth
    #: sweep along the epipolar line to frame t+1 (with ``min_reprojection`` too: frame t-1 is not
    #: swept) under the camera motion alone puts them more than e times
    #: beyond the network's depth and under the ground of their row
    #: (:func:`~.losses.under_ground_static_pixels`, flags of the input scale pooled to the coarser
    #: ones). Meant for the moving vehicles that the photometric term otherwise pushes away; the
    #: static pixels it drops cost a little texture. Sequence variants, with ``auto_mask``. Offline
    #: (benchmarks/sfmnet_sweep_probe.py --under-ground, the preset's seq_nomasks seed 0, 12 training
    #: drives) it flags 6 % of the pixels, precision 0.63 on the moving objects, recall 0.28; but
    #: most of those auto-masking drops already: of the moving pixels that auto-masking against
    #: frame t+1 alone keeps (51 %) it drops 14 %.
    #: Off in the presets: fully self-supervised seq_nomasks (1500 steps, seeds 0 / 1 / 2) scored
    #: 0.277 / 0.346 / 0.290 against 0.262 / 0.271 / 0.276 (static 0.256 / 0.326 / 0.266, moving
    #: 0.379 / 0.451 / 0.418 against 0.400-0.402); with the contact prior on the same pixels
    #: (contact_regions="under_ground", held horizon, weight 0.1) 0.288 / 0.329 / 0.318 (static
    #: 0.273 / 0.311 / 0.301, moving 0.335 / 0.418 / 0.374)
    auto_mask_under_ground: bool = False
    #: a trimmed photometric term: per image and scale, the fraction ``photometric_trim`` of the
    #: pixels left in the term (after min-reprojection and auto-masking) with the highest error
    #: drops out (:func:`~.losses.trimmed_mask`). On the built-in streets the moving vehicles'
    #: pixels keep about three times the static scene's error under the learned warp
    #: (benchmarks/sfmnet_photometric_push.py: 0.22 against 0.075), and there the loss prefers a
    #: too-far depth to the true one; a trimmed term stops them training the depth, which
    #: then comes from what the network learned on the parked cars and the road. In [0, 1); 0 = off.
    #: Off in the presets: fully self-supervised seq_nomasks on the built-in streets (1500 steps,
    #: seed 0) scored 0.292 (10 %) and 0.312 (20 %) against 0.262, the moving objects worse
    #: (0.492 / 0.480 against 0.402, bias unchanged at +0.36) and the static scene too (0.256 /
    #: 0.278 against 0.237, its depth range more compressed): the 10 % run's top tenth held 29 %
    #: of the moving pixels (on 10 training drives), those the too-far depth explains worst; the
    #: rest, which it explains well, still pushed the vehicles away
    photometric_trim: float = 0.0
    #: precondition the photometric gradient of depth by parallax: per scale, the gradient the
    #: ``photometric`` term sends to a pixel's depth is multiplied by median / its parallax, the
    #: image's median |d warp / d log depth| over the pixel's (:func:`~.losses.warp_parallax`,
    #: :func:`~.losses.parallax_gradient_scale`), at least 1 and at most this value (1 = off). The
    #: loss itself is unchanged. Meant for the far static scene near the focus of expansion, whose
    #: flow under a forward-moving camera is a fraction of a pixel: on the built-in streets' training
    #: pairs the loss under the learned motion prefers the true depth there to fully
    #: self-supervised seq_nomasks' (benchmarks/sfmnet_photometric_push.py, 40-80 m: error 0.079
    #: against 0.088, the prediction 0.64 x the truth), yet the photometric gradient of log depth
    #: scales with that parallax, so those pixels learn slowest. Refused with the terms that reuse
    #: the finest geometry (flow supervision, flow smoothness, forward-backward consistency). Off in
    #: the presets: with 4, seq_nomasks seed 0 scored 0.290 against 0.262 (moving objects 0.516
    #: against 0.402, pushed farther: log bias +0.34 against +0.26; the 40-80 m bias -0.39 against
    #: -0.48). On the training pairs the far scene then sat where the loss is flat: error 0.094
    #: under the learned motion against 0.092 with the true depth, still 0.70 x the truth
    parallax_grad_boost: float = 1.0
    #: sequence variants: frame t-1 as a second source beside t+1 and the per-pixel minimum of
    #: the two photometric errors (monodepth2): a pixel occluded or out of view in one neighbour
    #: is scored against the other. The motion of the pair (t-1, t) comes from the same motion
    #: network in time order, inverted; only its camera motion warps frame t-1 (the object
    #: motions of that pair are defined on frame t-1's pixels), so seq_masks can move objects
    #: in the t+1 source only. Measured on the built-in streets: with it the masks collapse (at
    #: most 2 % of the test pixels above 0.5 after 1500 steps, every seed)
    min_reprojection: bool = False
    #: sequence variants: training pairs of frames recorded this many apart, (t, t+s) and with
    #: ``min_reprojection`` the source t-s, so every learned motion spans s frame intervals and
    #: a far point's parallax is s times larger (1 = consecutive frames, the paper's pairs).
    #: Only frames loaded s apart pair up (a split's frames with their neighbours s away). The
    #: depth is still predicted from one frame; the camera motion predicted for a test pair of
    #: consecutive frames is then outside the training range (s x smaller motions). Measured on
    #: the built-in streets (fully self-supervised, 1500 steps, seed 0), 2 lost: seq_nomasks
    #: 0.405 against 0.262 (the far bias -0.58 against -0.48, the 0-3 m pixels +1.20 against
    #: +0.97: twice the motion is harder to learn, near as well as far), seq_masks 0.330
    #: against 0.271
    frame_stride: int = 1
    #: a diagnostic, not a self-supervised recipe: the ground-truth camera motion of each
    #: training pair (``cam1_from_cam0``, and ``tm1_from_t`` for ``min_reprojection``'s t-1
    #: source) replaces the predicted camera motion in the photometric terms (seq_masks' object
    #: motions still come from the network), so the depth and the masks learn against a correct
    #: pose and the pose network gets no training signal (its test camera motion is untrained).
    #: It is supervision (the method names Supervision.EGOMOTION) and fixes the metric scale,
    #: so ``normalize_disparity`` is refused with it; every training pair needs ground-truth
    #: poses. Sequence variants only
    camera_motion_gt: bool = False
    #: a diagnostic, not a self-supervised recipe: seq_masks' masks in the loss are the ground-truth
    #: moving objects of frame t (its ``instance_mask``; mask k = the k-th moving instance by id,
    #: those beyond K merged into the last: :func:`~.data.instance_channels`) in place of the
    #: predicted ones, so the object motions learn on the true segmentation and the mask head gets
    #: no training signal (the test masks are untrained). It answers whether SfM-Net's object
    #: motions and depth can use a segmentation at all, apart from finding one. It is supervision
    #: (the method names Supervision.MASKS); every training frame t needs an instance mask.
    #: Measured on the built-in streets (1500 steps, seeds 0-2, no motion prior): with the global
    #: head the object motions were learned (the lead vehicle's cancelling the camera's, the
    #: oncoming ones towards the camera) and the moving pixels' photometric error fell from 0.22
    #: to 0.13-0.15, but their depth scored 0.370 / 0.427 / 0.439 against seq_nomasks' 0.400-0.402,
    #: still too far (log bias +0.25 / +0.32 / +0.32): a freely moving object's depth scale is
    #: not observable from two frames
    object_masks_gt: bool = False
    #: a diagnostic, not a self-supervised recipe: the true moving-object pixels of frame t (its
    #: ``instance_mask``, the batch's ``masks_t``) leave the photometric term of both sources at
    #: every scale (a coarser scale drops each pixel that pools any of them), so no wrong static
    #: explanation reaches their depth and it comes from the rest of the image alone (smoothness,
    #: and what the network generalises from the parked vehicles). It answers whether finding the
    #: moving pixels and dropping them, without a prior on their depth, would be enough. It is
    #: supervision (the method names Supervision.MASKS); every training frame t needs an instance
    #: mask. Measured on the built-in streets (fully self-supervised seq_nomasks, 1500 steps, seeds
    #: 0 / 1 / 2): 0.329 / 0.319 / 0.300 against the preset's 0.262 / 0.271 / 0.276, static 0.304 /
    #: 0.294 / 0.270 against 0.237 / 0.249 / 0.254, moving 0.471 / 0.471 / 0.468 against 0.402 /
    #: 0.400 / 0.400 (log bias +0.34 to +0.36 against +0.26):
    #: with no photometric signal at all the vehicles come out farther still, and the static scene
    #: loses too
    moving_pixels_gt_dropped: bool = False
    #: ``min_reprojection``'s t-1 source: False - the motion net runs on (t-1, t) in time order
    #: and the inverse of its camera motion warps frame t-1 (no object motions: its masks sit
    #: on frame t-1's pixels); True - it runs on (t, t-1), so its masks sit on frame t's pixels
    #: like those of (t, t+1), and all its motions, camera and objects, warp frame t-1 (each
    #: neighbour then has its own masks on frame t). Off in the presets: fully self-supervised
    #: seq_masks on the built-in streets (1500 steps, seed 0) kept its masks alive with it (17 %
    #: of the test pixels above 0.5, against 0 %), but they covered the static scene (17 %)
    #: more than the moving objects (9 %), took over the camera motion (heading 33 deg off) and
    #: the depth got worse (SI log RMSE 0.585 against 0.408)
    prev_pair_reversed: bool = False
    #: where the ``contact_prior`` term's objects come from (:mod:`.contact`): "unexplained" -
    #: connected components of the finest scale's pixels that the warp explains no better than
    #: standing still (those auto-masking drops), only while auto-masking is on; "unexplained_far" -
    #: those of them that a static point more than e times farther explains better (offline, under
    #: the preset's seq_nomasks seed 0: precision 0.62 on the moving objects, recall 0.16, against
    #: 0.35 / 0.46 for "unexplained"; benchmarks/sfmnet_contact_probe.py --regions); "under_ground" -
    #: components of the pixels ``auto_mask_under_ground`` drops (while auto-masking is on; with or
    #: without that option; measured with it: there); "object_masks" -
    #: seq_masks' masks above 0.5 (with ``object_masks_gt`` the true moving objects: with them,
    #: 1500 steps, seed 0, weight 0.1, the moving pixels scored 0.275, log bias +0.04, against
    #: 0.370 / +0.25 without the term, but the static scene 0.283 against 0.245: 0.286 in all)
    contact_regions: str = "unexplained"
    #: the ``contact_prior`` term pulls only regions that lie beyond their contact (nearer ones
    #: are left alone: :func:`~.contact.contact_prior`'s ``one_sided``). Measured (1500 steps,
    #: seed 0, weight 0.1): on the unexplained regions 0.448 against the two-sided 0.464 (the
    #: static scene collapsed all the same); on the true moving objects 0.300 against 0.286, the
    #: moving pixels 0.319 against 0.275, now too near (log bias -0.12)
    contact_one_sided: bool = False
    #: the ``contact_prior`` term counts only regions that stand up from the fitted ground by more
    #: than this mean log lift (:func:`~.contact.contact_prior`'s ``min_lift``; None: every region).
    #: Not trained: under the table's seq_nomasks seed 0 the unexplained regions that pass 0.1 are
    #: no purer (precision 0.32 on the moving objects, against 0.35 for all; recall 0.35 against
    #: 0.46; benchmarks/sfmnet_contact_probe.py --regions)
    contact_min_lift: float | None = None
    #: the ``contact_prior`` term pulls each column of a region to the contact of its own lowest
    #: pixel (vertical surfaces: :func:`~.contact.contact_prior`'s ``per_column``). Measured
    #: (1500 steps, seed 0, weight 0.1), one-sided on the unexplained regions: 0.432 (static
    #: 0.437, slope 0.42, moving 0.334), the least bad of those runs, far from the preset's 0.262
    contact_per_column: bool = False
    #: the ``contact_prior`` term counts only contacts among the rows the ground line is fitted
    #: on (:func:`~.contact.contact_prior`'s ``fitted_rows_only``). Measured (1500 steps, seed 0,
    #: weight 0.1), one-sided on the unexplained regions: 0.470, the far scene as near as without
    #: it (40-80 m bias -1.46): the collapse does not come from the contacts near the horizon;
    #: on the true moving objects (two-sided) 0.326 against 0.286 (static 0.322 against 0.283),
    #: the fitted line's horizon at row 0.9 of 64 (25.4 in the true depth)
    contact_fitted_rows_only: bool = False
    #: where the ``contact_prior`` term's ground line crosses the horizon: "fitted" - the free
    #: line through the lowest rows' quantiles (:func:`~.ground.ground_line`), which the depth
    #: network can move by bending its road (every contact run above did: its horizon rose from
    #: row 22 to rows 1-20 of 64); "camera_motion" - held at the focus of expansion of the pair's
    #: camera motion (the predicted one, or the true one with ``camera_motion_gt``; no gradient:
    #: :func:`~.ground.horizon_row`, a vehicle travels parallel to the ground), only the slope
    #: fitted (:func:`~.ground.ground_line_through`). On the training pairs of 12 drives under
    #: the preset's seq_nomasks seed 0 the predicted focus of expansion lies a median of 2.0 rows
    #: from the true one, the fitted line's horizon 7.1 rows above it (benchmarks/sfmnet_contact_probe.py
    #: --horizons). Measured (1500 steps, weight 0.1): on the true moving objects, seeds 0 / 1 / 2,
    #: 0.272 / 0.237 / 0.240 (moving 0.255 / 0.280 / 0.243) against the fitted line's 0.286 / 0.289 /
    #: 0.311; on the unexplained regions (seed 0) 0.413 against 0.464, on "unexplained_far" 0.351:
    #: the static scene still collapses without the true objects
    contact_horizon: str = "fitted"
    #: the ``upright_faces`` term's pixels stand up from the ground of their row by at least this
    #: log factor (:func:`~.upright.lifted_pixels`'s ``min_lift``)
    upright_min_lift: float = UPRIGHT_MIN_LIFT
    #: the ``upright_faces`` term leaves alone vertical steps of log disparity at least this large
    #: (occlusion edges; :func:`~.upright.upright_faces`' ``max_step``)
    upright_max_step: float = UPRIGHT_MAX_STEP
    #: drop pixels whose warp leaves the source image from the photometric terms (True), or
    #: keep them with the border-padded sample (False, monodepth2): with the mask a network can
    #: lower the loss by pushing hard pixels out of view (near road at the bottom of a forward-
    #: moving camera's frame, by predicting it too near). Keeping them did not help on the
    #: built-in streets (1500 steps, SI log RMSE, plain prediction): stereo 0.215 / 0.274 / 0.226
    #: over seeds 0-2 against 0.222 / 0.246 / 0.229 (seed 0's kept checkpoint scores 0.227),
    #: fully self-supervised seq_nomasks 0.550 against 0.506
    mask_out_of_view: bool = True
    #: random horizontal flips + colour jitter of training pairs (data.augment_pair)
    augment: bool = True
    #: depth supervision on log depth (True) or metres (False, the paper's L1)
    depth_sup_log: bool = True
    weights: LossWeights = field(default_factory=LossWeights)
    #: at test time, average the disparity predicted for the image with the mirrored disparity
    #: of the mirrored image (Godard et al. 2017's post-processing, without its border ramp,
    #: which did worse here); training is unchanged. The CPU preset switches it on: on the
    #: built-in streets (1500 steps) it took stereo from 0.227 / 0.246 / 0.229 to 0.209 / 0.232
    #: / 0.206 over seeds 0-2, and the stereo-loss sequence rows by 0.002-0.005
    test_flip_average: bool = False
    # --- optimisation ----------------------------------------------------------------
    batch_size: int = 4
    lr: float = 1e-3
    #: step decay of the learning rate: multiplied by ``lr_decay_factor`` from the step
    #: ``lr_decay_at`` x (total steps of the run) on (0 = constant learning rate)
    lr_decay_at: float = 0.0
    lr_decay_factor: float = 0.1
    grad_clip: float = 10.0
    #: the structure network gets no update for this many first steps (a warm-started
    #: structure net then keeps its depth while the motion network catches up)
    structure_frozen_steps: int = 0
    steps: int = 600

    def __post_init__(self) -> None:
        object.__setattr__(self, "variant", Variant(self.variant))
        object.__setattr__(self, "depth_head", DepthHead(self.depth_head))
        object.__setattr__(self, "pivot_mode", PivotMode(self.pivot_mode))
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
        if isinstance(self.photometric_upscale, bool) or not isinstance(self.photometric_upscale, int) \
                or self.photometric_upscale < 1:
            raise ValueError(f"need an integer photometric_upscale >= 1, got {self.photometric_upscale!r}")
        at_input = [n for n in ("flow_sup", "smooth_flow", "fb_consistency") if getattr(self.weights, n) > 0]
        if self.photometric_upscale > 1 and at_input:
            raise ValueError(f"photometric_upscale={self.photometric_upscale} computes the finest geometry above the "
                             f"input resolution, which {at_input} compare with maps at the input resolution; "
                             "set photometric_upscale=1 or those weights to 0")
        if self.pose_net not in POSE_NETS:
            raise ValueError(f"pose_net must be one of {POSE_NETS}, got {self.pose_net!r}")
        if not self.pose_widths or not self.corr_pose_widths:
            raise ValueError("pose_widths and corr_pose_widths must name at least one layer")
        if self.normalize_statistic not in NORMALIZE_STATISTICS:
            raise ValueError(f"normalize_statistic must be one of {NORMALIZE_STATISTICS}, got {self.normalize_statistic!r}")
        if self.object_motion_head not in OBJECT_MOTION_HEADS:
            raise ValueError(f"object_motion_head must be one of {OBJECT_MOTION_HEADS}, got {self.object_motion_head!r}")
        if self.object_motion_head != "global" and self.variant is not Variant.SEQ_MASKS:
            raise ValueError(f"object_motion_head={self.object_motion_head!r} applies to seq_masks (the variant with "
                             f"object motions), not {self.variant.value}")
        if self.object_motion_frame not in OBJECT_MOTION_FRAMES:
            raise ValueError(f"object_motion_frame must be one of {OBJECT_MOTION_FRAMES}, got {self.object_motion_frame!r}")
        if self.object_motion_frame != "scene" and self.variant is not Variant.SEQ_MASKS:
            raise ValueError(f"object_motion_frame={self.object_motion_frame!r} applies to seq_masks (the variant with "
                             f"object motions), not {self.variant.value}")
        field_terms = [n for n in ("object_motion_sparsity", "object_motion_smooth", "object_translation_l1")
                       if getattr(self.weights, n) > 0]
        if field_terms and self.variant is not Variant.SEQ_MASKS:
            raise ValueError(f"weights {field_terms} regularise the object motions, which only seq_masks has "
                             f"(variant {self.variant.value})")
        if self.mask_competition:
            if self.variant is not Variant.SEQ_MASKS or self.num_masks < 1:
                raise ValueError("mask_competition lets seq_masks' object motions compete with the camera's; "
                                 f"variant {self.variant.value} with {self.num_masks} masks has none")
            clash = [n for n in ("flow_sup", "smooth_flow", "fb_consistency", "object_motion_sparsity",
                                 "object_motion_smooth", "contact_prior") if getattr(self.weights, n) > 0]
            clash += [n for n, on in (("object_masks_gt", self.object_masks_gt),
                                      ("prev_pair_reversed", self.prev_pair_reversed),
                                      ("photometric_upscale > 1", self.photometric_upscale > 1),
                                      ("parallax_grad_boost > 1", self.parallax_grad_boost > 1.0)) if on]
            if clash:
                raise ValueError(f"mask_competition warps each hypothesis on its own and returns no blended flow, "
                                 f"which {clash} need; switch them off")
        object.__setattr__(self, "mask_competition_depth_scales", tuple(self.mask_competition_depth_scales))
        if any(not f > 0 for f in self.mask_competition_depth_scales):
            raise ValueError(f"mask_competition_depth_scales must be positive, got {self.mask_competition_depth_scales!r}")
        if isinstance(self.mask_competition_window, bool) or not isinstance(self.mask_competition_window, int) \
                or self.mask_competition_window < 1 or self.mask_competition_window % 2 == 0:
            raise ValueError(f"need an odd integer mask_competition_window >= 1, got {self.mask_competition_window!r}")
        if not 0.0 <= self.mask_competition_margin < 1.0:
            raise ValueError(f"need 0 <= mask_competition_margin < 1, got {self.mask_competition_margin!r}")
        if isinstance(self.mask_competition_from_step, bool) or not isinstance(self.mask_competition_from_step, int) \
                or self.mask_competition_from_step < 0:
            raise ValueError(f"need an integer mask_competition_from_step >= 0, got {self.mask_competition_from_step!r}")
        if self.weights.mask_assignment and not self.mask_competition:
            raise ValueError("weights.mask_assignment trains the masks on mask_competition's claims; set "
                             "mask_competition=True")
        if self.corr_coords and self.pose_net != "corr_encoder":
            raise ValueError(f"corr_coords applies to pose_net='corr_encoder', got pose_net={self.pose_net!r}")
        if self.corr_downsample < 0 or self.corr_max_disp < 0 or self.corr_feature_width < 1:
            raise ValueError("need corr_downsample >= 0, corr_max_disp >= 0 and corr_feature_width >= 1")
        if isinstance(self.auto_mask_from_step, bool) or not isinstance(self.auto_mask_from_step, int) \
                or self.auto_mask_from_step < 0:
            raise ValueError(f"need an integer auto_mask_from_step >= 0, got {self.auto_mask_from_step!r}")
        if not 0.0 <= self.auto_mask_margin < 1.0:
            raise ValueError(f"need 0 <= auto_mask_margin < 1, got {self.auto_mask_margin!r}")
        if self.structure_padding not in PADDINGS:
            raise ValueError(f"unknown structure_padding {self.structure_padding!r}; expected one of {PADDINGS}")
        if not self.parallax_grad_boost >= 1.0:
            raise ValueError(f"need parallax_grad_boost >= 1 (1 = off), got {self.parallax_grad_boost!r}")
        if self.parallax_grad_boost > 1.0 and at_input:
            raise ValueError(f"parallax_grad_boost scales the gradient through the finest geometry, which {at_input} "
                             "use too; set parallax_grad_boost=1 or those weights to 0")
        if not 0.0 <= self.photometric_trim < 1.0:
            raise ValueError(f"need 0 <= photometric_trim < 1, got {self.photometric_trim!r}")
        if not 0.0 <= self.lr_decay_at < 1.0 or not 0.0 < self.lr_decay_factor <= 1.0:
            raise ValueError("need 0 <= lr_decay_at < 1 and 0 < lr_decay_factor <= 1")
        if not 0 < self.min_depth_m < self.init_depth_m < self.max_depth_m:
            raise ValueError("need 0 < min_depth_m < init_depth_m < max_depth_m")
        negative = [f.name for f in dataclasses.fields(self.weights) if getattr(self.weights, f.name) < 0]
        if negative:
            raise ValueError(f"loss weights must be >= 0, got negative {negative}")
        if isinstance(self.frame_stride, bool) or not isinstance(self.frame_stride, int) or self.frame_stride < 1:
            raise ValueError(f"need an integer frame_stride >= 1, got {self.frame_stride!r}")
        if self.variant is Variant.STEREO and self.frame_stride != 1:
            raise ValueError("frame_stride applies to the sequence variants (a stereo pair is the left and right "
                             "image of one frame)")
        if self.variant is Variant.STEREO and self.min_reprojection:
            raise ValueError("min_reprojection applies to the sequence variants (a stereo pair has one source)")
        if self.prev_pair_reversed and not self.min_reprojection:
            raise ValueError("prev_pair_reversed chooses the motion of min_reprojection's t-1 source; "
                             "set min_reprojection=True too")
        if self.camera_motion_gt and self.variant is Variant.STEREO:
            raise ValueError("camera_motion_gt applies to the sequence variants (the stereo variant's camera motion "
                             "is the known baseline already)")
        if self.contact_horizon not in CONTACT_HORIZONS:
            raise ValueError(f"contact_horizon must be one of {CONTACT_HORIZONS}, got {self.contact_horizon!r}")
        if self.contact_regions not in CONTACT_REGIONS:
            raise ValueError(f"contact_regions must be one of {CONTACT_REGIONS}, got {self.contact_regions!r}")
        if self.weights.contact_prior and self.variant is Variant.STEREO:
            raise ValueError("weights.contact_prior applies to the sequence variants (its regions come from the "
                             "temporal warp or the motion masks)")
        for name in ("ground_straight", "upright_faces"):
            if getattr(self.weights, name) and self.variant is Variant.STEREO:
                raise ValueError(f"weights.{name} applies to the sequence variants (its ground line is held at the "
                                 "horizon of the temporal camera motion)")
        if isinstance(self.smooth_edge_gamma, bool) or not self.smooth_edge_gamma >= 0.0:
            raise ValueError(f"need smooth_edge_gamma >= 0, got {self.smooth_edge_gamma!r}")
        if not self.upright_min_lift > 0.0 or not self.upright_max_step > 0.0:
            raise ValueError(f"need upright_min_lift > 0 and upright_max_step > 0, got {self.upright_min_lift!r} and "
                             f"{self.upright_max_step!r}")
        if self.weights.contact_prior and self.contact_regions.startswith("unexplained") and not self.auto_mask:
            raise ValueError(f"contact_regions={self.contact_regions!r} takes the pixels that auto-masking drops; "
                             "set auto_mask=True or contact_regions='object_masks'")
        needs_sweep = [n for n, on in (("auto_mask_under_ground", self.auto_mask_under_ground),
                                       ("contact_regions='under_ground'",
                                        self.weights.contact_prior and self.contact_regions == "under_ground")) if on]
        if needs_sweep and (self.variant is Variant.STEREO or not self.auto_mask or self.photometric_upscale > 1):
            raise ValueError(f"{needs_sweep[0]} sweeps the depth under the temporal camera motion at the networks' "
                             "resolution while auto-masking runs: it needs a sequence variant, auto_mask=True and "
                             "photometric_upscale=1")
        if self.weights.contact_prior and self.contact_regions.startswith("unexplained") and self.photometric_upscale > 1:
            raise ValueError(f"contact_regions={self.contact_regions!r} labels the photometric error's pixels at the "
                             "networks' resolution; set photometric_upscale=1")
        if self.weights.contact_prior and self.contact_regions == "object_masks" and self.variant is not Variant.SEQ_MASKS:
            raise ValueError(f"contact_regions='object_masks' takes seq_masks' masks; variant {self.variant.value} has none")
        if self.moving_pixels_gt_dropped and self.variant is Variant.STEREO:
            raise ValueError("moving_pixels_gt_dropped applies to the sequence variants (a stereo pair sees no motion)")
        if self.object_masks_gt and self.variant is not Variant.SEQ_MASKS:
            raise ValueError(f"object_masks_gt replaces seq_masks' predicted masks; variant {self.variant.value} has none")
        if self.camera_motion_gt and self.weights.egomotion_sup:
            raise ValueError("camera_motion_gt replaces the predicted camera motion in the loss, so egomotion_sup "
                             "would supervise a motion that nothing uses; set weights.egomotion_sup=0")
        metric = metric_scale_terms(self.weights, self.camera_motion_gt)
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


def metric_scale_terms(weights: LossWeights, camera_motion_gt: bool = False) -> list[str]:
    """What in the loss fixes the metric scale: the switched-on terms among the stereo pair's
    known baseline (``photometric_stereo``), depth supervision and camera-motion supervision,
    and ``"camera_motion_gt"`` when the true camera motion replaces the predicted one."""
    terms = [name for name in ("photometric_stereo", "depth_sup", "egomotion_sup") if getattr(weights, name) > 0]
    return terms + (["camera_motion_gt"] if camera_motion_gt else [])


def _with_weights(base: LossWeights, weights: LossWeights | Any | None) -> LossWeights:
    """``base`` replaced by ``weights`` (a LossWeights) or updated by it (a mapping of term -> weight)."""
    if weights is None:
        return base
    return weights if isinstance(weights, LossWeights) else replace(base, **dict(weights))


def _weights_for_mode(mode: str, base: LossWeights, depth_w: float, ego_w: float) -> LossWeights:
    if mode == "self":
        return base
    if mode == "depth":
        return replace(base, depth_sup=depth_w)
    if mode == "egomotion":
        return replace(base, egomotion_sup=ego_w)
    raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")


#: KITTI-like street motion prior (metres per frame forward) used by the default CPU recipe
#: of the sequence variants; see the module note in method.py. A camera driving forward sees
#: the scene come towards it: cam1_from_cam0 has translation (0, 0, -forward).
STREET_FORWARD_PRIOR_M = 0.6
STREET_TRANSLATION_PRIOR_M = (0.0, 0.0, -STREET_FORWARD_PRIOR_M)


CPU_ROTATION_SCALE = 0.1
CPU_LR_DECAY_AT = 0.7
CPU_TRANSLATION_SCALE = 0.05
CPU_MASK_INIT_LOGIT = -1.0
#: the sequence variants' auto-masking starts at step 150. Fully self-supervised seq_nomasks on
#: the built-in streets, 1500 steps, SI log RMSE by seed 0 / 1 / 2, before normalize_disparity
#: (with it, auto-masking off scored 0.370 against 0.262 on seed 0): without auto-masking
#: 0.405 / 0.423 / 0.406 (the lead vehicle, which moves with the camera, 2.2 x too far); from
#: step 0: 0.334 / 0.522 / 0.479 (seeds 1 and 2 never locked their pose on: rotation 1.6 deg,
#: heading 13-15 deg off); from step 450: 0.384 / 0.397 / -; from 300: seed 2 0.374; from 150:
#: 0.393 / 0.407 / 0.369 (moving-object pixels 0.54 / 0.53 / 0.53 against 0.77 / 0.75 / 0.81
#: without, the static scene 0.37 / 0.39 / 0.34 against 0.33 / 0.36 / 0.33); seq_masks from
#: 150: 0.405 / 0.417 / 0.364 against 0.408 / 0.395 / 0.380 without
CPU_AUTO_MASK_FROM_STEP = 150


def cpu_small(variant: str | Variant = Variant.SEQ_NOMASKS, mode: str = "self",
              weights: LossWeights | Any | None = None, **overrides: Any) -> SfMNetConfig:
    """The CPU preset (see module docstring); ``weights`` replaces (a LossWeights) or updates (a
    mapping) the mode's loss weights."""
    variant = Variant(variant)
    base = LossWeights(photometric=1.0, smooth_disp_edge=1e-3,
                       smooth_mask=0.05 if variant is Variant.SEQ_MASKS else 0.0)
    w = _with_weights(_weights_for_mode(mode, base, depth_w=1.0, ego_w=1.0), weights)
    fields = dict(
        variant=variant, mode=mode, preset="cpu_small", test_flip_average=True, weights=w,
        # the mean disparity fixed wherever nothing in the loss fixes the scale (see the field)
        normalize_disparity=overrides.pop("normalize_disparity",
                                          variant is not Variant.STEREO and not metric_scale_terms(
                                              w, overrides.get("camera_motion_gt", False))),
        # learning rate x 0.1 for the last 30 % of the steps: stereo SI log RMSE 0.276 -> 0.269
        # after 1500 steps on the 40 built-in training drives; fully self-supervised seq_nomasks
        # did better without it (0.258 / 0.261 / 0.254 over seeds 0-2 against 0.262 / 0.271 /
        # 0.276) but not over 3000 steps (0.306 / 0.250 / 0.280 against 0.258 / 0.245 / 0.243);
        # seq_masks did not (0.275 / 0.295 / 0.301 against 0.271 / 0.304 / 0.292)
        lr_decay_at=CPU_LR_DECAY_AT,
        translation_prior_m=STREET_TRANSLATION_PRIOR_M if variant is not Variant.STEREO else (0.0, 0.0, 0.0),
        # with 0.01 x output (monodepth2's pose scaling) the motion head stayed constant over
        # 1500 steps (same pose for every pair, 2-degree turns missed); rotation cannot collapse
        # with depth, so it gets 0.1, translation a gentler 0.05 around the prior
        # (stereo has no motion network: its fields keep the dataclass defaults)
        # pose from its own encoder over a correlation volume: with the FC head over the motion
        # U-Net's pooled features the predicted yaw stayed constant across pairs even under
        # ego-motion supervision; a plain conv encoder over the stacked pair learned the
        # training drives rather than motion (see the pose_net field); with the correlation
        # encoder the test rotation error of the four sequence runs of
        # benchmarks/sfmnet_learning.py (1500 steps, seeds 0-2, before auto-masking) was
        # 0.29-0.37 deg, against 0.70-0.95 with the stacked-frame encoder
        **({} if variant is Variant.STEREO else {"rotation_scale": CPU_ROTATION_SCALE,
                                                 "translation_scale": CPU_TRANSLATION_SCALE,
                                                 "pose_net": "corr_encoder"}),
        # masks: with the dataclass's -2 start and 0.01 x output for object translations, every
        # mask collapsed (2e-5 of the test pixels masked after 1500 steps with stereo pairs in
        # the loss); the street's vehicles move ~1 m per frame relative to the camera, which
        # 0.01 x output reaches only slowly. -1 (sigmoid 0.27) and 0.05 kept the masks alive.
        **({"mask_init_logit": CPU_MASK_INIT_LOGIT, "object_translation_scale": CPU_TRANSLATION_SCALE}
           if variant is Variant.SEQ_MASKS else {}),
        # frame t-1 as a second source (per-pixel minimum): fully self-supervised seq_nomasks
        # 0.506 -> 0.438 (seed 0) and 0.524 -> 0.424 (seed 1, flip-averaged) after 1500 steps,
        # the mean vertical unit translation +0.04 -> -0.01 (the test drives' truth: +0.021); with
        # the stereo term 0.251 -> 0.209 (seed 2)
        min_reprojection=variant is not Variant.STEREO,
        # monodepth2's auto-masking, from step 150 (CPU_AUTO_MASK_FROM_STEP)
        auto_mask=variant is not Variant.STEREO,
        auto_mask_from_step=CPU_AUTO_MASK_FROM_STEP if variant is not Variant.STEREO else 0,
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
        weights=_with_weights(_weights_for_mode(mode, base, depth_w=1.0, ego_w=1.0), weights), lr=1e-4, steps=100_000,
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


def config_from_dict(d: dict[str, Any]) -> SfMNetConfig:
    d = dict(d)
    names = {f.name for f in dataclasses.fields(SfMNetConfig)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"unknown SfMNetConfig fields {sorted(unknown)}")
    if "weights" in d:
        d["weights"] = LossWeights(**d["weights"])
    for key in ("structure_widths", "motion_widths", "translation_prior_m", "pose_widths", "corr_pose_widths",
                "mask_competition_depth_scales"):
        if key in d:
            d[key] = tuple(d[key])
    return SfMNetConfig(**d)


def config_to_json(cfg: SfMNetConfig) -> str:
    return json.dumps(config_to_dict(cfg), indent=2, sort_keys=True)
