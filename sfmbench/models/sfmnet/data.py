"""Torch datasets of SfM-Net training pairs built from :class:`sfmbench.types.Sequence` objects.

Every sample is a dict of tensors (fixed keys, so the default collate works):

* ``image_t``, ``image_t1``: (3, H, W) float32 in [0, 1] at the training resolution
  (``image_t1`` = frame i+1, or the right camera's frame i for stereo pairs);
* ``intr_n``: (4,) normalised intrinsics of the resized image (``Intrinsics.scaled`` then
  ``to_normalized``);
* ``cam1_from_cam0``: (4, 4) known camera motion (stereo: right_from_left; sequences: from the
  ground-truth poses when both frames have them), ``cam_valid``: () 1.0 when known;
* ``depth_t``: (1, H, W) ground-truth depth of frame t resized by nearest neighbour, 0 = none;
* only in sequence pairs built ``with_right=True`` (a stereo term in the loss):
  ``image_r`` (3, H, W) the right camera's frame t, ``right_from_left`` (4, 4) the known rig
  transform (metres), ``stereo_valid`` () 1.0 where frame t has a right partner (else
  ``image_r`` repeats ``image_t`` and the transform is the identity);
* only in sequence pairs built ``with_prev=True`` (the ``min_reprojection`` option):
  ``image_tm1`` (3, H, W) frame t-1, ``prev_valid`` () 1.0 where frame t has a recorded
  predecessor (else ``image_tm1`` repeats ``image_t1`` and does not count).

Frames are decoded once at construction and kept as uint8 at the training resolution.
"""
from __future__ import annotations

from collections.abc import Sequence as SequenceABC

import numpy as np
import torch
from torch.utils.data import Dataset

from ...types import Frame, Intrinsics, Sequence


def _resize(arr: np.ndarray, width: int, height: int, nearest: bool) -> np.ndarray:
    import cv2

    if arr.shape[1] == width and arr.shape[0] == height:
        return arr
    interp = cv2.INTER_NEAREST if nearest else (cv2.INTER_AREA if arr.shape[1] > width else cv2.INTER_LINEAR)
    return cv2.resize(arr, (width, height), interpolation=interp)


def image_to_uint8(image: np.ndarray) -> np.ndarray:
    """HxWx3 uint8 or float in [0, 1] -> HxWx3 uint8."""
    if image.dtype == np.uint8:
        return image
    return (np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def resize_image(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """HxWx3 image -> height x width x 3 uint8 (area down-sampling, bilinear up-sampling)."""
    return _resize(image_to_uint8(image), width, height, nearest=False)


def resize_depth(depth: np.ndarray | None, width: int, height: int) -> np.ndarray:
    """HxW metres (0/NaN invalid) -> height x width float32 by nearest neighbour (0 = invalid)."""
    if depth is None:
        return np.zeros((height, width), np.float32)
    d = np.nan_to_num(np.asarray(depth, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    return _resize(d, width, height, nearest=True)


def normalized_intrinsics(intr: Intrinsics, width: int, height: int) -> np.ndarray:
    return np.asarray(intr.scaled(width, height).to_normalized(), np.float32)


def consecutive_pairs(seq: Sequence) -> list[tuple[int, int]]:
    """Index pairs (i, j) of frames recorded one after the other (j the next frame), in order of i.

    Loaders that select frames by a split record the original indices in
    ``meta["frame_indices"]``; a pair is kept only where those differ by one (without them the
    list positions count as the recording's indices).
    """
    n = len(seq.frames)
    idx = seq.meta.get("frame_indices") if isinstance(seq.meta, dict) or hasattr(seq.meta, "get") else None
    recorded = [int(v) for v in idx] if idx is not None and len(idx) == n else list(range(n))
    position = {r: i for i, r in enumerate(recorded)}
    return [(i, position[r + 1]) for i, r in enumerate(recorded) if r + 1 in position]


def relative_pose(f0: Frame, f1: Frame) -> np.ndarray | None:
    """cam1_from_cam0 from the frames' world_from_cam, or None."""
    if f0.world_from_cam is None or f1.world_from_cam is None:
        return None
    return np.linalg.inv(f1.world_from_cam) @ f0.world_from_cam


class _PairDataset(Dataset):
    def __init__(self, height: int, width: int):
        self.height, self.width = height, width
        self.samples: list[dict[str, np.ndarray]] = []

    def _add(self, img0: np.ndarray, img1: np.ndarray, intr_n: np.ndarray, motion: np.ndarray | None,
             depth: np.ndarray | None, right: tuple[np.ndarray | None, np.ndarray | None] | None = None,
             prev: np.ndarray | None = None, with_prev: bool = False) -> None:
        """``right``: (right image of frame t or None, right_from_left or None) for pairs that
        carry a stereo partner; ``prev``: the image of frame t-1 or None, for pairs built
        ``with_prev`` (every sample of a dataset has the same keys)."""
        h, w = self.height, self.width
        extra = {}
        if with_prev:
            extra |= {"image_tm1": resize_image(prev if prev is not None else img1, w, h),
                      "prev_valid": np.float32(prev is not None)}
        if right is not None:
            img_r, rig = right
            ok = img_r is not None and rig is not None
            extra |= {"image_r": resize_image(img_r if ok else img0, w, h),
                      "right_from_left": (np.asarray(rig) if ok else np.eye(4)).astype(np.float32),
                      "stereo_valid": np.float32(ok)}
        self.samples.append({
            "image_t": resize_image(img0, w, h),
            "image_t1": resize_image(img1, w, h),
            "intr_n": intr_n,
            "cam1_from_cam0": (motion if motion is not None else np.eye(4)).astype(np.float32),
            "cam_valid": np.float32(motion is not None),
            "depth_t": resize_depth(depth, w, h),
            **extra,
        })

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        s = self.samples[i]
        extra = {}
        if "image_r" in s:
            extra = {"image_r": torch.from_numpy(s["image_r"]).permute(2, 0, 1).float() / 255.0,
                     "right_from_left": torch.from_numpy(s["right_from_left"]),
                     "stereo_valid": torch.tensor(float(s["stereo_valid"]))}
        if "image_tm1" in s:
            extra |= {"image_tm1": torch.from_numpy(s["image_tm1"]).permute(2, 0, 1).float() / 255.0,
                      "prev_valid": torch.tensor(float(s["prev_valid"]))}
        return {
            "image_t": torch.from_numpy(s["image_t"]).permute(2, 0, 1).float() / 255.0,
            "image_t1": torch.from_numpy(s["image_t1"]).permute(2, 0, 1).float() / 255.0,
            "intr_n": torch.from_numpy(s["intr_n"]),
            "cam1_from_cam0": torch.from_numpy(s["cam1_from_cam0"]),
            "cam_valid": torch.tensor(float(s["cam_valid"])),
            "depth_t": torch.from_numpy(s["depth_t"]).unsqueeze(0),
            **extra,
        }


class SequencePairs(_PairDataset):
    """Frame pairs (t, t+1) of every sequence (frames recorded one after the other,
    :func:`consecutive_pairs`), resized to ``height`` x ``width``.

    ``with_right``: each pair also carries the right camera's frame t and the rig transform
    (``image_r``, ``right_from_left``, ``stereo_valid``; see the module docstring).
    ``with_prev``: each pair also carries frame t-1 where the recording has it (``image_tm1``,
    ``prev_valid``).
    """

    def __init__(self, sequences: SequenceABC[Sequence], height: int, width: int, with_right: bool = False,
                 with_prev: bool = False):
        super().__init__(height, width)
        for seq in sequences:
            intr_n = normalized_intrinsics(seq.intrinsics, width, height)
            pairs = consecutive_pairs(seq)
            predecessor = {j: i for i, j in pairs}  # frame -> the frame recorded before it
            rights = seq.right_frames if with_right and seq.baseline_m is not None else None
            if rights is not None and len(rights) != len(seq.frames):
                raise ValueError(f"{seq.name}: {len(rights)} right frames for {len(seq.frames)} left frames")
            cache: dict[int, Frame] = {}
            for i, j in pairs:
                f0 = cache.pop(i, None) or seq.frames[i]
                f1 = seq.frames[j]
                cache[j] = f1
                right = None
                if with_right:
                    right = (rights[i].image, seq.right_from_left) if rights is not None else (None, None)
                prev = seq.frames[predecessor[i]].image if with_prev and i in predecessor else None
                self._add(f0.image, f1.image, intr_n, relative_pose(f0, f1), f0.depth, right, prev, with_prev)


class StereoPairs(_PairDataset):
    """Left/right pairs of every sequence with a stereo partner; motion = right_from_left."""

    def __init__(self, sequences: SequenceABC[Sequence], height: int, width: int):
        super().__init__(height, width)
        for seq in sequences:
            if seq.right_frames is None or seq.baseline_m is None:
                continue
            intr_n = normalized_intrinsics(seq.intrinsics, width, height)
            for left, right in zip(seq.frames, seq.right_frames):
                self._add(left.image, right.image, intr_n, seq.right_from_left, left.depth)


#: Colour jitter ranges of the training augmentation (multiplicative factors, one per pair).
JITTER_BRIGHTNESS = (0.8, 1.2)
JITTER_CONTRAST = (0.8, 1.2)
JITTER_SATURATION = (0.8, 1.2)
FLIP_PROBABILITY = 0.5
_MIRROR_X = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0]))


def _jitter(img: torch.Tensor, b: float, c: float, s: float) -> torch.Tensor:
    img = img * b
    mean = img.mean(dim=(-3, -2, -1), keepdim=True)
    img = (img - mean) * c + mean
    grey = img.mean(dim=-3, keepdim=True)
    return ((img - grey) * s + grey).clamp(0.0, 1.0)


def augment_pair(sample: dict[str, torch.Tensor], stereo: bool, generator: torch.Generator) -> dict[str, torch.Tensor]:
    """Random horizontal flip and colour jitter of one training sample (a new dict; the input is
    not modified). Geometry stays consistent:

    * sequences: both frames mirrored; camera motion ``S M S`` with ``S = diag(-1, 1, 1, 1)``;
      principal point ``cx -> w - 1 - cx``; ground-truth depth mirrored;
      a right image (``image_r``) mirrored too, its rig transform ``S M S`` (the mirrored
      partner sits at -baseline along x); a previous frame (``image_tm1``) mirrored too;
    * stereo: the mirrored right image becomes the target and the mirrored left the source, so
      the source still sits at +baseline along x (``right_from_left`` unchanged); the target has
      no ground-truth depth then (zeros).

    The same colour jitter (brightness, contrast, saturation) is applied to both images.
    """
    u = torch.rand(4, generator=generator)
    out = dict(sample)
    if float(u[0]) < FLIP_PROBABILITY:
        w = sample["depth_t"].shape[-1]  # the training resolution, which intr_n is normalised by
        flip = lambda x: torch.flip(x, dims=[-1])  # noqa: E731
        intr = sample["intr_n"].clone()
        intr[0] = (w - 1) / w - intr[0]  # cx_n = cx / w and cx' = w - 1 - cx
        out["intr_n"] = intr
        if stereo:
            out["image_t"], out["image_t1"] = flip(sample["image_t1"]), flip(sample["image_t"])
            out["depth_t"] = torch.zeros_like(sample["depth_t"])
        else:
            out["image_t"], out["image_t1"] = flip(sample["image_t"]), flip(sample["image_t1"])
            out["depth_t"] = flip(sample["depth_t"])
            out["cam1_from_cam0"] = _MIRROR_X @ sample["cam1_from_cam0"] @ _MIRROR_X
            if "image_r" in sample:
                out["image_r"] = flip(sample["image_r"])
                out["right_from_left"] = _MIRROR_X @ sample["right_from_left"] @ _MIRROR_X
            if "image_tm1" in sample:
                out["image_tm1"] = flip(sample["image_tm1"])
    lo = torch.tensor([JITTER_BRIGHTNESS[0], JITTER_CONTRAST[0], JITTER_SATURATION[0]])
    hi = torch.tensor([JITTER_BRIGHTNESS[1], JITTER_CONTRAST[1], JITTER_SATURATION[1]])
    b, c, s = (lo + (hi - lo) * u[1:]).tolist()
    out["image_t"] = _jitter(out["image_t"], b, c, s)
    out["image_t1"] = _jitter(out["image_t1"], b, c, s)
    for key in ("image_r", "image_tm1"):
        if key in out:
            out[key] = _jitter(out[key], b, c, s)
    return out


def make_dataset(variant: str, sequences: SequenceABC[Sequence], height: int, width: int,
                 with_right: bool = False, with_prev: bool = False) -> _PairDataset:
    """Training pairs of ``variant`` at ``height`` x ``width``; ``with_right`` (sequence
    variants): pairs carry the right frame for a stereo loss term, and at least one sequence
    must have one; ``with_prev`` (sequence variants): pairs carry frame t-1, and at least one
    pair must have it."""
    from ...errors import DatasetError

    if variant == "stereo":
        ds = StereoPairs(sequences, height, width)
    else:
        ds = SequencePairs(sequences, height, width, with_right=with_right, with_prev=with_prev)
    if len(ds) == 0:
        what = "stereo pairs (sequences with right_frames and baseline_m)" if variant == "stereo" else \
            "consecutive frame pairs"
        raise DatasetError(f"no {what} in the {len(sequences)} training sequences given to SfM-Net ({variant})")
    if with_right and variant != "stereo" and not any(float(s["stereo_valid"]) for s in ds.samples):
        raise DatasetError(f"a stereo loss term needs right frames, but none of the {len(sequences)} training "
                           "sequences has right_frames and baseline_m (KITTI raw: image_03/data)")
    if with_prev and variant != "stereo" and not any(float(s["prev_valid"]) for s in ds.samples):
        raise DatasetError(f"min_reprojection needs frame t-1 of some training pair, but none of the {len(ds)} pairs "
                           f"in the {len(sequences)} training sequences has a recorded predecessor (frames t-1, t "
                           "and t+1); load frame t-1 too (kitti_raw: with_prev=True adds t-1) or set "
                           "min_reprojection=False")
    return ds
