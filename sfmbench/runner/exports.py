"""Estimates in the formats other tools read.

* Trajectories: ``<dir>/<sequence>.tum`` (``timestamp tx ty tz qx qy qz qw``, world_from_cam,
  the TUM benchmark's and evo's format) and, for KITTI data, ``<sequence>.kitti`` (12 numbers a
  line, the 3x4 world_from_cam row-major, KITTI odometry's format). The trajectory chains the
  predicted ``cam1_from_cam0`` from frame 0: ``world_from_cam[i+1] = world_from_cam[i] @
  inv(cam1_from_cam0[i])``, anchored at frame 0's ground-truth pose when the data has one
  (identity otherwise), as estimated (no rescaling). It stops at the first pair without an
  estimate: the file lists the frames it reaches.
* KITTI odometry submissions: ``<dir>/<NN>.txt`` (:func:`write_kitti_results`), the poses of
  camera 0 with frame 0 at the identity, one 3x4 row-major a line for every frame, as the KITTI
  server takes them (zip the files of the folder), for every sequence whose pairs all have an
  estimate, test sequences without ground truth included.
* Depth: ``<dir>/<key>.npy`` float32 HxW metres (0/NaN = no estimate) for every frame the
  tables score, keyed as ``sfmbench evaluate depth`` names ground-truth frames (see
  :func:`frame_keys`), so that command scores the same frames again; masks likewise
  (:func:`write_masks`, KxHxW).
* Flow: ``<dir>/<key>.png`` in KITTI's 16-bit flow encoding (:func:`write_flow`), the KITTI
  flow server's submission format (``flow/<image id>_10.png``), for every pair the tables score;
  the encoding keeps 1/64 px (a read-back is exact to 1/128 px within +-512 px).

Each row's folder also gets ``sfmbench_row.json`` (its scale protocol, supervision and note), so
that ``sfmbench run --results NAME=DIR`` reads a row's exports back as a row of its own.
"""
from __future__ import annotations

from collections.abc import Collection
from collections.abc import Sequence as SequenceABC
from pathlib import Path

import numpy as np

from ..geometry.transforms import rotmat_to_quat, se3_inverse
from ..io.atomic import write_npy, write_text
from ..types import Frame, Prediction, Sequence

KITTI_FORMATS = ("kitti_raw", "kitti_stereo_2012", "kitti_stereo_2015", "kitti_odometry")


def chain_trajectory(seq: Sequence, preds: SequenceABC[Prediction],
                     anchor: np.ndarray | None = None) -> list[tuple[int, np.ndarray]]:
    """(frame index, world_from_cam 4x4) for the frames reached by chaining the estimates."""
    pose = np.eye(4) if anchor is None else np.asarray(anchor, dtype=np.float64)
    out = [(0, pose)]
    for i in range(len(preds) - 1):
        rel = preds[i].cam1_from_cam0
        if rel is None:
            break
        pose = pose @ se3_inverse(rel)
        out.append((i + 1, pose))
    return out


def tum_lines(stamps: SequenceABC[float], poses: SequenceABC[np.ndarray]) -> str:
    rows = []
    for t, m in zip(stamps, poses):
        q = rotmat_to_quat(m[:3, :3])
        rows.append(" ".join(f"{v:.9f}" for v in (t, *m[:3, 3], *q)))
    return "\n".join(rows) + "\n"


def kitti_lines(poses: SequenceABC[np.ndarray]) -> str:
    return "\n".join(" ".join(f"{v:.9e}" for v in m[:3, :4].reshape(-1)) for m in poses) + "\n"


def write_trajectory(directory: Path, seq: Sequence, gt_seq: Sequence, preds: SequenceABC[Prediction]) -> list[Path]:
    """Write the chained trajectory files; returns the paths (none if no pose was estimated)."""
    if len(preds) < 2 or preds[0].cam1_from_cam0 is None:
        return []
    anchor = gt_seq.frames[0].world_from_cam
    chain = chain_trajectory(seq, preds, anchor)
    stamps = [_stamp(gt_seq.frames[i], i) for i, _ in chain]
    return _write_tum_and_kitti(directory, seq.name, seq.dataset, stamps, [m for _, m in chain])


def _stamp(frame: Frame, i: int) -> float:
    """The timestamp of ``frame`` (index ``i``) in seconds, or its index where the dataset has none."""
    return float(i) if frame.timestamp is None else float(frame.timestamp)


def _write_tum_and_kitti(directory: Path, name: str, dataset: str, stamps: SequenceABC[float],
                         poses: SequenceABC[np.ndarray]) -> list[Path]:
    """``<name>.tum``, and ``<name>.kitti`` for the KITTI formats; returns the paths written."""
    written = [directory / f"{name}.tum"]
    write_text(written[0], tum_lines(stamps, poses))
    if dataset in KITTI_FORMATS:
        written.append(directory / f"{name}.kitti")
        write_text(written[1], kitti_lines(poses))
    return written


def kitti_results_poses(seq: Sequence, preds: SequenceABC[Prediction]) -> list[np.ndarray] | None:
    """``world_from_cam0`` 4x4 of every frame for the KITTI server (world = camera 0 at frame 0),
    or None when a pair has no estimate (the server needs every frame).

    The estimate chains camera k (``seq.meta["cam_from_cam0"]`` = ``T``, identity for camera 0):
    ``C_0 = I``, ``C_{i+1} = C_i inv(cam1_from_cam0_i)``; camera 0's pose is ``inv(T) C_i T``.
    """
    chain = chain_trajectory(seq, preds)
    if len(chain) != len(seq.frames):
        return None
    T = np.asarray(seq.meta.get("cam_from_cam0", np.eye(4)), dtype=np.float64)
    T_inv = se3_inverse(T)
    return [T_inv @ pose @ T for _, pose in chain]


def write_kitti_results(directory: Path, seq: Sequence, preds: SequenceABC[Prediction]) -> Path | None:
    """``<directory>/<sequence>.txt`` in the KITTI odometry server's format (see the module
    docstring); None (nothing written) when a pair has no estimate."""
    poses = kitti_results_poses(seq, preds)
    if poses is None:
        return None
    path = directory / f"{seq.name}.txt"
    write_text(path, kitti_lines(poses))
    return path


def frame_keys(seqs: SequenceABC[Sequence]) -> dict[tuple[str, int], str]:
    """(sequence, frame index) -> file key, as ``sfmbench evaluate depth`` names ground-truth frames:
    the frame name when names are unique over the dataset's sequences, else ``<sequence>/<name>``."""
    entries = []
    for seq in seqs:
        names = seq.frames.names if getattr(seq.frames, "names", None) else [f.name for f in seq.frames]
        entries += [(seq.name, i, n) for i, n in enumerate(names)]
    unique = len({n for _, _, n in entries}) == len(entries)
    return {(s, i): (n if unique else f"{s}/{n}") for s, i, n in entries}


def write_depth(directory: Path, gt_seq: Sequence, preds: SequenceABC[Prediction],
                keys: dict[tuple[str, int], str], skip: Collection[int] = ()) -> int:
    """Write ``<directory>/<key>.npy`` for every frame with a depth estimate and ground-truth
    depth (the frames the tables score), so ``sfmbench evaluate depth --gt ROOT --pred DIR``
    scores exactly them again (with ``--subset`` where the method gave no depth for some of
    them); the frames of ``skip`` (indices the tables could not score: unreadable data) are
    not read again. Returns how many files were written."""
    count = 0
    for i, p in enumerate(preds):
        if p.depth is None or i in skip or gt_seq.frames[i].depth is None:
            continue
        write_npy(directory / f"{keys[(gt_seq.name, i)]}.npy", np.asarray(p.depth, dtype=np.float32))
        count += 1
    return count


def write_masks(directory: Path, preds: SequenceABC[Prediction], seq_name: str,
                keys: dict[tuple[str, int], str]) -> int:
    """Write ``<directory>/<key>.npy`` (KxHxW float32 in [0, 1]) for every frame with masks, as
    ``sfmbench evaluate masks`` reads them. Returns how many files were written."""
    count = 0
    for i, p in enumerate(preds):
        if p.masks is None:
            continue
        write_npy(directory / f"{keys[(seq_name, i)]}.npy", np.asarray(p.masks, dtype=np.float32))
        count += 1
    return count


def write_flow(directory: Path, preds: SequenceABC[Prediction], seq_name: str,
               keys: dict[tuple[str, int], str], skip: Collection[int] = ()) -> int:
    """Write ``<directory>/<key>.png`` (KITTI flow PNG) for every pair with a flow estimate, except
    the frames of ``skip``. Returns how many files were written."""
    from ..data.kitti_flow import write_flow_png

    count = 0
    for i, p in enumerate(preds):
        if p.flow is None or i in skip:
            continue
        write_flow_png(directory / f"{keys[(seq_name, i)]}.png", np.asarray(p.flow, dtype=np.float32))
        count += 1
    return count


def write_ground_truth_trajectory(directory: Path, gt_seq: Sequence) -> list[Path]:
    """``<directory>/<sequence>.tum`` (and ``.kitti``) of the ground-truth world_from_cam, for
    ``evo_rpe tum GT EST`` beside the estimates; nothing when a frame has no ground-truth pose."""
    poses, stamps = [], []
    for i, frame in enumerate(gt_seq.frames):  # one pass: lazy frames are decoded on each access
        if frame.world_from_cam is None:
            return []
        poses.append(frame.world_from_cam)
        stamps.append(_stamp(frame, i))
    if len(poses) < 2:
        return []
    return _write_tum_and_kitti(directory, gt_seq.name, gt_seq.dataset, stamps, poses)
