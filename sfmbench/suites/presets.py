"""The suites and profiles of sfmbench, as plain data.

Paper: Vijayanarasimhan et al., 2017, "SfM-Net: Learning of Structure and Motion from Video"
(arXiv:1704.07804). The paper's numbers beside ours, each with its source
(:class:`~sfmbench.suites.spec.PaperValue`): ``kitti_depth`` takes the scale-invariant log RMSE
of the three variants on KITTI 2012 / 2015 from the paper's Table 1; ``tum_pose`` the paper's
Table 2 (TUM RGB-D freiburg1, frame-to-frame relative pose error) as printed, both its column
pairs: the benchmark's baseline trajectories (Sturm et al. 2012) and SfM-Net; ``moseg_iou`` the
best-match IoU that the paper's text gives for its MoSeg experiment. ``kitti_odometry`` and
``kitti_flow`` are not in the paper.
"""
from __future__ import annotations

from ..metrics.depth import Crop
from ..scale import ScaleProtocol
from ..types import Supervision
from .spec import (
    Association,
    DataRef,
    DepthProtocol,
    FitScope,
    MaskProtocol,
    MethodSpec,
    PaperValue,
    PoseProtocol,
    Profile,
    Suite,
    TableColumn,
    Task,
    frozen_map,
)

PAPER = "SfM-Net (Vijayanarasimhan et al., 2017)"
TABLE1 = f"{PAPER}, Table 1"
TABLE2 = f"{PAPER}, Table 2"

NONE = frozenset({Supervision.NONE})
STEREO = frozenset({Supervision.STEREO})
DEPTH = frozenset({Supervision.DEPTH})

# Long-form metric names the runner writes (see sfmbench.runner.scoring).
SI_LOG = "si_log_rmse"
SI_LOG_MOVING = "si_log_rmse_moving"
SI_LOG_STATIC = "si_log_rmse_static"
COVERAGE = "coverage"
D1_ALL = "d1_all"
D1_BAD_PX = "d1_bad_px"
D1_GT_PX = "d1_gt_px"
RPE_T = "rpe_trans_m_rmse"
RPE_R = "rpe_rot_deg_rmse"
KITTI_T = "kitti_t_err_pct"
KITTI_R = "kitti_r_err_deg_per_100m"
IOU = "best_match_iou"
# optical flow (sfmbench.runner.scoring.score_flow): per-frame EPE (px) and the pooled Fl counts
EPE_ALL, EPE_NOC, EPE_FG = "flow_epe_all", "flow_epe_noc", "flow_epe_fg"

KITTI_2012 = "KITTI 2012"
KITTI_2015 = "KITTI 2015"

# --- kitti_depth: Table 1 -------------------------------------------------------------------

_FLOOR_NOTE = "floor: uses training depth, no image"
#: The right image of the pair at test time, for a stereo matcher (the SfM-Net rows never get it
#: at test time: they predict from the left image alone).
_STEREO_AT_TEST = frozenset({"stereo"})
_D1_LEGEND = ("`D1-all` (%) = KITTI 2015's disparity outlier rate (its devkit's D1-all) over the pixels with "
              "ground-truth disparity: a pixel is bad when its disparity error is > 3 px and > 5 % of the true "
              "disparity; missing predictions are first filled as the devkit does (a row's holes take the "
              "farther of the two neighbouring estimates, its ends the nearest), not counted as bad; the "
              "pixel counts are pooled over the dataset's frames. A depth map becomes disparity through the "
              "ground truth's own fx * B. Metric rows only: blank (–) for median-scaled rows, which have no "
              "metric disparity.")
#: SfM-Net's CPU recipe can anchor the camera translation at a street motion prior (see
#: sfmbench.models.sfmnet.config.STREET_FORWARD_PRIOR_M); the paper's rows had none, and neither
#: do ours: every SfM-Net row switches it off.
_NO_PRIOR = frozen_map({"overrides": frozen_map({"translation_prior_m": (0.0, 0.0, 0.0)})})

#: Training steps of the SfM-Net fits in the ``default`` profile, sized so that the whole
#: ``kitti_depth`` run stays within minutes on 2 CPU cores (the README's main command). The
#: ``paper`` profile trains for the preset's own steps; ``--models`` with ``steps=`` is not
#: needed to go further: ``sfmbench train --steps N`` and a ``checkpoint`` row config do that.
#: The street motion prior of SfM-Net's CPU recipe (``translation_prior_m``) stays available as
#: a model option but is not a default row: the paper's Table 1 rows are fully self-supervised.
#: The sequence variants with the right frames in the loss as well (monodepth2's "MS"
#: training; ``weights.photometric_stereo``): extra rows beside the paper's, granted the stereo
#: pairs and named so; without a motion prior (the stereo term fixes the scale).
_STEREO_LOSS = frozen_map({"overrides": frozen_map({"translation_prior_m": (0.0, 0.0, 0.0),
                                                    "weights": frozen_map({"photometric_stereo": 1.0})})})
KITTI_DEFAULT_STEREO_STEPS = 1500
KITTI_DEFAULT_SEQ_STEPS = 1500


def _default_steps(steps: int):
    return frozen_map({"default": frozen_map({"steps": steps})})


def _steps_note(steps: int) -> str:
    # the CPU preset of the default profile averages each depth map with the mirrored image's
    # (SfMNetConfig.test_flip_average), which the row must say
    return f"default profile: {steps} training steps, depth flip-averaged at test time"


KITTI_DEPTH = Suite(
    name="kitti_depth",
    title="Depth on KITTI stereo 2012 / 2015 test frames (paper Table 1)",
    task=Task.DEPTH,
    train=(DataRef("kitti_raw", "KITTI raw", split="train"),),
    test=(
        DataRef("kitti_stereo_2012", KITTI_2012),
        DataRef("kitti_stereo_2015", KITTI_2015),
    ),
    fit_scope=FitScope.TRAIN_SPLIT,
    methods=(
        MethodSpec("sfmnet_stereo", "stereo", supervision=STEREO, scale=ScaleProtocol.METRIC,
                   paper_key="stereo", profile_config=_default_steps(KITTI_DEFAULT_STEREO_STEPS),
                   note=f"stereo pairs, known baseline, no masks; {_steps_note(KITTI_DEFAULT_STEREO_STEPS)}"),
        MethodSpec("sfmnet_seq_masks", "seq_masks", config=_NO_PRIOR, supervision=NONE,
                   scale=ScaleProtocol.MEDIAN, paper_key="seq_masks",
                   profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note=("monocular sequence, K=3 motion masks; fully self-supervised (no motion prior); "
                         + _steps_note(KITTI_DEFAULT_SEQ_STEPS))),
        MethodSpec("sfmnet_seq_nomasks", "seq_nomasks", config=_NO_PRIOR, supervision=NONE,
                   scale=ScaleProtocol.MEDIAN, paper_key="seq_nomasks",
                   profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note=("monocular sequence, camera motion only; fully self-supervised (no motion prior); "
                         + _steps_note(KITTI_DEFAULT_SEQ_STEPS))),
        MethodSpec("sfmnet_seq_masks", "seq_masks_stereo_loss", config=_STEREO_LOSS, supervision=STEREO,
                   scale=ScaleProtocol.MEDIAN,
                   profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note=("sequence, K=3 motion masks, plus stereo pairs in the loss (known baseline; "
                         "monodepth2's MS setting, not a paper row); " + _steps_note(KITTI_DEFAULT_SEQ_STEPS))),
        MethodSpec("sfmnet_seq_nomasks", "seq_nomasks_stereo_loss", config=_STEREO_LOSS, supervision=STEREO,
                   scale=ScaleProtocol.MEDIAN,
                   profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note=("sequence, camera motion only, plus stereo pairs in the loss (known baseline; "
                         "monodepth2's MS setting, not a paper row); " + _steps_note(KITTI_DEFAULT_SEQ_STEPS))),
        MethodSpec("opencv_sgbm", supervision=NONE, scale=ScaleProtocol.METRIC, inputs=_STEREO_AT_TEST,
                   note=("classical dense stereo (OpenCV SGBM), nothing learned; sees the right image at "
                         "test time (the SfM-Net rows do not), metric from the known baseline")),
        MethodSpec("opencv_vo", supervision=NONE, scale=ScaleProtocol.MEDIAN, note="sparse triangulated depth"),
        MethodSpec("colmap", supervision=NONE, scale=ScaleProtocol.MEDIAN, note="sparse SfM depth"),
        MethodSpec("const_depth", supervision=DEPTH, scale=ScaleProtocol.METRIC, note=_FLOOR_NOTE),
        MethodSpec("layout_prior", supervision=DEPTH, scale=ScaleProtocol.METRIC, note=_FLOOR_NOTE),
    ),
    columns=(
        TableColumn(SI_LOG, "SI log RMSE"),
        TableColumn(SI_LOG_MOVING, "moving px"),
        TableColumn(COVERAGE, "coverage", lower_is_better=False),
        TableColumn(D1_ALL, "D1-all (%)", aggregate="pooled", ratio_of=(D1_BAD_PX, D1_GT_PX), ratio_scale=100.0,
                    legend=_D1_LEGEND),
    ),
    depth=DepthProtocol(crop=Crop.NONE),
    paper=frozen_map({
        ("stereo", KITTI_2012, SI_LOG): PaperValue(0.31, TABLE1),
        ("stereo", KITTI_2015, SI_LOG): PaperValue(0.34, TABLE1),
        ("seq_masks", KITTI_2012, SI_LOG): PaperValue(0.45, TABLE1),
        ("seq_masks", KITTI_2015, SI_LOG): PaperValue(0.41, TABLE1),
        ("seq_nomasks", KITTI_2012, SI_LOG): PaperValue(0.77, TABLE1),
        ("seq_nomasks", KITTI_2015, SI_LOG): PaperValue(1.25, TABLE1),
    }),
    paper_note="SI log RMSE = scale-invariant log error (Eigen et al. 2014, lambda 1), per image, averaged.",
)

# --- tum_pose: Table 2 ----------------------------------------------------------------------

#: The paper's five freiburg1 rooms (real data); on the built-in data every room is used.
#: Training steps of the per-sequence SfM-Net fit in the default profile (5 fits per run).
TUM_DEFAULT_STEPS = 1500

TUM_ROOMS = ("freiburg1_360", "freiburg1_plant", "freiburg1_teddy", "freiburg1_desk", "freiburg1_desk2")

#: The paper's Table 2, as printed: (room, translation (m), rotation (deg)) of the benchmark's
#: baseline trajectories (Sturm et al. 2012) and of SfM-Net.
TABLE2_BASELINE = (("360", 0.099, 0.474), ("plant", 0.016, 1.053), ("teddy", 0.020, 1.14),
                   ("desk", 0.008, 0.495), ("desk2", 0.099, 0.61))
TABLE2_SFMNET = (("360", 0.009, 1.123), ("plant", 0.011, 0.796), ("teddy", 0.0123, 0.877),
                 ("desk", 0.012, 0.848), ("desk2", 0.012, 0.974))
TUM_BASELINE_KEY = "tum_baseline"


def _table2(key: str, rows, column: str) -> dict:
    source = f"{TABLE2}, {column} columns"
    out = {}
    for room, trans, rot in rows:
        out[(key, room, RPE_T)] = PaperValue(trans, source)
        out[(key, room, RPE_R)] = PaperValue(rot, source)
    return out


TUM_POSE = Suite(
    name="tum_pose",
    title="Frame-to-frame relative pose error on TUM RGB-D (paper Table 2)",
    task=Task.POSE,
    test=(DataRef("tum_rgbd", "TUM RGB-D", sequences=TUM_ROOMS, inputs=frozenset({"depth"})),),
    fit_scope=FitScope.PER_SEQUENCE,
    methods=(
        MethodSpec("sfmnet_seq_masks", "depth_supervised", config=frozen_map({"mode": "depth", **_NO_PRIOR}),
                   supervision=DEPTH, scale=ScaleProtocol.METRIC, paper_key="sfmnet",
                   profile_config=frozen_map({"default": frozen_map({"steps": TUM_DEFAULT_STEPS})}),
                   note=f"trained per sequence with Kinect depth supervision (as the paper), no motion prior; "
                        f"default profile: {TUM_DEFAULT_STEPS} steps per sequence"),
        MethodSpec("opencv_vo", "depth_pnp", config=frozen_map({"scale": "depth_pnp"}), supervision=NONE,
                   scale=ScaleProtocol.METRIC, note="essential matrix + PnP on Kinect depth"),
        MethodSpec("opencv_rgbd", supervision=NONE, scale=ScaleProtocol.METRIC, note="OpenCV RGB-D odometry (cv2.Odometry)"),
        MethodSpec("colmap", supervision=NONE, scale=ScaleProtocol.GT_PAIR_NORM, note="monocular SfM"),
        MethodSpec("identity_pose", supervision=NONE, scale=ScaleProtocol.METRIC, note="floor: no motion"),
    ),
    columns=(
        TableColumn(RPE_T, "trans. (m)", aggregate="value"),
        TableColumn(RPE_R, "rot. (deg)", aggregate="value"),
    ),
    pose=PoseProtocol(delta=1, association=Association.EVO),
    per_sequence_columns=True,
    paper=frozen_map({**_table2("sfmnet", TABLE2_SFMNET, "'ours'"),
                      **_table2(TUM_BASELINE_KEY, TABLE2_BASELINE, "'baseline'")}),
    paper_sequences=tuple(room for room, _, _ in TABLE2_SFMNET),
    paper_rows=frozen_map({TUM_BASELINE_KEY: (
        "the TUM benchmark's own baseline trajectories, which the paper's Table 2 compares against "
        "(Sturm et al. 2012): trajectory files, not a method; `--results tum_baseline=DIR` scores them")}),
    paper_note=("Paper columns: the paper's Table 2 as printed, its 'ours' columns beside the SfM-Net row and "
                "its 'baseline' columns (the benchmark's baseline trajectories, Sturm et al. 2012) beside the "
                "`tum_baseline` row; each sequence column takes the values of the paper's room of that name "
                "(360, plant, teddy, desk, desk2). Ours: RMSE over all frame-to-frame pairs (delta 1 frame); the "
                "paper's caption, 'camera pose relative error from frame to frame', names no statistic."),
)

# --- moseg_iou ------------------------------------------------------------------------------

MOSEG_IOU = Suite(
    name="moseg_iou",
    title="Moving-object segmentation on MoSeg: best-match IoU over 2K proposals",
    task=Task.MASKS,
    test=(DataRef("moseg", "MoSeg"),),
    fit_scope=FitScope.TEST_IMAGES,
    methods=(
        MethodSpec("sfmnet_seq_masks", "seq_masks", config=_NO_PRIOR, supervision=NONE,
                   scale=ScaleProtocol.NOT_APPLICABLE, paper_key="seq_masks",
                   profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note=("self-supervised on the test videos' images (no labels), no motion prior; "
                         + _steps_note(KITTI_DEFAULT_SEQ_STEPS))),
        MethodSpec("motion_seg_classical", supervision=NONE, scale=ScaleProtocol.NOT_APPLICABLE,
                   note="dense flow vs dominant motion"),
        MethodSpec("full_mask", supervision=NONE, scale=ScaleProtocol.NOT_APPLICABLE, note="floor: one full mask"),
    ),
    columns=(TableColumn(IOU, "best-match IoU", lower_is_better=False),),
    masks=MaskProtocol(threshold=0.5),
    paper=frozen_map({("seq_masks", "MoSeg", IOU): PaperValue(0.29, f"{PAPER}, MoSeg experiment")}),
    paper_note="Each ground-truth object against the best of 6 proposals (3 masks at 0.5 and their complements).",
)

# --- kitti_odometry (beyond the paper) ------------------------------------------------------

KITTI_ODOMETRY = Suite(
    name="kitti_odometry",
    title="Camera motion on KITTI odometry (beyond the paper)",
    task=Task.POSE,
    train=(DataRef("kitti_raw", "KITTI raw", split="train"),),
    test=(DataRef("kitti_odometry", "KITTI odometry"),),
    fit_scope=FitScope.TRAIN_SPLIT,
    methods=(
        MethodSpec("sfmnet_seq_masks", "seq_masks", config=_NO_PRIOR, supervision=NONE, scale=ScaleProtocol.GT_PAIR_NORM,
                   profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note="camera motion of the kitti_depth model (same fit), fully self-supervised"),
        MethodSpec("sfmnet_seq_nomasks", "seq_nomasks", config=_NO_PRIOR, supervision=NONE, scale=ScaleProtocol.GT_PAIR_NORM,
                   profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note="camera motion of the kitti_depth model (same fit), fully self-supervised"),
        MethodSpec("sfmnet_seq_masks", "seq_masks_stereo_loss", config=_STEREO_LOSS, supervision=STEREO,
                   scale=ScaleProtocol.GT_PAIR_NORM, profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note="camera motion of the kitti_depth model (same fit), stereo pairs in the loss"),
        MethodSpec("sfmnet_seq_nomasks", "seq_nomasks_stereo_loss", config=_STEREO_LOSS, supervision=STEREO,
                   scale=ScaleProtocol.GT_PAIR_NORM, profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note="camera motion of the kitti_depth model (same fit), stereo pairs in the loss"),
        MethodSpec("opencv_vo", supervision=NONE, scale=ScaleProtocol.GT_PAIR_NORM, note="monocular VO"),
        MethodSpec("colmap", supervision=NONE, scale=ScaleProtocol.GT_PAIR_NORM, note="monocular SfM"),
        MethodSpec("identity_pose", supervision=NONE, scale=ScaleProtocol.METRIC, note="floor: no motion"),
    ),
    columns=(
        TableColumn(RPE_T, "RPE trans. (m)", aggregate="value"),
        TableColumn(RPE_R, "RPE rot. (deg)", aggregate="value"),
        TableColumn(KITTI_T, "t_err (%)", aggregate="value"),
        TableColumn(KITTI_R, "r_err (deg/100 m)", aggregate="value"),
    ),
    pose=PoseProtocol(delta=1, association=Association.EVO, kitti_devkit=True),
    per_sequence_columns=True,
    paper_note="Not in the paper. KITTI devkit errors need segments of 100..800 m (blank on short sequences).",
)

# --- kitti_flow (beyond the paper) ----------------------------------------------------------


def _fl_column(region: str, heading: str, legend: str = "") -> TableColumn:
    return TableColumn(f"fl_{region}", heading, aggregate="pooled",
                       ratio_of=(f"fl_{region}_bad_px", f"fl_{region}_gt_px"), ratio_scale=100.0, legend=legend)


_FLOW_LEGEND = (
    "Flow (`sfmbench.metrics.flow`, the KITTI devkits' definitions) over the pixels with ground-truth flow "
    "(`flow_occ`, occluded ones included; `noc` = `flow_noc`'s non-occluded pixels), background and foreground "
    "split by `obj_map` (0 = background, the moving objects > 0). EPE = end-point error |prediction - truth| "
    "(px), the mean over each image's pixels, then over the images (the 2012 devkit's average error). Fl = "
    "the percentage of outliers, pixels with an error > 3 px and > 5 % of the true flow's length, the counts "
    "pooled over every image (the 2015 devkit's Fl-bg, Fl-fg, Fl-all). A method must give a finite flow at "
    "every pixel with ground truth.")

KITTI_FLOW = Suite(
    name="kitti_flow",
    title="Optical flow on KITTI 2015 training pairs (beyond the paper)",
    task=Task.FLOW,
    train=(DataRef("kitti_raw", "KITTI raw", split="train"),),
    test=(DataRef("kitti_stereo_2015", KITTI_2015),),
    fit_scope=FitScope.TRAIN_SPLIT,
    methods=(
        MethodSpec("sfmnet_seq_masks", "seq_masks", config=_NO_PRIOR, supervision=NONE,
                   scale=ScaleProtocol.NOT_APPLICABLE, profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note=("the flow its depth, camera motion and K=3 masked object motions compose (the kitti_depth "
                         "fit, fully self-supervised)")),
        MethodSpec("sfmnet_seq_nomasks", "seq_nomasks", config=_NO_PRIOR, supervision=NONE,
                   scale=ScaleProtocol.NOT_APPLICABLE, profile_config=_default_steps(KITTI_DEFAULT_SEQ_STEPS),
                   note="the flow of its depth and camera motion alone (the kitti_depth fit, fully self-supervised)"),
        MethodSpec("opencv_flow", "dis", config=frozen_map({"algorithm": "dis"}), supervision=NONE,
                   scale=ScaleProtocol.NOT_APPLICABLE,
                   note="classical dense flow: DIS (Kroeger et al. 2016), OpenCV's medium preset"),
        MethodSpec("opencv_flow", "farneback", config=frozen_map({"algorithm": "farneback"}), supervision=NONE,
                   scale=ScaleProtocol.NOT_APPLICABLE, note="classical dense flow: Farneback (2003), OpenCV"),
        MethodSpec("rigid_flow", supervision=NONE, scale=ScaleProtocol.NOT_APPLICABLE, inputs=_STEREO_AT_TEST,
                   note=("static-world flow: opencv_sgbm's stereo depth moved by opencv_vo's camera motion (PnP on "
                         "that depth); sees the right image; no model of moving objects")),
        MethodSpec("zero_flow", supervision=NONE, scale=ScaleProtocol.NOT_APPLICABLE, note="floor: no motion"),
    ),
    columns=(
        TableColumn(EPE_ALL, "EPE-all (px)"),
        TableColumn(EPE_NOC, "EPE-noc (px)"),
        TableColumn(EPE_FG, "EPE-fg (px)"),
        _fl_column("bg", "Fl-bg (%)"),
        _fl_column("fg", "Fl-fg (%)"),
        _fl_column("all", "Fl-all (%)", legend=_FLOW_LEGEND),
    ),
    paper_note=("Not in the paper: its KITTI 2015 figure shows SfM-Net's masks and flow beside the ground truth "
                "without a score."),
)

SUITES: dict[str, Suite] = {s.name: s for s in (KITTI_DEPTH, TUM_POSE, MOSEG_IOU, KITTI_ODOMETRY, KITTI_FLOW)}
#: Meta-suites: a name that runs several suites in order.
GROUPS: dict[str, tuple[str, ...]] = {"all": tuple(SUITES)}

# --- profiles -------------------------------------------------------------------------------

PROFILES: dict[str, Profile] = {
    p.name: p
    for p in (
        Profile("smoke", "seconds, for tests: the generator's tiny preset, 2 sequences of at most 4 frames",
                synth_preset="tiny", max_test_sequences=2, max_train_sequences=2, max_frames=4, figures=1),
        Profile("default", "the built-in scenes (generator preset 'default'), a few CPU minutes per suite",
                synth_preset="default", figures=2),
        Profile("paper", "paper-sized networks, resolution and steps (SfM-Net's paper preset): for a GPU "
                         "and the real datasets", synth_preset="default", figures=4),
    )
}
