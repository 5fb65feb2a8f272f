"""KITTI odometry sequences in the official layout (see :data:`EXPECTED_LAYOUT`).

One :class:`~sfmbench.types.Sequence` per ``sequences/<NN>``: frames from ``image_<k>``
(option ``camera``: ``"auto"``, the default, takes colour camera 2 where ``image_2`` exists and
grey camera 0 otherwise, since most users download only the grey archive; 0 / 1 are the grey
pair, 2 / 3 the colour pair; grey frames are replicated to three channels), intrinsics from
``P<k>`` of ``calib.txt`` (``P0:`` .. ``P3:``; ``Tr:`` is read and kept), timestamps from
``times.txt``, ``world_from_cam`` from ``poses/<NN>.txt`` where it exists (sequences 00-10; the
test sequences 11-21 have none: nothing is scored there, and ``sfmbench run`` still writes their
trajectories in the KITTI server's format). The camera used and a missing pose file are in
``meta["notes"]``, which the tables print.

The pose files give ``world_from_cam0`` (rectified camera 0; the world is camera 0 at frame
0). Rectified camera k has the same orientation as camera 0 and ``P_k = K [I | t_k]``, so
``cam_k_from_cam0 = [[I, t_k], [0, 1]]`` with ``t_k = K^-1 P_k[:, 3]`` (for KITTI's P2,
t_2 ~ (0.06, 0, 0) m: camera 2 sits 6 cm left of camera 0, plus sub-millimetre y/z terms),
and ``world_from_cam_k = world_from_cam0 @ inv(cam_k_from_cam0)``. The world frame stays
camera 0 at frame 0, so relative motions ``cam_k(j)_from_cam_k(i)`` are what a camera-k
method must recover.
"""
from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..geometry.transforms import se3_inverse
from ..types import Frame, Intrinsics, LazyFrames, Sequence
from . import layouts
from .kitti_calib import camera_translation, read_projection_calib
from .kitti_format import read_kitti_poses, read_kitti_times
from .preflight import Role

NAME = "kitti_odometry"
EXPECTED_LAYOUT = layouts.KITTI_ODOMETRY

SEQ_RE = re.compile(r"^\d{2}$")
CAMERAS = (0, 1, 2, 3)
AUTO_CAMERA = "auto"
#: ``camera="auto"``: the first of these whose ``image_<k>`` folder holds frames.
AUTO_ORDER = (2, 0)


def cam_from_cam0(P: np.ndarray) -> np.ndarray:
    """4x4 ``cam_k_from_cam0`` of a rectified camera with projection ``P = K [I | t]``."""
    out = np.eye(4)
    out[:3, 3] = camera_translation(P)
    return out


def read_poses(path: str | Path) -> np.ndarray:
    """``poses/NN.txt`` (12 numbers a line, row-major 3x4 ``world_from_cam0``) -> Nx4x4
    (:func:`sfmbench.data.kitti_format.read_kitti_poses`: rotation blocks checked)."""
    return read_kitti_poses(path, DatasetError)


def read_times(path: Path) -> np.ndarray:
    """``times.txt`` -> N float64 seconds."""
    return read_kitti_times(path, DatasetError)


def frame_files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        return []
    return sorted((p for p in folder.iterdir() if p.suffix.lower() == ".png" and p.stem.isdigit()), key=lambda p: int(p.stem))


def find_sequences(root: Path) -> list[Path]:
    seqs = root / "sequences"
    if not seqs.is_dir():
        return []
    return sorted(p for p in seqs.iterdir() if p.is_dir() and SEQ_RE.match(p.name))


def pick_camera(folder: Path, camera: int | str) -> int:
    """The camera a sequence is read from: ``camera`` itself, or for ``"auto"`` the first of
    :data:`AUTO_ORDER` with frames (2 if neither has any, so the problem names image_2)."""
    if camera != AUTO_CAMERA:
        return int(camera)
    return next((k for k in AUTO_ORDER if frame_files(folder / f"image_{k}")), AUTO_ORDER[0])


def _check_camera(camera: int | str) -> None:
    if camera != AUTO_CAMERA and camera not in CAMERAS:
        raise DatasetError(f"{NAME}: camera must be one of {', '.join(map(str, CAMERAS))} or '{AUTO_CAMERA}', "
                           f"got {camera!r}")


def _sequence_problems(root: Path, folder: Path, camera: int | str) -> list[str]:
    problems = []
    camera = pick_camera(folder, camera)
    images = frame_files(folder / f"image_{camera}")
    if not images:
        others = [k for k in CAMERAS if k != camera and frame_files(folder / f"image_{k}")]
        hint = f" (image_{others[0]} has frames: option camera={others[0]})" if others else ""
        problems.append(f"{folder / f'image_{camera}'}: no <6 digits>.png frames{hint}")
    calib = folder / "calib.txt"
    if not calib.is_file():
        problems.append(f"{calib} missing")
    else:
        try:
            read_projection_calib(calib)
        except DatasetError as exc:
            problems.append(str(exc))
    times = folder / "times.txt"
    if times.is_file() and images:
        try:
            n = len(read_times(times))
        except DatasetError as exc:
            problems.append(str(exc))
        else:
            if n != len(images):
                problems.append(f"{times}: {n} timestamps for {len(images)} frames")
    poses = root / "poses" / f"{folder.name}.txt"
    if poses.is_file() and images:
        try:
            n = len(read_poses(poses))
        except DatasetError as exc:
            problems.append(str(exc))
        else:
            if n != len(images):
                problems.append(f"{poses}: {n} poses for {len(images)} frames")
    return problems


def check(root: str | Path, camera: int | str = AUTO_CAMERA) -> list[str]:
    """Problems with the layout under ``root`` (empty list = OK)."""
    root = Path(root)
    _check_camera(camera)
    return layouts.check_sequence_folders(root, find_sequences(root), f"no 'sequences/<NN>' folders under {root}",
                                          lambda folder: _sequence_problems(root, folder, camera))


def _load_sequence(root: Path, folder: Path, camera: int | str) -> Sequence:
    requested, camera = camera, pick_camera(folder, camera)
    images = frame_files(folder / f"image_{camera}")
    calib = read_projection_calib(folder / "calib.txt")
    P = calib.P[camera]
    width, height = layouts.image_size(images[0])
    K = Intrinsics.from_matrix(P, width, height)
    times_path = folder / "times.txt"
    times = read_times(times_path) if times_path.is_file() else None
    poses_path = root / "poses" / f"{folder.name}.txt"
    poses = None
    if poses_path.is_file():
        cam0_from_camk = se3_inverse(cam_from_cam0(P))
        poses = read_poses(poses_path) @ cam0_from_camk

    def make_loader(i: int) -> Callable[[], Frame]:
        path = images[i]

        def load() -> Frame:
            return Frame(image=layouts.read_frame_image(path, width, height), name=path.stem,
                         timestamp=float(times[i]) if times is not None else None,
                         world_from_cam=poses[i] if poses is not None else None,
                         meta={"frame_index": i, "path": str(path)})
        return load

    notes = []
    if requested == AUTO_CAMERA and camera != AUTO_ORDER[0]:
        notes.append(f"camera {camera} (image_{camera}; no image_{AUTO_ORDER[0]} frames)")
    if poses is None:
        notes.append(f"no ground-truth poses (no poses/<NN>.txt: a test sequence): not scored, trajectories "
                     "written for the KITTI server")
    meta = {"camera": camera, "source": str(folder), "has_poses": poses is not None,
            "cam_from_cam0": cam_from_cam0(P), "velo_to_cam0": calib.Tr, "notes": tuple(notes)}
    return Sequence(name=folder.name, intrinsics=K, frames=LazyFrames([make_loader(i) for i in range(len(images))],
                    [p.stem for p in images], [{Role.IMAGE: p} for p in images]), dataset=NAME, meta=meta)


def load(root: str | Path, split: str | Path | None = None, *, camera: int | str = AUTO_CAMERA) -> list[Sequence]:
    """Load every sequence under ``root/sequences`` (or those a split names: file of names or comma list)."""
    root = Path(root)
    _check_camera(camera)
    folders = find_sequences(root)
    folders = layouts.select_sequences(folders, split, root=root, where=root / 'sequences')
    problems = layouts.root_problems(root) or ([] if folders else [f"no 'sequences/<NN>' folders under {root}"])
    for folder in folders:
        problems += _sequence_problems(root, folder, camera)
    layouts.raise_if_problems(NAME, root, problems, EXPECTED_LAYOUT)
    return [_load_sequence(root, f, camera) for f in folders]
