"""``colmap``: COLMAP incremental reconstruction through pycolmap (CPU), per sequence.

Per sequence, in ``<ctx.work_dir>/colmap/<sequence>/`` (a temporary folder without a work
dir): the frames as PNG, a fresh database, SIFT extraction (CPU, on the image shrunk to at most
``max_image_size`` pixels on its longest side), exhaustive matching for
short sequences (``matching="auto"``: up to ``exhaustive_max_frames``) else sequential,
incremental mapping with a fixed random seed. Known intrinsics become one fixed camera
(:func:`colmap_camera`; principal point converted with :meth:`Intrinsics.to_colmap_principal_point`:
COLMAP's pixel centres are at +0.5; no focal, principal-point or distortion refinement):
``PINHOLE`` without distortion; with ``Intrinsics.distortion`` (TUM freiburg1/2, stored
distorted) COLMAP's ``OPENCV`` model (fx, fy, cx, cy, k1, k2, p1, p2) when k3 = 0, else
``FULL_OPENCV`` (the same plus k3, and k4 = k5 = k6 = 0): the same radial-tangential model as
:mod:`sfmbench.geometry.distortion`, so COLMAP undistorts the keypoints it detects in the stored
images itself; COLMAP's check that discards cameras with large distortion parameters as
"bogus" is widened to cover the known ones (:data:`KNOWN_EXTRA_PARAM_MARGIN`). The sparse depth
stays at the observations' stored (distorted) pixels. The initialisation is tuned for
forward motion (defaults fail on driving: see the constants). ``multiple_models`` may give
several models: the one with most registered frames is used and all sizes are reported.

Output per frame: ``cam1_from_cam0 = cam_from_world[i+1] @ inv(cam_from_world[i])`` when both
frames are registered, else None with ``info["missing"] = True`` (scored as missing, never
dropped); sparse depth from the 3D points the frame observes (camera z at the observation's
pixel). Unregistered frames are listed by name in every prediction's info. A failed mapping
gives poses None, empty depth and ``info["failed"] = True`` with the reason and the log path.

COLMAP's glog output goes to ``colmap.log`` in the work folder (file descriptors 1 and 2 are
redirected around the pycolmap calls), not to the terminal.

Interrupts: pycolmap's feature extraction, sequential matching and incremental mapping check
for Ctrl-C (SIGINT) while they run and raise KeyboardInterrupt; its exhaustive matching checks
only between blocks of 50 images, i.e. never within a sequence matched exhaustively, so that
stage runs in a child process that an interrupt kills (:mod:`sfmbench.baselines.colmap_match`).
A database left by an interrupted (or killed) run, with its SQLite side files, is removed
before the sequence is reconstructed again.

Scale sources (the ``scale`` option, a :class:`~sfmbench.scale.ScaleSource`): ``none``
(reconstruction units), ``gt_sequence`` (one factor per sequence: sum of ground-truth pair
translation norms / sum of predicted, applied to poses and depth), ``gt_norm`` (each pair's
translation to its ground-truth norm; depth with the sequence factor).

pycolmap is pinned: its options API moves between releases (see ``PYCOLMAP_SERIES``).
Importing pycolmap before the system zlib is loaded makes every later zlib user (PNG writes in
Pillow/OpenCV, ``zlib.compress``) crash with ``free(): invalid pointer`` (measured with
pycolmap 4.2.1 here), so :func:`import_pycolmap` imports ``zlib`` first.
"""
from __future__ import annotations

import contextlib
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterator
from collections.abc import Sequence as SequenceABC
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, PluginError
from ..geometry.distortion import distortion_coefficients, has_distortion
from ..geometry.transforms import se3_inverse
from ..models.base import FitContext, Method
from ..scale import Scale, ScaleSource
from ..types import Capability, Intrinsics, Prediction, Sequence, Supervision
from .colmap_match import match_exhaustive_in_child
from .features import DEFAULT_MASK_THRESHOLD, per_frame_masks, static_pixels
from .opencv_vo import sparse_depth_map
from .scale import gt_cam1_from_cam0, sequence_scale, with_translation_scale

#: The pycolmap release series this wrapper is written and tested against.
PYCOLMAP_SERIES = "4.2."
#: Sequences up to this many frames are matched exhaustively, longer ones sequentially.
DEFAULT_EXHAUSTIVE_MAX_FRAMES = 30
#: Sequential matching: each frame against this many following frames.
DEFAULT_SEQUENTIAL_OVERLAP = 10
DEFAULT_MAX_NUM_FEATURES = 8192
#: SIFT extraction: images whose longest side exceeds this (pixels) are shrunk first (COLMAP
#: returns the keypoints in full-resolution pixels); None = COLMAP's default (3200). As
#: opencv_vo's working width: speed, accuracy and registered frames per size in
#: docs/baselines.md; the built-in scenes (416 and 320 px) are not shrunk.
DEFAULT_MAX_IMAGE_SIZE = 720
#: Initialisation tuned for forward motion (COLMAP defaults 16 deg, 0.95, 100 fail on driving).
DEFAULT_INIT_MIN_TRI_ANGLE_DEG = 4.0
DEFAULT_INIT_MAX_FORWARD_MOTION = 1.0
DEFAULT_INIT_MIN_NUM_INLIERS = 50
#: Two-view verification calls a pair planar/panoramic when a homography explains more than
#: this share of the essential-matrix inliers (COLMAP default 0.8); the mapper then
#: initialises from a homography decomposition. On the built-in street scenes (far facades,
#: 416x128) that happened for every pair and gave a sideways camera (80 deg direction error).
DEFAULT_MAX_H_INLIER_RATIO = 0.8
#: COLMAP's default 10 silently drops short models; test sequences can be 2-7 frames.
DEFAULT_MIN_MODEL_SIZE = 2
#: glog level kept in the log file (0 INFO, 1 WARNING, 2 ERROR).
DEFAULT_LOG_LEVEL = 0
#: One thread by default: COLMAP is only deterministic for a seed when single-threaded.
DEFAULT_NUM_THREADS = 1
MATCHING_MODES = ("auto", "exhaustive", "sequential")
#: The files SQLite keeps beside a database while it is open (left behind when a run is killed;
#: a fresh database beside a stale write-ahead log reads as malformed and aborts COLMAP).
SQLITE_SIDE_FILES = ("-wal", "-shm", "-journal")
INIT_PAIRS = ("auto", "first_last")


def import_pycolmap():
    """Import pycolmap (after zlib, see the module docstring) and check its version series."""
    import zlib  # noqa: F401  (must be loaded before pycolmap's extension)

    try:
        import pycolmap
    except ImportError as exc:
        raise PluginError(f"colmap: pycolmap is not installed ({exc}); install pycolmap {PYCOLMAP_SERIES}x "
                          "(pinned in constraints.txt)") from exc
    check_pycolmap_version(pycolmap.__version__)
    return pycolmap


def check_pycolmap_version(version: str | None = None) -> str:
    """Raise PluginError unless the installed (or given) pycolmap version is in PYCOLMAP_SERIES."""
    if version is None:
        import importlib.metadata as md

        try:
            version = md.version("pycolmap")
        except md.PackageNotFoundError as exc:
            raise PluginError(f"colmap: pycolmap is not installed; install pycolmap {PYCOLMAP_SERIES}x "
                              "(pinned in constraints.txt)") from exc
    if not str(version).startswith(PYCOLMAP_SERIES):
        raise PluginError(f"colmap: needs pycolmap {PYCOLMAP_SERIES}x (its options API changes between releases), "
                          f"found {version}; install the version pinned in constraints.txt")
    return str(version)


@contextlib.contextmanager
def captured_output(log_path: Path) -> Iterator[None]:
    """Redirect file descriptors 1 and 2 (C++ glog writes there) into ``log_path`` (appended)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    log_path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for f in (*saved, fd):
            os.close(f)


def remove_stale_database(db: Path) -> None:
    """Remove ``db`` and its SQLite side files (:data:`SQLITE_SIDE_FILES`) where they exist."""
    for path in (db, *(db.with_name(db.name + suffix) for suffix in SQLITE_SIDE_FILES)):
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


@dataclass(frozen=True)
class ColmapConfig:
    matching: str = "auto"
    exhaustive_max_frames: int = DEFAULT_EXHAUSTIVE_MAX_FRAMES
    sequential_overlap: int = DEFAULT_SEQUENTIAL_OVERLAP
    max_num_features: int = DEFAULT_MAX_NUM_FEATURES
    max_image_size: int | None = DEFAULT_MAX_IMAGE_SIZE
    init_min_tri_angle_deg: float = DEFAULT_INIT_MIN_TRI_ANGLE_DEG
    init_max_forward_motion: float = DEFAULT_INIT_MAX_FORWARD_MOTION
    init_min_num_inliers: int = DEFAULT_INIT_MIN_NUM_INLIERS
    min_model_size: int = DEFAULT_MIN_MODEL_SIZE
    multiple_models: bool = True
    #: COLMAP ignores tracks seen by two images only; a two-frame sequence then has no points
    #: and its initial pair is always "bad". None = keep them only for sequences of 2 frames.
    keep_two_view_tracks: bool | None = None
    max_h_inlier_ratio: float = DEFAULT_MAX_H_INLIER_RATIO
    detect_watermark: bool = True
    #: "first_last" starts from the first and last frame (the widest baseline of a short
    #: sequence; falls back to "auto" when that pair cannot initialise); "auto" lets COLMAP
    #: choose. Measured: equal or better on the box room and real KITTI, and it fixed 2 of the 3
    #: built-in street drives where COLMAP's own choice (a consecutive pair classified
    #: planar/panoramic) gave a sideways camera (80 deg direction error).
    init_pair: str = "first_last"
    #: Where the metric scale comes from (a ScaleSource or its value; held as the member).
    scale: ScaleSource = ScaleSource.NONE
    mask_threshold: float = DEFAULT_MASK_THRESHOLD
    num_threads: int = DEFAULT_NUM_THREADS
    log_level: int = DEFAULT_LOG_LEVEL

    def __post_init__(self) -> None:
        if self.matching not in MATCHING_MODES:
            raise ValueError(f"colmap: matching must be one of {MATCHING_MODES}, got {self.matching!r}")
        scale = ScaleSource.coerce(self.scale, "colmap: scale")
        if scale is ScaleSource.DEPTH_PNP:
            raise ValueError("colmap: scale must be none, gt_norm or gt_sequence")
        object.__setattr__(self, "scale", scale)
        if self.init_pair not in INIT_PAIRS:
            raise ValueError(f"colmap: init_pair must be one of {INIT_PAIRS}, got {self.init_pair!r}")
        if not 0 < self.max_h_inlier_ratio <= 1:
            raise ValueError(f"colmap: max_h_inlier_ratio must be in (0, 1], got {self.max_h_inlier_ratio}")
        size = self.max_image_size
        if size is not None and (isinstance(size, bool) or not isinstance(size, int) or size < 1):
            raise ValueError(f"colmap: max_image_size must be a positive integer or None, got {size!r}")
        if self.min_model_size < 2:
            raise ValueError(f"colmap: min_model_size must be >= 2, got {self.min_model_size}")


#: COLMAP camera models for known intrinsics (see :func:`colmap_camera`).
PINHOLE_MODEL, OPENCV_MODEL, FULL_OPENCV_MODEL = "PINHOLE", "OPENCV", "FULL_OPENCV"
#: The parameters every model above starts with; the rest are distortion ("extra") parameters.
COLMAP_PINHOLE_PARAMS = ("fx", "fy", "cx", "cy")
#: FULL_OPENCV's rational denominator coefficients (k4, k5, k6), zero for OpenCV's 5-coefficient model.
FULL_OPENCV_RATIONAL_ZEROS = (0.0, 0.0, 0.0)
#: COLMAP calls a camera whose |extra parameter| exceeds ``max_extra_param`` (default 1) bogus and
#: discards reconstructions with it (freiburg1's k3 is 1.1633). Known, fixed coefficients are no
#: estimate gone astray, so the limit is raised to this factor times the largest of them.
KNOWN_EXTRA_PARAM_MARGIN = 2.0


def colmap_camera(intrinsics: Intrinsics) -> tuple[str, tuple[float, ...]]:
    """COLMAP camera model name and parameters (COLMAP's order, principal point at +0.5) for fixed
    known intrinsics: ``PINHOLE`` (fx, fy, cx, cy) without distortion, ``OPENCV`` (+ k1, k2, p1,
    p2) when k3 = 0, ``FULL_OPENCV`` (+ k1, k2, p1, p2, k3, k4 = k5 = k6 = 0) otherwise."""
    cx, cy = intrinsics.to_colmap_principal_point()
    base = (float(intrinsics.fx), float(intrinsics.fy), float(cx), float(cy))
    if not has_distortion(intrinsics.distortion):
        return PINHOLE_MODEL, base
    k1, k2, p1, p2, k3 = (float(c) for c in distortion_coefficients(intrinsics.distortion))
    if k3 == 0.0:
        return OPENCV_MODEL, (*base, k1, k2, p1, p2)
    return FULL_OPENCV_MODEL, (*base, k1, k2, p1, p2, k3, *FULL_OPENCV_RATIONAL_ZEROS)


def matching_options(pycolmap, cfg: ColmapConfig):
    """pycolmap's FeatureMatchingOptions of ``cfg`` (CPU)."""
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = cfg.num_threads
    matching.use_gpu = False
    return matching


def verification_options(pycolmap, cfg: ColmapConfig, seed: int):
    """pycolmap's TwoViewGeometryOptions of ``cfg``, RANSAC seeded with ``seed``."""
    verification = pycolmap.TwoViewGeometryOptions()
    verification.max_H_inlier_ratio = cfg.max_h_inlier_ratio
    verification.detect_watermark = cfg.detect_watermark
    verification.ransac.random_seed = int(seed)
    return verification


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "sequence"


@dataclass
class Reconstruction:
    """What we keep from a COLMAP model: 4x4 cam_from_world per frame index, observations per frame."""

    cam_from_world: dict[int, np.ndarray]
    observations: dict[int, tuple[np.ndarray, np.ndarray]]   # index -> (Nx2 pixels, ours; N depths)
    model_sizes: list[int]


class Colmap(Method):
    """COLMAP (pycolmap) incremental SfM per sequence; see the module docstring."""

    name = "colmap"
    capabilities = frozenset({Capability.POSE, Capability.DEPTH})
    supervision = frozenset({Supervision.NONE})

    def __init__(self, **config: Any):
        self.cfg = ColmapConfig(**config)
        self.pycolmap_version = check_pycolmap_version()
        scale = self.cfg.scale
        self.pose_scale = scale.pose_scale(as_estimated=Scale.RECONSTRUCTION_UNITS)
        # depth takes the sequence factor under either ground-truth source
        self.depth_scale = Scale.UP_TO_SCALE if scale is ScaleSource.NONE else Scale.GT_SEQUENCE

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "pycolmap": self.pycolmap_version, **asdict(self.cfg)}

    # ------------------------------------------------------------------ pipeline

    def _write_inputs(self, sequence: Sequence, work: Path, masks: list) -> tuple[list[str], list[str], list]:
        """Write frames (and static-pixel masks) as PNG; returns (image file names, frame names, world_from_cam)."""
        from sfmbench.io.images import write_rgb

        img_dir, mask_dir = work / "images", work / "masks"
        for d in (img_dir, mask_dir):
            shutil.rmtree(d, ignore_errors=True)
            d.mkdir(parents=True)
        intr = sequence.intrinsics
        names, frame_names, poses = [], [], []
        for i, frame in enumerate(sequence.frames):
            img = frame.image
            if img.dtype != np.uint8:
                img = np.clip(np.asarray(img, np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)
            shape = img.shape[:2]
            if shape != (intr.height, intr.width):
                raise InputError(f"colmap: sequence {sequence.name!r} frame {frame.name!r} is {shape[1]}x{shape[0]} "
                                 f"but its intrinsics are for {intr.width}x{intr.height}")
            name = f"{i:06d}.png"
            write_rgb(img_dir / name, img)
            allowed = static_pixels(masks[i], shape, self.cfg.mask_threshold)
            write_rgb(mask_dir / f"{name}.png", np.full(shape, 255, np.uint8) if allowed is None else allowed)
            names.append(name)
            frame_names.append(frame.name)
            poses.append(frame.world_from_cam)
        return names, frame_names, poses

    def _options(self, pycolmap, seed: int, n_frames: int, init_pair: str, extra_params: tuple[float, ...] = ()):
        cfg = self.cfg
        opts = pycolmap.IncrementalPipelineOptions()
        if extra_params:   # the known distortion coefficients (see KNOWN_EXTRA_PARAM_MARGIN)
            limit = max(opts.max_extra_param, KNOWN_EXTRA_PARAM_MARGIN * max(abs(p) for p in extra_params))
            opts.max_extra_param = limit
            opts.mapper.max_extra_param = limit
        if init_pair == "first_last" and n_frames >= 2:
            opts.init_image_id1 = 1            # database ids follow the import order (1-based)
            opts.init_image_id2 = int(n_frames)
            # COLMAP retries a provided pair init_num_trials (200) times per relaxation level,
            # identically: 800 attempts and 15 s on a two-frame box room. One is enough.
            opts.init_num_trials = 1
        keep = cfg.keep_two_view_tracks if cfg.keep_two_view_tracks is not None else n_frames <= 2
        opts.triangulation.ignore_two_view_tracks = not keep
        opts.random_seed = int(seed)
        opts.mapper.random_seed = int(seed)
        opts.triangulation.random_seed = int(seed)
        opts.num_threads = cfg.num_threads
        opts.mapper.num_threads = cfg.num_threads
        opts.min_model_size = cfg.min_model_size
        opts.multiple_models = cfg.multiple_models
        opts.extract_colors = False
        opts.ba_refine_focal_length = False
        opts.ba_refine_principal_point = False
        opts.ba_refine_extra_params = False
        opts.mapper.abs_pose_refine_focal_length = False
        opts.mapper.abs_pose_refine_extra_params = False
        opts.mapper.init_min_tri_angle = cfg.init_min_tri_angle_deg
        opts.mapper.init_max_forward_motion = cfg.init_max_forward_motion
        opts.mapper.init_min_num_inliers = cfg.init_min_num_inliers
        return opts

    def reconstruct(self, sequence: Sequence, work: Path, seed: int, masks: list) -> tuple[Reconstruction | None, dict]:
        """Run COLMAP on the sequence in ``work``.

        Returns (reconstruction or None when mapping fails, info). ``info`` holds the reason of a
        failure, the matching mode, the log path, ``frame_names`` and ``world_from_cam`` (ground
        truth, for the scale protocols; popped before it reaches a Prediction).
        """
        pycolmap = import_pycolmap()
        cfg = self.cfg
        names, frame_names, gt_poses = self._write_inputs(sequence, work, masks)
        db = work / "database.db"
        remove_stale_database(db)
        shutil.rmtree(work / "sparse", ignore_errors=True)
        (work / "sparse").mkdir()
        log = work / "colmap.log"
        log.write_text("")
        model, params = colmap_camera(sequence.intrinsics)
        extra = params[len(COLMAP_PINHOLE_PARAMS):]
        reader = pycolmap.ImageReaderOptions()
        reader.camera_model = model
        reader.camera_params = ",".join(repr(p) for p in params)
        reader.mask_path = str(work / "masks")
        extraction = pycolmap.FeatureExtractionOptions()
        extraction.num_threads = cfg.num_threads
        extraction.use_gpu = False
        extraction.sift.max_num_features = cfg.max_num_features
        if cfg.max_image_size is not None:
            extraction.max_image_size = cfg.max_image_size
        matching, verification = matching_options(pycolmap, cfg), verification_options(pycolmap, cfg, seed)
        mode = cfg.matching
        if mode == "auto":
            mode = "exhaustive" if len(names) <= cfg.exhaustive_max_frames else "sequential"
        info: dict[str, Any] = {"matching": mode, "log": str(log), "frame_names": frame_names, "world_from_cam": gt_poses}
        old_level = pycolmap.logging.minloglevel
        try:
            pycolmap.logging.minloglevel = cfg.log_level
            pycolmap.set_random_seed(int(seed))
            with captured_output(log):
                pycolmap.extract_features(db, work / "images", image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                                          reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)
                if mode == "exhaustive":   # in a child process, which an interrupt ends (see colmap_match)
                    match_exhaustive_in_child(db, cfg, seed)
                else:
                    pairing = pycolmap.SequentialPairingOptions()
                    pairing.overlap = cfg.sequential_overlap
                    pairing.num_threads = cfg.num_threads
                    pycolmap.match_sequential(db, matching_options=matching, pairing_options=pairing,
                                              verification_options=verification, device=pycolmap.Device.cpu)
                init = cfg.init_pair
                models = pycolmap.incremental_mapping(db, work / "images", work / "sparse",
                                                      options=self._options(pycolmap, seed, len(names), init, extra))
                if not models and init != "auto":   # the chosen pair was unusable: let COLMAP choose
                    init = "auto"
                    shutil.rmtree(work / "sparse")
                    (work / "sparse").mkdir()
                    models = pycolmap.incremental_mapping(db, work / "images", work / "sparse",
                                                          options=self._options(pycolmap, seed, len(names), init, extra))
                info["init_pair"] = init
        except Exception as exc:  # pycolmap raises RuntimeError/ValueError from C++ checks
            return None, {**info, "reason": f"pycolmap failed: {type(exc).__name__}: {exc}"}
        finally:
            pycolmap.logging.minloglevel = old_level
        if not models:
            return None, {**info, "reason": "incremental mapping produced no model (no initial pair found)"}
        sizes = sorted((m.num_reg_images() for m in models.values()), reverse=True)
        best = max(models.values(), key=lambda m: m.num_reg_images())
        index = {name: i for i, name in enumerate(names)}
        poses, obs = {}, {}
        for image in best.images.values():
            if not image.has_pose:
                continue
            i = index[image.name]
            cfw = np.vstack([image.cam_from_world().matrix(), [0.0, 0.0, 0.0, 1.0]])
            poses[i] = cfw
            xy, z = [], []
            for p2d in image.points2D:
                if p2d.has_point3D():
                    X = best.points3D[p2d.point3D_id].xyz
                    xy.append(np.asarray(p2d.xy, np.float64) - 0.5)   # COLMAP pixel centres at +0.5
                    z.append(float(cfw[2, :3] @ X + cfw[2, 3]))
            obs[i] = (np.array(xy).reshape(-1, 2), np.array(z))
        return Reconstruction(poses, obs, sizes), info

    # ------------------------------------------------------------------ Method API

    def predict(self, sequence: Sequence, ctx: FitContext, motion_masks: SequenceABC | None = None) -> list[Prediction]:
        if motion_masks is None:
            motion_masks = ctx.options.get("motion_masks") if ctx.options else None
        n = len(sequence.frames)
        masks = per_frame_masks(motion_masks, n)
        with contextlib.ExitStack() as stack:
            if ctx.work_dir:
                work = Path(ctx.work_dir) / "colmap" / _safe_name(sequence.name)
                work.mkdir(parents=True, exist_ok=True)
            else:
                work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="sfmbench_colmap_")))
            rec, info = self.reconstruct(sequence, work, ctx.seed, masks)
            return self._predictions(sequence, rec, info)

    def _predictions(self, sequence: Sequence, rec: Reconstruction | None, info: dict) -> list[Prediction]:
        n = len(sequence.frames)
        info = dict(info)
        names = info.pop("frame_names", None) or [str(i) for i in range(n)]
        frames_gt = info.pop("world_from_cam", None) or [None] * n
        h, w = sequence.intrinsics.height, sequence.intrinsics.width
        scale = self.cfg.scale
        base = {"scale_protocol": scale.value, "n_frames": n, **info}
        if rec is None:
            return [Prediction(depth=np.zeros((h, w), np.float32),
                               info={**base, "failed": True, "missing": i < n - 1, "n_registered": 0}) for i in range(n)]
        unregistered = [names[i] for i in range(n) if i not in rec.cam_from_world]
        base.update(failed=False, n_registered=len(rec.cam_from_world), unregistered=unregistered,
                    n_models=len(rec.model_sizes), model_sizes=rec.model_sizes)
        rel: list[np.ndarray | None] = []
        for i in range(n - 1):
            c0, c1 = rec.cam_from_world.get(i), rec.cam_from_world.get(i + 1)
            rel.append(None if c0 is None or c1 is None else c1 @ se3_inverse(c0))
        depth_factor = 1.0
        if scale is not ScaleSource.NONE:
            gts = [gt_cam1_from_cam0(frames_gt[i], frames_gt[i + 1]) for i in range(n - 1)]
            pred_norms = [np.nan if r is None or g is None else np.linalg.norm(r[:3, 3]) for r, g in zip(rel, gts)]
            gt_norms = [np.nan if r is None or g is None else np.linalg.norm(g[:3, 3]) for r, g in zip(rel, gts)]
            factor = sequence_scale(pred_norms, gt_norms)
            base["scale_factor"] = factor
            if factor is None:
                base["scale_failed"] = True
                rel = [None] * (n - 1)
            else:
                depth_factor = factor
                for i, (r, g) in enumerate(zip(rel, gts)):
                    if r is None:
                        continue
                    if g is None:
                        rel[i] = None
                    elif scale is ScaleSource.GT_SEQUENCE:
                        rel[i] = with_translation_scale(r, factor)
                    else:
                        norm = np.linalg.norm(r[:3, 3])
                        rel[i] = with_translation_scale(r, np.linalg.norm(g[:3, 3]) / norm) if norm > 0 else None
        out = []
        for i in range(n):
            xy, z = rec.observations.get(i, (np.zeros((0, 2)), np.zeros(0)))
            depth = sparse_depth_map(xy, z * depth_factor, h, w)
            info_i = {**base, "registered": i in rec.cam_from_world}
            pose = rel[i] if i < n - 1 else None
            if i < n - 1 and pose is None:
                info_i["missing"] = True
            out.append(Prediction(depth=depth, cam1_from_cam0=pose, info=info_i))
        return out
