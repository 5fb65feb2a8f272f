"""KITTI stereo/flow 2012 and stereo/flow/scene flow 2015 in the official layouts.

One :class:`~sfmbench.types.Sequence` per image id ``"000042"`` with two frames, ``_10`` (t)
and ``_11`` (t+1), and their right partners. Intrinsics from ``P2`` (2012 ``calib/*.txt``,
whose ``P2``/``P3`` rows are the colour pair ``colored_0``/``colored_1``) or ``P_rect_02``
(2015 ``calib_cam_to_cam/*.txt``); baseline from the right camera's projection
(:func:`~sfmbench.data.kitti_calib.stereo_baseline`).

Frame ``_10`` carries ``depth = fx * B / (disp / 256)`` (0 = invalid) from ``disp_occ``
(2012) / ``disp_occ_0`` (2015) (option ``disparity="occ"|"noc"``), ``flow`` from
``flow_occ`` (``flow="occ"|"noc"``, NaN = invalid) and, for 2015, ``instance_mask`` from
``obj_map`` (0 background, k > 0 object k). Frame ``_11`` has no ground truth (2015's
``disp_occ_1`` is frame t+1's disparity seen at frame t's pixels, not a depth map of _11).
The raw disparity is in ``Frame.meta["disparity"]``; with ``flow="occ"``, the non-occluded
subset of the flow's ground truth (``flow_noc``'s valid pixels, HxW bool) is in
``Frame.meta["flow_noc_valid"]`` where the file exists.

``split`` picks the subset folder: ``"training"`` (default; our test data, KITTI's name) or
``"testing"`` (no ground truth). An image id without its ``_11`` frames (a copy of the ``_10``
images only) loads as a one-frame sequence; methods that need a pair give no estimate there.

Calibration (option ``calibration``):

* ``"files"`` (default): the per-image files of the benchmark's calibration download
  (:attr:`StereoFormat.calib_download`, unpacked beside ``image_2`` / ``colored_0``). The data
  archive ships without them; a missing folder is an error that names the download.
* ``"monodepth"``: monodepth's image-width-to-focal table and its 0.54 m baseline
  (:func:`~sfmbench.data.kitti_calib.monodepth_rig`), opt-in.
* a path to one calibration file for every image (a ``calib_cam_to_cam.txt`` of the drives'
  date, or a ``P0..P3`` file: :func:`~sfmbench.data.kitti_calib.read_rig_file`).

Each sequence says which in ``meta["calibration"]`` and ``meta["notes"]`` (the tables print it).
"""
from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DatasetError
from ..types import Frame, Intrinsics, LazyFrames, Sequence
from . import layouts
from .kitti_calib import StereoRig, monodepth_rig, read_cam_to_cam, read_projection_calib, read_rig_file, stereo_baseline
from .kitti_flow import disparity_to_depth, read_disparity_png, read_flow_png
from .preflight import Role

IMAGE_RE = re.compile(r"^(\d{6})_(10|11)\.png$")
FRAME_SUFFIXES = ("10", "11")
DEFAULT_SUBSET = "training"
#: ``Frame.meta`` key of a frame's raw ground-truth disparity (HxW float32 pixels, 0 = none).
DISPARITY_META_KEY = "disparity"
#: ``Frame.meta`` key of the non-occluded pixels of the flow ground truth (HxW bool, ``flow_noc``).
FLOW_NOC_META_KEY = "flow_noc_valid"
CALIBRATION_FILES = "files"
CALIBRATION_MONODEPTH = "monodepth"


@dataclass(frozen=True)
class StereoFormat:
    """Folder names of one KITTI stereo benchmark version."""

    NAME: str
    EXPECTED_LAYOUT: str
    left: str
    right: str
    disp: dict[str, str]     # option value -> folder
    flow: dict[str, str]
    obj_map: str | None
    calib: str               # folder of per-image calibration files
    calib_kind: str          # "P" (P0..P3) or "cam_to_cam"
    calib_download: str      # the benchmark's calibration archive, which unpacks to <subset>/<calib>/

    # --- layout -----------------------------------------------------------------------
    def subset_dir(self, root: Path, subset: str) -> Path:
        root = Path(root)
        if (root / self.left).is_dir() and not (root / subset).is_dir():
            return root  # ROOT is the subset folder itself
        return root / subset

    def image_ids(self, base: Path) -> list[str]:
        ids = set()
        folder = base / self.left
        if folder.is_dir():
            for p in folder.iterdir():
                m = IMAGE_RE.match(p.name)
                if m and m.group(2) == FRAME_SUFFIXES[0]:
                    ids.add(m.group(1))
        return sorted(ids)

    def check(self, root: str | Path, subset: str = DEFAULT_SUBSET, disparity: str = "occ",
              calibration: str | Path = CALIBRATION_FILES) -> list[str]:
        """Problems with the layout (empty list = OK). The training subset must carry the
        ground-truth disparity of every image (option ``disparity``): without it the frames
        would load with no depth and score nothing, unseen. The per-image calibration files are
        needed only with ``calibration="files"``."""
        root = Path(root)
        problems = layouts.root_problems(root)
        if problems:
            return problems
        base = self.subset_dir(root, subset)
        if not base.is_dir():
            return [f"{base} missing"]
        for folder in (self.left, self.right):
            if not (base / folder).is_dir():
                problems.append(f"{base / folder} missing")
        use_files = str(calibration) == CALIBRATION_FILES
        if use_files and not (base / self.calib).is_dir():
            problems.append(self.missing_calibration(base))
        elif not use_files and str(calibration) != CALIBRATION_MONODEPTH and not Path(calibration).is_file():
            problems.append(f"calibration file {calibration} not found (option calibration: "
                            f"'{CALIBRATION_FILES}', '{CALIBRATION_MONODEPTH}' or a calibration file)")
        if problems:
            return problems
        ids = self.image_ids(base)
        if not ids:
            return [f"{base / self.left}: no <6 digits>_10.png frames"]
        for image_id in ids:
            for folder in (self.left, self.right):
                path = base / folder / f"{image_id}_10.png"
                if not path.is_file():
                    problems.append(f"{path} missing")
            pair = [base / folder / f"{image_id}_11.png" for folder in (self.left, self.right)]
            present = [p for p in pair if p.is_file()]
            if len(present) == 1:  # t+1 is optional, but as a stereo pair
                missing = next(p for p in pair if p not in present)
                problems.append(f"{missing} missing (its stereo partner {present[0]} exists)")
            if use_files and not self.calib_path(base, image_id).is_file():
                problems.append(f"{self.calib_path(base, image_id)} missing")
            if subset == DEFAULT_SUBSET and disparity in self.disp:
                disp = base / self.disp[disparity] / f"{image_id}_10.png"
                if not disp.is_file():
                    problems.append(f"{disp} missing (the ground-truth disparity of {image_id}_10)")
            if len(problems) > 20:
                problems.append("... (more problems not listed)")
                break
        return problems

    def missing_calibration(self, base: Path) -> str:
        """The problem text for a subset folder without its calibration folder."""
        return (f"{base / self.calib} missing: the benchmark's data archive ships without calibration; download "
                f"{self.calib_download} from the KITTI benchmark page and unpack it into {base.parent} (it holds "
                f"{base.name}/{self.calib}/), or load with the option calibration='{CALIBRATION_MONODEPTH}' "
                f"(monodepth's width-to-focal table, 0.54 m baseline) or calibration=<one calibration file> "
                f"(sfmbench run: --data-option {self.NAME}.calibration=...)")

    def has_next(self, base: Path, image_id: str) -> bool:
        """Whether image ``image_id`` has its t+1 frame (``_11``) in the left folder."""
        return (base / self.left / f"{image_id}_11.png").is_file()

    def calib_path(self, base: Path, image_id: str) -> Path:
        return base / self.calib / f"{image_id}.txt"

    def read_projections(self, path: Path, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """(P_left, P_right) 3x4 of the colour pair from a calibration file, for images of that
        size (2015's ``S_rect_02`` allows scaling; 2012's P rows carry no size)."""
        if self.calib_kind == "P":
            cal = read_projection_calib(path)
            return cal.P[2], cal.P[3]
        return read_cam_to_cam(path, need_rect=False).projections_for(width, height)

    # --- loading ----------------------------------------------------------------------
    def rig(self, base: Path, image_id: str, width: int, height: int, calibration: str | Path) -> StereoRig:
        """The left projection and baseline of image ``image_id`` under the ``calibration`` option."""
        if str(calibration) == CALIBRATION_MONODEPTH:
            return monodepth_rig(width, height, where=str(base / self.left / f"{image_id}_10.png"))
        if str(calibration) != CALIBRATION_FILES:
            return read_rig_file(calibration, width, height)
        path = self.calib_path(base, image_id)
        P_left, P_right = self.read_projections(path, width, height)
        return StereoRig(P_left, stereo_baseline(P_left, P_right), "the benchmark's calibration files")

    def load(self, root: str | Path, split: str | None = None, *, disparity: str = "occ",
             flow: str = "occ", calibration: str | Path = CALIBRATION_FILES) -> list[Sequence]:
        root = Path(root)
        subset = DEFAULT_SUBSET if split is None else str(split)
        if disparity not in self.disp:
            raise DatasetError(f"{self.NAME}: disparity must be one of {', '.join(self.disp)}, got {disparity!r}")
        if flow not in self.flow:
            raise DatasetError(f"{self.NAME}: flow must be one of {', '.join(self.flow)}, got {flow!r}")
        layouts.raise_if_problems(self.NAME, root, self.check(root, subset, disparity, calibration), self.EXPECTED_LAYOUT)
        base = self.subset_dir(root, subset)
        return [self._load_pair(base, image_id, disparity, flow, calibration) for image_id in self.image_ids(base)]

    def _load_pair(self, base: Path, image_id: str, disparity: str, flow: str, calibration: str | Path) -> Sequence:
        first = base / self.left / f"{image_id}_10.png"
        width, height = layouts.image_size(first)
        rig = self.rig(base, image_id, width, height, calibration)
        baseline = rig.baseline_m
        if not baseline > 0:
            raise DatasetError(f"{image_id}: stereo baseline {baseline} m from {rig.source} is not positive "
                               "(expected the right camera at +x of the left one)")
        K = Intrinsics.from_matrix(rig.P_left, width, height)
        disp_path = base / self.disp[disparity] / f"{image_id}_10.png"
        flow_path = base / self.flow[flow] / f"{image_id}_10.png"
        noc_path = base / self.flow["noc"] / f"{image_id}_10.png" if flow == "occ" else None
        obj_path = base / self.obj_map / f"{image_id}_10.png" if self.obj_map else None
        suffixes = FRAME_SUFFIXES if self.has_next(base, image_id) else FRAME_SUFFIXES[:1]
        def left_loader(suffix: str) -> Callable[[], Frame]:
            def load() -> Frame:
                path = base / self.left / f"{image_id}_{suffix}.png"
                image = layouts.read_frame_image(path, width, height)
                extra: dict[str, Any] = {}
                meta: dict[str, Any] = {"image_id": image_id, "path": str(path)}
                if suffix == FRAME_SUFFIXES[0]:
                    shape = image.shape[:2]
                    if disp_path.is_file():
                        disp = _checked(disp_path, read_disparity_png(disp_path), shape)
                        extra["depth"] = disparity_to_depth(disp, K.fx, baseline)
                        meta[DISPARITY_META_KEY] = disp
                        meta["depth_path"] = str(disp_path)
                    if flow_path.is_file():
                        f, _valid = read_flow_png(flow_path)
                        extra["flow"] = _checked(flow_path, f, shape)
                        meta["flow_path"] = str(flow_path)
                        if noc_path is not None and noc_path.is_file():
                            meta[FLOW_NOC_META_KEY] = _checked(noc_path, read_flow_png(noc_path)[1], shape)
                    if obj_path is not None and obj_path.is_file():
                        extra["instance_mask"] = _checked(obj_path, read_label_png(obj_path), shape)
                return Frame(image=image, name=f"{image_id}_{suffix}", **extra, meta=meta)
            return load

        def right_loader(suffix: str) -> Callable[[], Frame]:
            def load() -> Frame:
                path = base / self.right / f"{image_id}_{suffix}.png"
                return Frame(image=layouts.read_frame_image(path, width, height), name=f"{image_id}_{suffix}",
                             meta={"image_id": image_id, "path": str(path)})
            return load

        names = [f"{image_id}_{s}" for s in suffixes]
        left_files = [{Role.IMAGE: base / self.left / f"{image_id}_{s}.png"} for s in suffixes]
        right_files = [{Role.IMAGE: base / self.right / f"{image_id}_{s}.png"} for s in suffixes]
        for role, path in ((Role.DISPARITY_PNG16, disp_path), (Role.FLOW_PNG16, flow_path), (Role.LABEL, obj_path)):
            if path is not None and path.is_file():
                left_files[0][role] = path
        notes = () if str(calibration) == CALIBRATION_FILES else (f"calibration: {rig.source}",)
        return Sequence(
            name=image_id, intrinsics=K, dataset=self.NAME, baseline_m=baseline,
            frames=LazyFrames([left_loader(s) for s in suffixes], names, left_files),
            right_frames=LazyFrames([right_loader(s) for s in suffixes], names, right_files),
            meta={"image_id": image_id, "source": str(base), "disparity": disparity, "flow": flow,
                  "calibration": rig.source, "notes": notes,
                  "frames_with_depth": (names[0],) if disp_path.is_file() else (),
                  "frames_with_flow": (names[0],) if flow_path.is_file() and len(names) > 1 else ()},
        )


def read_label_png(path: str | Path) -> np.ndarray:
    """Single-channel 8/16-bit label PNG (grey or palette indices) -> HxW int32 values as stored."""
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: label image not found")
    try:
        with Image.open(path) as img:
            img.load()
            arr = np.asarray(img)
    except Exception as exc:
        raise DatasetError(f"{path}: cannot decode image ({exc}); expected a complete single-channel PNG") from exc
    if arr.ndim != 2:
        raise DatasetError(f"{path}: expected a single-channel label PNG, got shape {arr.shape}")
    return arr.astype(np.int32)


def _checked(path: Path, arr: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    if tuple(arr.shape[:2]) != tuple(shape):
        raise DatasetError(f"{path}: size {arr.shape[1]}x{arr.shape[0]} differs from the image's {shape[1]}x{shape[0]}")
    return arr


STEREO_2012 = StereoFormat(
    NAME="kitti_stereo_2012", EXPECTED_LAYOUT=layouts.KITTI_STEREO_2012,
    left="colored_0", right="colored_1",
    disp={"occ": "disp_occ", "noc": "disp_noc"}, flow={"occ": "flow_occ", "noc": "flow_noc"},
    obj_map=None, calib="calib", calib_kind="P", calib_download="data_stereo_flow_calib.zip",
)

STEREO_2015 = StereoFormat(
    NAME="kitti_stereo_2015", EXPECTED_LAYOUT=layouts.KITTI_STEREO_2015,
    left="image_2", right="image_3",
    disp={"occ": "disp_occ_0", "noc": "disp_noc_0"}, flow={"occ": "flow_occ", "noc": "flow_noc"},
    obj_map="obj_map", calib="calib_cam_to_cam", calib_kind="cam_to_cam", calib_download="data_scene_flow_calib.zip",
)
