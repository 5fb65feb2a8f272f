"""KITTI raw drives in the official layout (see :data:`EXPECTED_LAYOUT`).

One :class:`~sfmbench.types.Sequence` per drive ``<date>_drive_<nnnn>_sync``: frames from
``image_02/data`` (left colour camera), ``right_frames`` from ``image_03/data``, intrinsics
from ``P_rect_02`` (image size from the first image; when it differs from ``S_rect_02`` the
projections are scaled to it, :func:`~sfmbench.data.kitti_calib.scale_projection`),
``baseline_m`` from ``P_rect_02`` and ``P_rect_03`` (devkit style,
:func:`~sfmbench.data.kitti_calib.stereo_baseline`).

Depth (``depth_source``):

* ``"velodyne"``: ``proj_depth/velodyne/image_02/<frame>.png`` (uint16 / 256) or ``.npz``
  (key ``velodyne_depth``, float32 metres) if that folder exists, else
  ``velodyne_points/data/<frame>.bin`` projected into camera 2 as camera z
  (:mod:`sfmbench.data.kitti_velodyne`);
* ``"groundtruth"``: ``proj_depth/groundtruth/image_02/<frame>.png`` (annotated, uint16 / 256);
* ``"auto"`` (default): velodyne if available, else groundtruth, else none;
* ``"none"``: no depth.
A frame whose depth file is absent (the annotated maps skip the first and last frames of a
drive) gets ``depth=None``. Timestamps come from ``image_02/timestamps.txt`` (line = frame
index) as POSIX seconds.

Poses (``poses="auto"``, the default, or ``"none"``; ``sfmbench run --data-option
kitti_raw.poses=none``): where ``oxts/data/<frame>.txt``,
``calib_imu_to_velo.txt`` and ``calib_velo_to_cam.txt`` exist, ``world_from_cam`` is the
devkit's GPS/IMU pose (``convertOxtsToPose``: Mercator projection with the scale of the
drive's first packet, ``R = Rz(yaw) Ry(pitch) Rx(roll)``) carried to camera 2 by
``cam2_from_imu = cam2_from_rect0 @ R_rect_00 @ cam0_from_velo @ velo_from_imu``; the
world frame is camera 2 at the drive's first oxts frame (x right, y down, z forward), so
frame 0 of a full drive has the identity pose. Otherwise ``world_from_cam`` is None, and so is
``Frame.timestamp`` without ``timestamps.txt`` (a partial download of images and calibration
only loads); ``meta["notes"]`` says what is missing, and the tables print it.

Split files select frames, one per line, in any of these forms:
``<date>/<drive_folder> <frame_index> [l|r]`` (Eigen / monodepth), ``<drive_folder>
<frame_index>``, or a pair list of image paths ``.../<drive_folder>/image_02/data/<frame>.png
...`` (PackNet's ``kitti_tiny.txt``). The side letter is kept in ``meta`` but frames always
come from camera 2. A split line naming a path outside the dataset (absolute, or with ``..``) is refused at its line.
``with_next=True`` adds the frame after each selected one where it exists,
``with_prev=True`` the frame before it (training pairs with a previous frame, SfM-Net's
``min_reprojection``); ``meta`` keeps the split's own frames in ``split_frame_indices``.
"""
from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DatasetError
from ..geometry.transforms import se3_inverse
from ..types import Frame, Intrinsics, LazyFrames, Sequence
from . import layouts
from .kitti_calib import camera_translation, read_cam_to_cam, read_velo_to_cam
from .kitti_flow import read_disparity_png
from .kitti_velodyne import project_velodyne, read_velodyne_bin
from .preflight import Role

NAME = "kitti_raw"
EXPECTED_LAYOUT = layouts.KITTI_RAW

DRIVE_RE = re.compile(r"^(\d{4}_\d{2}_\d{2})_drive_(\d{4})_sync$")
DATE_RE = re.compile(r"^\d{4}_\d{2}_\d{2}$")
CAM_TO_CAM = "calib_cam_to_cam.txt"
VELO_TO_CAM = "calib_velo_to_cam.txt"
NPZ_DEPTH_KEY = "velodyne_depth"
IMU_TO_VELO = "calib_imu_to_velo.txt"
DEPTH_SOURCES = ("auto", "velodyne", "groundtruth", "none")
POSE_SOURCES = ("auto", "none")
EARTH_RADIUS_M = 6378137.0   # the devkit's Mercator earth radius
OXTS_POSE_FIELDS = 6         # lat (deg), lon (deg), alt (m), roll, pitch, yaw (rad) lead each oxts line
SPLIT_FOLDER = "splits"
LEFT, RIGHT = "02", "03"


@dataclass(frozen=True)
class Drive:
    date: str
    drive: str          # "0023"
    folder: Path        # .../<date>/<date>_drive_<nnnn>_sync
    date_folder: Path

    @property
    def name(self) -> str:
        return self.folder.name


def find_drives(root: Path) -> list[Drive]:
    """Drives under ``root`` (the folder holding ``<date>/``), or under ``root`` itself when it is a date folder."""
    root = Path(root)
    date_folders = [root] if (root / CAM_TO_CAM).is_file() or DATE_RE.match(root.name) else []
    if not date_folders and root.is_dir():
        date_folders = sorted(p for p in root.iterdir() if p.is_dir() and DATE_RE.match(p.name))
    drives = []
    for date_folder in date_folders:
        for sub in sorted(date_folder.iterdir()):
            m = DRIVE_RE.match(sub.name)
            if sub.is_dir() and m:
                drives.append(Drive(m.group(1), m.group(2), sub, date_folder))
    return drives


def frame_files(folder: Path, suffix: str = ".png") -> dict[int, Path]:
    """Frame index -> file for ``<10 digits><suffix>`` files in ``folder``."""
    out = {}
    if folder.is_dir():
        for p in folder.iterdir():
            if p.suffix.lower() == suffix and p.stem.isdigit():
                out[int(p.stem)] = p
    return dict(sorted(out.items()))


def check(root: str | Path) -> list[str]:
    """Problems with the layout under ``root`` (empty list = OK)."""
    root = Path(root)
    problems = layouts.root_problems(root)
    if problems:
        return problems
    drives = find_drives(root)
    if not drives:
        return [f"no '<date>/<date>_drive_<nnnn>_sync' folders under {root}"]
    for d in drives:
        cal = d.date_folder / CAM_TO_CAM
        if not cal.is_file():
            problems.append(f"{cal} missing")
        else:
            try:
                read_cam_to_cam(cal, need_rect=False)
            except DatasetError as exc:
                problems.append(str(exc))
        left = d.folder / f"image_{LEFT}" / "data"
        frames = frame_files(left)
        if not frames:
            problems.append(f"{left}: no <10 digits>.png frames")
            continue
        stamps = d.folder / f"image_{LEFT}" / "timestamps.txt"
        try:
            times = read_timestamps(stamps)  # the loader's own reading: one line per frame index
        except DatasetError as exc:
            problems.append(str(exc))
            times = None
        if times is not None and max(frames) >= len(times):
            problems.append(f"{stamps}: {len(times)} timestamps, but frame {max(frames):010d}.png needs line "
                            f"{max(frames) + 1} (one line per frame index)")
        right = d.folder / f"image_{RIGHT}" / "data"
        if right.is_dir():
            missing = sorted(set(frames) - set(frame_files(right)))
            if missing:
                problems.append(f"{right}: {len(missing)} frames of image_{LEFT} missing (first {missing[0]:010d}.png)")
        if (d.folder / "velodyne_points" / "data").is_dir() and not (d.date_folder / VELO_TO_CAM).is_file():
            problems.append(f"{d.date_folder / VELO_TO_CAM} missing (needed for velodyne_points)")
    return problems


def parse_split_file(path: Path) -> list[tuple[str, int, str | None, int]]:
    """Split file -> [(drive_folder_name, frame_index, side or None, line_number)]."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: split file not found")
    out = []
    for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        first = tokens[0]
        for token in tokens[:1] + [t for t in tokens[1:] if t.lower().endswith((".png", ".jpg"))]:
            outside = layouts.outside_problem(path, no, token, "the dataset",
                                              "a path relative to the dataset root, like <date>/<drive_folder>")
            if outside:
                raise DatasetError(outside)
        if first.lower().endswith((".png", ".jpg")):
            parts = Path(first).parts
            if len(parts) < 4 or not parts[-1].split(".")[0].isdigit():
                raise DatasetError(f"{path}:{no}: expected '.../<drive>/image_02/data/<frame>.png', got {first!r}")
            out.append((parts[-4], int(Path(first).stem), None, no))
            continue
        if len(tokens) < 2 or not tokens[1].lstrip("-").isdigit():
            raise DatasetError(f"{path}:{no}: expected '<date>/<drive_folder> <frame_index> [l|r]', got {line.strip()!r}")
        side = tokens[2] if len(tokens) > 2 else None
        if side is not None and side not in ("l", "r"):
            raise DatasetError(f"{path}:{no}: side must be 'l' or 'r', got {side!r}")
        out.append((Path(first).name, int(tokens[1]), side, no))
    if not out:
        raise DatasetError(f"{path}: split file lists no frames")
    return out


def resolve_split(root: Path, split: str | Path) -> Path:
    """A split file path, or a split name -> ``root/splits/<name>.txt``."""
    path = Path(split)
    if path.is_file():
        return path
    candidate = root / SPLIT_FOLDER / f"{split}.txt"
    if candidate.is_file():
        return candidate
    raise DatasetError(f"split {split!r}: neither a file nor {candidate}")


def parse_timestamp(text: str) -> float:
    """``2011-09-26 13:17:59.287203584`` -> POSIX seconds (float64)."""
    parts = text.split()
    if len(parts) != 2:
        raise ValueError(text)
    ns = np.datetime64(f"{parts[0]}T{parts[1]}", "ns").astype(np.int64)
    return float(ns) / 1e9


def read_timestamps(path: Path) -> list[float] | None:
    """``timestamps.txt`` -> one float per line (frame index = line index), or None if absent."""
    if not path.is_file():
        return None
    out = []
    for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            out.append(parse_timestamp(line.strip()))
        except ValueError as exc:
            raise DatasetError(f"{path}:{no}: expected 'YYYY-MM-DD HH:MM:SS.fffffffff', got {line.strip()!r}") from exc
    return out


def read_npz_depth(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """``proj_depth`` npz (key ``velodyne_depth``, metres) -> HxW float32, checked against the image shape."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if NPZ_DEPTH_KEY not in data.files:
                raise DatasetError(f"{path}: no array {NPZ_DEPTH_KEY!r} (found {', '.join(data.files) or 'none'})")
            depth = np.asarray(data[NPZ_DEPTH_KEY], dtype=np.float32)
    except DatasetError:
        raise
    except Exception as exc:  # zipfile / ValueError on damaged files
        raise DatasetError(f"{path}: cannot read npz ({exc})") from exc
    return _check_depth_shape(path, depth, shape)


def _check_depth_shape(path: Path, depth: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    if depth.shape != tuple(shape):
        raise DatasetError(f"{path}: depth map is {depth.shape}, expected the image's {tuple(shape)}")
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    return depth


class _DriveDepth:
    """Resolves and reads depth for one drive and camera ("02" or "03")."""

    def __init__(self, drive: Drive, cam: str, source: str, calib_getter: Callable[[], Any], strict: bool = True):
        self.drive, self.cam, self.calib = drive, cam, calib_getter
        proj_velo = drive.folder / "proj_depth" / "velodyne" / f"image_{cam}"
        proj_gt = drive.folder / "proj_depth" / "groundtruth" / f"image_{cam}"
        bins = drive.folder / "velodyne_points" / "data"
        self.kind, self.folder = "none", None
        choices = {
            "velodyne": [("proj_velodyne", proj_velo), ("velodyne_points", bins)],
            "groundtruth": [("proj_groundtruth", proj_gt)],
            "none": [],
        }
        choices["auto"] = choices["velodyne"] + choices["groundtruth"]
        for kind, folder in choices[source]:
            if folder.is_dir():
                self.kind, self.folder = kind, folder
                break
        if strict and source in ("velodyne", "groundtruth") and self.kind == "none":
            want = " or ".join(str(f) for _, f in choices[source])
            raise DatasetError(f"depth_source={source!r}: no {want}")

    def has(self, index: int) -> bool:
        """Whether frame ``index`` has a depth file (no file is read)."""
        if self.folder is None:
            return False
        stem = f"{index:010d}"
        suffixes = (".bin",) if self.kind == "velodyne_points" else (".png", ".npz")
        return any((self.folder / f"{stem}{s}").is_file() for s in suffixes)

    def file(self, index: int) -> tuple[Role, Path] | None:
        """(role, path) of frame ``index``'s depth file where it has one (no file is read)."""
        if self.folder is None:
            return None
        stem = f"{index:010d}"
        if self.kind == "velodyne_points":
            path = self.folder / f"{stem}.bin"
            return (Role.VELODYNE_BIN, path) if path.is_file() else None
        png, npz = self.folder / f"{stem}.png", self.folder / f"{stem}.npz"
        if png.is_file():
            return Role.DEPTH_PNG16, png
        return (Role.DEPTH_NPZ, npz) if npz.is_file() else None

    def __call__(self, index: int, shape: tuple[int, int]) -> np.ndarray | None:
        if self.folder is None:
            return None
        stem = f"{index:010d}"
        if self.kind == "velodyne_points":
            path = self.folder / f"{stem}.bin"
            if not path.is_file():
                return None
            cal = self.calib()
            P2, P3 = cal["cam"].projections_for(shape[1], shape[0])
            P = P2 if self.cam == LEFT else P3
            return project_velodyne(read_velodyne_bin(path), P, cal["cam"].R_rect_00, cal["velo"], shape[1], shape[0])
        png, npz = self.folder / f"{stem}.png", self.folder / f"{stem}.npz"
        if png.is_file():
            return _check_depth_shape(png, read_disparity_png(png), shape)
        if npz.is_file():
            return read_npz_depth(npz, shape)
        return None


def read_oxts_pose_fields(path: Path) -> np.ndarray:
    """First six fields of an oxts packet: lat, lon (degrees), alt (m), roll, pitch, yaw (rad)."""
    try:
        vals = [float(v) for v in path.read_text(encoding="utf-8").split()]
    except ValueError:
        raise DatasetError(f"{path}: expected the 30 numbers of an oxts packet") from None
    if len(vals) < OXTS_POSE_FIELDS or not np.all(np.isfinite(vals[:OXTS_POSE_FIELDS])):
        raise DatasetError(f"{path}: expected at least {OXTS_POSE_FIELDS} finite numbers "
                           f"(lat lon alt roll pitch yaw ...), got {len(vals)}")
    return np.asarray(vals[:OXTS_POSE_FIELDS], dtype=np.float64)


def oxts_to_world_from_imu(fields: np.ndarray, scale: float) -> np.ndarray:
    """KITTI devkit ``convertOxtsToPose`` for one packet -> 4x4 pose of the IMU (metres, Mercator).

    ``fields``: (6,) lat, lon (deg), alt (m), roll, pitch, yaw (rad); ``scale`` = cos(lat_0)
    of the drive's first packet. Translation (scale * lon * pi * r / 180,
    scale * r * log(tan((90 + lat) * pi / 360)), alt); rotation Rz(yaw) Ry(pitch) Rx(roll).
    """
    lat, lon, alt, roll, pitch, yaw = np.asarray(fields, dtype=np.float64)
    t = np.array([scale * lon * np.pi * EARTH_RADIUS_M / 180.0,
                  scale * EARTH_RADIUS_M * np.log(np.tan((90.0 + lat) * np.pi / 360.0)), alt])
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    out = np.eye(4)
    out[:3, :3] = Rz @ Ry @ Rx
    out[:3, 3] = t
    return out


def cam2_from_imu(cam: Any, cam0_from_velo: np.ndarray, velo_from_imu: np.ndarray) -> np.ndarray:
    """4x4 ``cam2_from_imu`` = cam2_from_rect0 @ R_rect_00 @ cam0_from_velo @ velo_from_imu.

    KITTI prints rotations to 7 digits, so the product is projected onto the nearest rotation
    (SVD) to keep the poses rigid (the change is ~1e-7).
    """
    rect = np.eye(4)
    rect[:3, :3] = cam.R_rect_00
    offset = np.eye(4)
    offset[:3, 3] = camera_translation(cam.P_rect_02)
    out = offset @ rect @ cam0_from_velo @ velo_from_imu
    U, _, Vt = np.linalg.svd(out[:3, :3])
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return out


def read_drive_poses(drive: Drive) -> dict[int, np.ndarray] | None:
    """Frame index -> ``world_from_cam2`` from oxts (world = camera 2 at the first oxts frame), or
    None when oxts or a calibration file is absent."""
    oxts = frame_files(drive.folder / "oxts" / "data", ".txt")
    calibs = [drive.date_folder / n for n in (CAM_TO_CAM, VELO_TO_CAM, IMU_TO_VELO)]
    if not oxts or not all(c.is_file() for c in calibs):
        return None
    cam = read_cam_to_cam(calibs[0], need_rect=True)
    c_from_i = cam2_from_imu(cam, read_velo_to_cam(calibs[1]), read_velo_to_cam(calibs[2]))
    i_from_c = se3_inverse(c_from_i)
    fields = {i: read_oxts_pose_fields(p) for i, p in oxts.items()}
    first = next(iter(fields.values()))
    scale = float(np.cos(np.deg2rad(first[0])))
    world_from_cam = {i: oxts_to_world_from_imu(f, scale) @ i_from_c for i, f in fields.items()}
    world0_from_world = se3_inverse(next(iter(world_from_cam.values())))
    return {i: world0_from_world @ pose for i, pose in world_from_cam.items()}


def _load_drive(
    drive: Drive, indices: list[int] | None, sides: dict[int, str | None], split_indices: list[int] | None,
    depth_source: str, with_right: bool, poses: str = "auto",
) -> Sequence:
    left_dir = drive.folder / f"image_{LEFT}" / "data"
    right_dir = drive.folder / f"image_{RIGHT}" / "data"
    left = frame_files(left_dir)
    if not left:
        raise DatasetError(layouts.layout_problem_message(NAME, drive.folder, [f"{left_dir}: no frames"], EXPECTED_LAYOUT))
    if indices is None:
        indices = list(left)
    cam = read_cam_to_cam(drive.date_folder / CAM_TO_CAM, need_rect=False)

    @lru_cache(maxsize=1)
    def calib() -> dict[str, Any]:
        full = read_cam_to_cam(drive.date_folder / CAM_TO_CAM, need_rect=True)
        return {"cam": full, "velo": read_velo_to_cam(drive.date_folder / VELO_TO_CAM)}

    width, height = layouts.image_size(left[indices[0]])
    K = Intrinsics.from_matrix(cam.projections_for(width, height)[0], width, height)
    timestamps = read_timestamps(drive.folder / f"image_{LEFT}" / "timestamps.txt")
    world_from_cam = read_drive_poses(drive) if poses == "auto" else None
    if world_from_cam is not None:
        missing = [i for i in left if i not in world_from_cam]
        if missing:  # the world is the first packet's camera: a missing one would move it unseen
            raise DatasetError(f"{drive.folder / 'oxts' / 'data' / f'{missing[0]:010d}.txt'}: no oxts packet for "
                               f"{len(missing)} of the {len(left)} image_{LEFT} frames (expected one per frame); "
                               "load with poses='none' to go without poses (sfmbench run: --data-option kitti_raw.poses=none)")
    right_from_left = np.eye(4)
    right_from_left[0, 3] = -cam.baseline_m
    right = frame_files(right_dir) if with_right else {}
    has_right = with_right and right_dir.is_dir()
    if has_right:
        missing = [i for i in indices if i not in right]
        if missing:
            raise DatasetError(f"{right_dir / f'{missing[0]:010d}.png'}: right frame missing (expected one per image_{LEFT} frame)")
    depth_left = _DriveDepth(drive, LEFT, depth_source, calib)
    depth_right = None
    if has_right:  # the right camera gets the same kind of depth where it exists
        right_source = "none" if depth_left.kind == "none" else _same_source(depth_source, depth_left.kind)
        depth_right = _DriveDepth(drive, RIGHT, right_source, calib, strict=False)

    def make_loader(path: Path, index: int, depth_fn: _DriveDepth | None, is_right: bool) -> Callable[[], Frame]:
        def load() -> Frame:
            image = layouts.read_frame_image(path, width, height)
            depth = depth_fn(index, image.shape[:2]) if depth_fn is not None else None
            ts = timestamps[index] if timestamps is not None and 0 <= index < len(timestamps) else None
            pose = world_from_cam.get(index) if world_from_cam is not None else None
            if pose is not None and is_right:
                pose = pose @ se3_inverse(right_from_left)
            return Frame(image=image, name=f"{index:010d}", timestamp=ts, depth=depth, world_from_cam=pose,
                         meta={"frame_index": index, "side": sides.get(index), "path": str(path)})
        return load

    def files(paths: dict[int, Path], depth_fn: _DriveDepth | None) -> list[dict[Role, Path]]:
        out = []
        for i in indices:
            depth_file = depth_fn.file(i) if depth_fn is not None else None
            out.append({Role.IMAGE: paths[i], **(dict([depth_file]) if depth_file else {})})
        return out

    names = [f"{i:010d}" for i in indices]
    frames = LazyFrames([make_loader(left[i], i, depth_left, False) for i in indices], names, files(left, depth_left))
    right_frames = (LazyFrames([make_loader(right[i], i, depth_right, True) for i in indices], names,
                               files(right, depth_right)) if has_right else None)
    baseline = cam.baseline_m
    notes = []
    if world_from_cam is None:
        notes.append("camera poses not loaded (poses='none')" if poses == "none" else
                     "no camera poses (oxts/data or its calibration files absent): camera-motion supervision "
                     "and pose scores are unavailable on these drives")
    if timestamps is None:
        notes.append(f"no frame timestamps (image_{LEFT}/timestamps.txt absent)")
    meta: dict[str, Any] = {
        "date": drive.date, "drive": drive.drive, "frame_indices": list(indices),
        "depth_source": depth_left.kind, "source": str(drive.folder), "has_poses": world_from_cam is not None,
        "calib_image_size": cam.image_size, "notes": tuple(notes),
        "frames_with_depth": tuple(f"{i:010d}" for i in indices if depth_left.has(i)),
    }
    if split_indices is not None:
        meta["split_frame_indices"] = list(split_indices)
    return Sequence(name=drive.name, intrinsics=K, frames=frames, dataset=NAME, right_frames=right_frames,
                    baseline_m=baseline if baseline > 0 else None, meta=meta)


def _same_source(requested: str, left_kind: str) -> str:
    """The right camera uses the same kind of depth the left camera got."""
    if requested != "auto":
        return requested
    return "groundtruth" if left_kind == "proj_groundtruth" else "velodyne"


def load(root: str | Path, split: str | Path | None = None, *, depth_source: str = "auto",
         with_next: bool = False, with_right: bool = True, poses: str = "auto",
         with_prev: bool = False) -> list[Sequence]:
    """Load every drive under ``root`` (or the frames a split file selects), one Sequence per drive."""
    root = Path(root)
    if depth_source not in DEPTH_SOURCES:
        raise DatasetError(f"depth_source must be one of {', '.join(DEPTH_SOURCES)}, got {depth_source!r}")
    if poses not in POSE_SOURCES:
        raise DatasetError(f"poses must be one of {', '.join(POSE_SOURCES)}, got {poses!r}")
    layouts.raise_if_problems(NAME, root, check(root), EXPECTED_LAYOUT)
    drives = {d.name: d for d in find_drives(root)}
    selection: dict[str, list[int]] | None = None
    sides: dict[str, dict[int, str | None]] = {}
    if split is not None:
        split_path = resolve_split(root, split)
        selection = {}
        for drive_name, index, side, no in parse_split_file(split_path):
            drive = drives.get(drive_name)
            if drive is None:
                raise DatasetError(f"{split_path}:{no}: drive {drive_name!r} not found under {root}")
            available = frame_files(drive.folder / f"image_{LEFT}" / "data")
            if index not in available:
                raise DatasetError(f"{split_path}:{no}: frame {index} not in {drive.folder / f'image_{LEFT}' / 'data'}")
            selection.setdefault(drive_name, []).append(index)
            sides.setdefault(drive_name, {})[index] = side
    out = []
    for name, drive in drives.items():
        if selection is not None and name not in selection:
            continue
        split_indices = sorted(set(selection[name])) if selection is not None else None
        indices = split_indices
        if indices is not None and (with_next or with_prev):
            available = frame_files(drive.folder / f"image_{LEFT}" / "data")
            extra = {i + 1 for i in indices if with_next} | {i - 1 for i in indices if with_prev}
            indices = sorted(set(indices) | {i for i in extra if i in available})
        out.append(_load_drive(drive, indices, sides.get(name, {}), split_indices, depth_source, with_right, poses))
    return out
