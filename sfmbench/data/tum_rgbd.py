"""TUM RGB-D sequences in the official layout (see :data:`EXPECTED_LAYOUT`).

One :class:`~sfmbench.types.Sequence` per folder ``rgbd_dataset_freiburgN_<scene>`` (or the
root itself when it holds ``rgb.txt``). RGB and depth images are paired by
:func:`associate`, the benchmark's ``associate.py`` rule (offset 0, max difference 0.02 s);
RGB frames without a depth partner are left out, as the benchmark's tools do. Depth PNGs are
16-bit, metres = value / 5000, 0 = missing. ``world_from_cam`` comes from ``groundtruth.txt``
at the ground-truth stamp nearest the RGB stamp when it is closer than ``max_difference``
(else None). ``groundtruth.txt`` is validated, not repaired: a repeated or decreasing stamp,
an empty file or a quaternion off unit norm (:mod:`sfmbench.data.tum_format`) is a
DatasetError at its line; the option ``groundtruth="as_evaluate_rpe"`` reads it as the
benchmark's ``evaluate_rpe.py`` does (stamps sorted, a repeated stamp keeps its last line) and
says so in ``meta["notes"]``. The lists ``rgb.txt`` / ``depth.txt`` must name files inside the
sequence folder (an absolute path or ``..`` is refused at its line) and must not repeat a stamp
(``associate.py``'s dict would keep the last line silently). Intrinsics by the sequence name: freiburg1/2/3 published values (distortion
kept in ``Intrinsics.distortion``; images are used as stored), the ROS default otherwise;
they are for 640x480 and are scaled to the images' size when that differs.
``Frame.name`` is the RGB file stem, ``Frame.timestamp`` the RGB stamp.
"""
from __future__ import annotations

import bisect
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DatasetError
from ..types import Frame, Intrinsics, LazyFrames, Sequence
from . import layouts
from .kitti_flow import read_u16_png
from .preflight import Role
from ..metrics.pose import StampPolicy
from .tum_format import TumTrajectory, read_tum_file

NAME = "tum_rgbd"
EXPECTED_LAYOUT = layouts.TUM_RGBD

DEPTH_SCALE = 5000.0            # TUM depth PNG: metres = value / 5000
MAX_DIFFERENCE_S = 0.02         # associate.py default search radius (s)
OFFSET_S = 0.0                  # associate.py default time offset (s)
RGB_LIST, DEPTH_LIST, GT_LIST = "rgb.txt", "depth.txt", "groundtruth.txt"
FREIBURG_RE = re.compile(r"freiburg(\d)")

# Published calibrations (https://vision.in.tum.de/data/datasets/rgbd-dataset/file_formats):
# fx, fy, cx, cy and OpenCV distortion (k1, k2, p1, p2, k3).
CAMERAS: dict[str, tuple[tuple[float, float, float, float], tuple[float, ...]]] = {
    "freiburg1": ((517.3, 516.5, 318.6, 255.3), (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
    "freiburg2": ((520.9, 521.0, 325.1, 249.7), (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    "freiburg3": ((535.4, 539.2, 320.1, 247.6), ()),
}
ROS_DEFAULT = ((525.0, 525.0, 319.5, 239.5), ())
PUBLISHED_SIZE = (640, 480)     # the sensor resolution the published values are for


def intrinsics_for(sequence_name: str, width: int, height: int) -> Intrinsics:
    """Published intrinsics for a ``...freiburgN...`` name, the ROS default otherwise, at the
    published 640x480 and scaled (:meth:`Intrinsics.scaled`) when the images are another size."""
    m = FREIBURG_RE.search(sequence_name)
    (fx, fy, cx, cy), dist = CAMERAS.get(f"freiburg{m.group(1)}", ROS_DEFAULT) if m else ROS_DEFAULT
    K = Intrinsics(fx, fy, cx, cy, *PUBLISHED_SIZE, tuple(dist))
    return K if (int(width), int(height)) == PUBLISHED_SIZE else K.scaled(int(width), int(height))


def read_file_list_lines(path: str | Path) -> dict[float, tuple[list[str], int]]:
    """associate.py's ``read_file_list`` with line numbers: ``stamp data...`` lines ->
    {stamp: ([data...], line)}.

    Commas and tabs count as spaces, lines starting with '#' are skipped, lines with a
    single field are ignored. A repeated stamp is a DatasetError naming both lines (the
    script's dict would keep the last one and drop a frame without a word).
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file list not found")
    out: dict[float, tuple[list[str], int]] = {}
    for no, line in enumerate(path.read_text(encoding="utf-8", errors="replace").split("\n"), start=1):
        if len(line) == 0 or line[0] == "#":
            continue
        fields = [v.strip() for v in line.replace(",", " ").replace("\t", " ").split(" ") if v.strip() != ""]
        if len(fields) <= 1:
            continue
        try:
            stamp = float(fields[0])
        except ValueError:
            raise DatasetError(f"{path}:{no}: expected '<timestamp> <data...>', got {line.strip()!r}") from None
        if not np.isfinite(stamp):
            raise DatasetError(f"{path}:{no}: timestamp {fields[0]!r} is not a finite number")
        if stamp in out:
            raise DatasetError(f"{path}:{no}: timestamp {fields[0]} repeats line {out[stamp][1]} "
                               "(expected one file per stamp)")
        out[stamp] = (fields[1:], no)
    return out


def read_file_list(path: str | Path) -> dict[float, list[str]]:
    """associate.py's ``read_file_list``: ``stamp data...`` lines -> {stamp: [data...]}
    (:func:`read_file_list_lines`: a repeated stamp is an error)."""
    return {stamp: fields for stamp, (fields, _) in read_file_list_lines(path).items()}


def listed_file_problems(folder: Path, listing: str) -> list[str]:
    """Problems with the files an index file (``rgb.txt``, ``depth.txt``) names: a path outside
    ``folder`` (absolute, or with ``..``) at its line, and files that do not exist."""
    path = folder / listing
    problems, missing = [], []
    for fields, no in read_file_list_lines(path).values():
        name = Path(fields[0])
        outside = layouts.outside_problem(path, no, fields[0], f"the sequence folder {folder}",
                                          "a path relative to it, like rgb/<timestamp>.png")
        if outside:
            problems.append(outside)
        elif not (folder / name).is_file():
            missing.append((no, name))
    if missing:
        no, name = missing[0]
        problems.append(f"{path}: {len(missing)} listed files missing (first {folder / name}, line {no})")
    return problems


GROUNDTRUTH_POLICIES = tuple(p.value for p in StampPolicy)


def _policy(groundtruth: str) -> StampPolicy:
    try:
        return StampPolicy(groundtruth)
    except ValueError:
        raise DatasetError(f"{NAME}: groundtruth must be one of {', '.join(GROUNDTRUTH_POLICIES)}, "
                           f"got {groundtruth!r}") from None


def _groundtruth_hint() -> str:
    return (f"load with groundtruth='{StampPolicy.AS_EVALUATE_RPE.value}' to sort them and keep the last pose of a "
            "repeated stamp, as evaluate_rpe.py does (sfmbench run: --data-option "
            f"{NAME}.groundtruth={StampPolicy.AS_EVALUATE_RPE.value})")


def read_groundtruth(path: Path, policy: StampPolicy = StampPolicy.STRICT) -> TumTrajectory:
    """``groundtruth.txt`` -> TumTrajectory (DatasetError at the line of a bad stamp or pose,
    or for a file without poses)."""
    traj = read_tum_file(path, DatasetError, policy, _groundtruth_hint())
    if traj.stamps.size == 0:
        raise DatasetError(f"{path}: no poses (expected '<timestamp> tx ty tz qx qy qz qw' lines); an empty "
                           f"{GT_LIST} would leave every frame without ground truth (remove the file to load "
                           "the sequence without poses)")
    return traj


def associate(first: Mapping[float, Any], second: Mapping[float, Any], offset: float = OFFSET_S,
              max_difference: float = MAX_DIFFERENCE_S) -> list[tuple[float, float]]:
    """The TUM benchmark's ``associate.py`` matching, as a pure function.

    Candidates are pairs (a, b) with ``|a - (b + offset)| < max_difference``, visited in the
    order of ``(|a - (b + offset)|, a, b)``; a pair is taken when neither stamp is used yet
    (greedy, each stamp used once). Returns the matches sorted by ``a``. Same result as the
    original's all-pairs loop, found with a sorted search window.
    """
    if not (np.isfinite(max_difference) and max_difference > 0):
        raise ValueError(f"max_difference must be positive, got {max_difference}")
    second_sorted = sorted(second)
    shifted = [b + offset for b in second_sorted]
    candidates = []
    for a in first:
        lo = bisect.bisect_left(shifted, a - max_difference)
        hi = bisect.bisect_right(shifted, a + max_difference)
        for j in range(lo, hi):
            b = second_sorted[j]
            diff = abs(a - (b + offset))
            if diff < max_difference:
                candidates.append((diff, a, b))
    candidates.sort()
    used_a: set[float] = set()
    used_b: set[float] = set()
    matches = []
    for _diff, a, b in candidates:
        if a not in used_a and b not in used_b:
            used_a.add(a)
            used_b.add(b)
            matches.append((a, b))
    matches.sort()
    return matches


def nearest_stamps(query: np.ndarray, stamps: np.ndarray, max_difference: float = MAX_DIFFERENCE_S) -> np.ndarray:
    """For each query stamp, the index of the nearest of ``stamps`` (sorted ascending) when closer
    than ``max_difference``, else -1. Shapes: (N,), (M,) -> (N,) int64."""
    query = np.asarray(query, dtype=np.float64).reshape(-1)
    stamps = np.asarray(stamps, dtype=np.float64).reshape(-1)
    out = np.full(query.shape, -1, dtype=np.int64)
    if stamps.size == 0:
        return out
    if np.any(np.diff(stamps) < 0):
        raise ValueError("stamps must be sorted ascending")
    right = np.clip(np.searchsorted(stamps, query), 0, stamps.size - 1)
    left = np.clip(right - 1, 0, stamps.size - 1)
    pick = np.where(np.abs(stamps[left] - query) <= np.abs(stamps[right] - query), left, right)
    close = np.abs(stamps[pick] - query) < max_difference
    out[close] = pick[close]
    return out


def decode_depth(png: np.ndarray) -> np.ndarray:
    """HxW uint16 TUM depth -> HxW float32 metres = value / 5000 (0 stays 0 = missing)."""
    png = np.asarray(png)
    if png.ndim != 2:
        raise ValueError(f"TUM depth must be HxW, got {png.shape}")
    return png.astype(np.float32) / np.float32(DEPTH_SCALE)


def read_depth(path: str | Path) -> np.ndarray:
    """Read a TUM depth PNG -> HxW float32 metres (0 = missing)."""
    return decode_depth(read_u16_png(path))


def find_sequences(root: Path) -> list[Path]:
    """Sequence folders: ``root`` itself when it has rgb.txt, else its sub-folders that do."""
    if (root / RGB_LIST).is_file():
        return [root]
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and (p / RGB_LIST).is_file())


def _sequence_problems(folder: Path, max_difference: float, groundtruth: str = StampPolicy.STRICT.value,
                       read_gt: bool = True) -> list[str]:
    """Problems of one sequence folder: its lists, the files they name and (``read_gt``) its
    ``groundtruth.txt``."""
    problems = []
    for name in (RGB_LIST, DEPTH_LIST):
        if not (folder / name).is_file():
            problems.append(f"{folder / name} missing")
    if problems:
        return problems
    try:
        rgb = read_file_list(folder / RGB_LIST)
        depth = read_file_list(folder / DEPTH_LIST)
    except DatasetError as exc:
        return [str(exc)]
    if not rgb:
        return [f"{folder / RGB_LIST}: no '<timestamp> rgb/<file>.png' lines"]
    if not depth:
        return [f"{folder / DEPTH_LIST}: no '<timestamp> depth/<file>.png' lines"]
    if not associate(rgb, depth, OFFSET_S, max_difference):
        return [f"{folder / RGB_LIST}: none of its {len(rgb)} stamps has a depth stamp in {folder / DEPTH_LIST} "
                f"within {max_difference} s (expected rgb and depth lists of the same recording)"]
    for listing in (RGB_LIST, DEPTH_LIST):
        problems += listed_file_problems(folder, listing)
    if read_gt and (folder / GT_LIST).is_file():
        try:
            read_groundtruth(folder / GT_LIST, _policy(groundtruth))
        except DatasetError as exc:
            problems.append(str(exc))
    return problems


def check(root: str | Path, max_difference: float = MAX_DIFFERENCE_S,
          groundtruth: str = StampPolicy.STRICT.value) -> list[str]:
    """Problems with the layout and the index files under ``root`` (empty list = OK)."""
    root = Path(root)
    _policy(groundtruth)
    return layouts.check_sequence_folders(root, find_sequences(root), f"no sequence folder with {RGB_LIST} under {root}",
                                          lambda folder: _sequence_problems(folder, max_difference, groundtruth))


def _load_sequence(folder: Path, max_difference: float, policy: StampPolicy = StampPolicy.STRICT) -> Sequence:
    rgb = read_file_list(folder / RGB_LIST)
    depth = read_file_list(folder / DEPTH_LIST)
    pairs = associate(rgb, depth, OFFSET_S, max_difference)
    gt_path = folder / GT_LIST
    gt_idx = np.full(len(pairs), -1, dtype=np.int64)
    gt_stamps = np.zeros(0)
    gt_poses = np.zeros((0, 4, 4))
    notes: tuple[str, ...] = ()
    if gt_path.is_file():
        gt = read_groundtruth(gt_path, policy)
        gt_stamps, gt_poses = gt.stamps, gt.poses
        notes = (gt.note(),) if gt.note() else ()
        rgb_stamps = np.array([a for a, _ in pairs])
        gt_idx = nearest_stamps(rgb_stamps, gt_stamps, max_difference)
        if gt_stamps.size and not (gt_idx >= 0).any():  # some frames without a pose is normal; none is not
            raise DatasetError(f"{gt_path}: no ground-truth stamp within {max_difference} s of any of the "
                               f"{len(pairs)} associated RGB frames (ground truth {gt_stamps[0]:.3f}..{gt_stamps[-1]:.3f} "
                               f"s, RGB {rgb_stamps.min():.3f}..{rgb_stamps.max():.3f} s); expected stamps on the "
                               "same clock as rgb.txt")
    width, height = layouts.image_size(folder / rgb[pairs[0][0]][0])
    K = intrinsics_for(folder.name, width, height)

    def make_loader(i: int) -> Callable[[], Frame]:
        a, b = pairs[i]
        rgb_path, depth_path = folder / rgb[a][0], folder / depth[b][0]
        g = int(gt_idx[i])

        def load() -> Frame:
            image = layouts.read_frame_image(rgb_path, width, height)
            d = read_depth(depth_path)
            if d.shape != image.shape[:2]:
                raise DatasetError(f"{depth_path}: depth is {d.shape[1]}x{d.shape[0]}, rgb {rgb_path.name} is "
                                   f"{image.shape[1]}x{image.shape[0]}")
            meta = {"depth_timestamp": b, "rgb_path": str(rgb_path), "depth_path": str(depth_path),
                    "gt_timestamp": float(gt_stamps[g]) if g >= 0 else None}
            return Frame(image=image, name=rgb_path.stem, timestamp=a, depth=d,
                         world_from_cam=gt_poses[g] if g >= 0 else None, meta=meta)
        return load

    names = [Path(rgb[a][0]).stem for a, _ in pairs]
    files = [{Role.IMAGE: folder / rgb[a][0], Role.DEPTH_PNG16: folder / depth[b][0]} for a, b in pairs]
    meta = {"source": str(folder), "rgb_count": len(rgb), "depth_count": len(depth),
            "associated": len(pairs), "with_groundtruth": int(np.sum(gt_idx >= 0)),
            "max_difference": max_difference, "frames_with_depth": tuple(names), "notes": notes}
    return Sequence(name=folder.name, intrinsics=K, frames=LazyFrames([make_loader(i) for i in range(len(pairs))], names, files),
                    dataset=NAME, meta=meta)


def load(root: str | Path, split: str | Path | None = None, *, max_difference: float = MAX_DIFFERENCE_S,
         groundtruth: str = StampPolicy.STRICT.value) -> list[Sequence]:
    """Load every sequence under ``root`` (or those a split names: file of names or comma list);
    ``groundtruth``: ``"strict"`` (default) or ``"as_evaluate_rpe"`` (see the module docstring)."""
    policy = _policy(groundtruth)
    root = Path(root)
    folders = find_sequences(root)
    folders = layouts.select_sequences(folders, split, root=root)
    problems = layouts.root_problems(root) or ([] if folders else [f"no sequence folder with {RGB_LIST} under {root}"])
    for folder in folders:
        # groundtruth.txt is read (and refused, at its line) once, by _load_sequence
        problems += _sequence_problems(folder, max_difference, groundtruth, read_gt=False)
    layouts.raise_if_problems(NAME, root, problems, EXPECTED_LAYOUT)
    return [_load_sequence(f, max_difference, policy) for f in folders]
