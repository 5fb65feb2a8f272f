"""Core types shared by loaders, methods, metrics and the harness.

Conventions, stated once here and converted at the edges:

* **Pixel centres at integer coordinates** (OpenCV, kornia): the centre of the top-left pixel
  is (u, v) = (0, 0) and the image spans [-0.5, W - 0.5] x [-0.5, H - 0.5]. COLMAP puts
  pixel centres at +0.5; code that talks to COLMAP converts with
  :func:`Intrinsics.to_colmap_principal_point` / :func:`Intrinsics.from_colmap`.
* **Camera frame**: x right, y down, z forward (OpenCV). Depth is camera-z in metres, not
  range along the ray. 0 or NaN marks an invalid depth pixel.
* **Transforms are named by frames**: ``b_from_a`` is a 4x4 matrix mapping homogeneous
  points in frame ``a`` to frame ``b`` (``x_b = b_from_a @ x_a``). ``world_from_cam`` is the
  camera-to-world pose that TUM and KITTI odometry files store. ``cam1_from_cam0`` maps
  points of the first camera of a pair into the second.
* **The paper's normalised intrinsics** (SfM-Net, eq. 1): ``X = d / f * (x / w - cx, y / h -
  cy, f)``, with x, y pixel coordinates (integer centres), so ``cx_n = cx / w``, ``cy_n = cy /
  h``, ``fx_n = fx / w`` and ``fy_n = fy / h``. The paper writes one ``f``; it is exact only
  when ``fx / w == fy / h``, so we keep both, and ``from_normalized`` takes one f for both
  axes when given one. Defaults when intrinsics are unknown: (0.5, 0.5, 1.0).
"""
from __future__ import annotations

import enum
from collections.abc import Callable, Iterator, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

# The paper's defaults when a dataset gives no intrinsics (normalised units).
PAPER_DEFAULT_CX = 0.5
PAPER_DEFAULT_CY = 0.5
PAPER_DEFAULT_F = 1.0


def _check_se3(name: str, mat: Any) -> np.ndarray:
    arr = np.asarray(mat, dtype=np.float64)
    if arr.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if not np.allclose(arr[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{name} last row must be [0, 0, 0, 1], got {arr[3]}")
    return arr


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (integer pixel centres), with the image size.

    ``distortion`` holds OpenCV-order coefficients (k1, k2, p1, p2, k3) for datasets that
    publish them (TUM freiburg1/2); images are used as stored (distorted), and each method
    states what it does with the coefficients (:mod:`sfmbench.geometry.distortion` projects
    and undistorts with them).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    distortion: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"Intrinsics.{name} must be a positive finite number, got {value}")
        for name in ("cx", "cy"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"Intrinsics.{name} must be finite")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")

    @property
    def matrix(self) -> np.ndarray:
        """3x3 calibration matrix K (float64, pixels)."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @classmethod
    def from_matrix(cls, K: Any, width: int, height: int, distortion: tuple[float, ...] = ()) -> "Intrinsics":
        """From a 3x3 (or the left 3x3 of a 3x4 projection) matrix in pixels."""
        K = np.asarray(K, dtype=np.float64)
        if K.shape not in ((3, 3), (3, 4)):
            raise ValueError(f"K must be 3x3 or 3x4, got {K.shape}")
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height), tuple(distortion))

    def to_normalized(self) -> tuple[float, float, float, float]:
        """The paper's normalised form ``(cx_n, cy_n, fx_n, fy_n)`` = (cx/w, cy/h, fx/w, fy/h)."""
        w, h = float(self.width), float(self.height)
        return self.cx / w, self.cy / h, self.fx / w, self.fy / h

    @classmethod
    def from_normalized(
        cls,
        cx: float = PAPER_DEFAULT_CX,
        cy: float = PAPER_DEFAULT_CY,
        f: float = PAPER_DEFAULT_F,
        *,
        width: int,
        height: int,
        fy: float | None = None,
    ) -> "Intrinsics":
        """Inverse of :meth:`to_normalized`. ``f`` is fx_n; ``fy`` defaults to ``f`` (the paper's single f)."""
        fy_n = f if fy is None else fy
        return cls(f * width, fy_n * height, cx * width, cy * height, int(width), int(height))

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """Intrinsics of the same camera for an image resized to ``width`` x ``height``.

        With integer pixel centres the principal point maps as ``(c + 0.5) * s - 0.5``.
        """
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
            int(width), int(height), self.distortion,
        )

    def to_colmap_principal_point(self) -> tuple[float, float]:
        """Principal point in COLMAP's convention (pixel centres at +0.5)."""
        return self.cx + 0.5, self.cy + 0.5

    @classmethod
    def from_colmap(cls, fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> "Intrinsics":
        """From COLMAP PINHOLE parameters (pixel centres at +0.5)."""
        return cls(fx, fy, cx - 0.5, cy - 0.5, int(width), int(height))


@dataclass(frozen=True, eq=False)
class Frame:
    """One image with whatever ground truth the dataset has.

    Shapes: ``image`` HxWx3 uint8 (RGB) or float32 in [0, 1]; ``depth`` HxW float32 metres
    (camera z; 0 or NaN = invalid); ``world_from_cam`` 4x4 float64; ``instance_mask`` HxW
    int32 (0 = static background, k > 0 = moving object k, -1 = not labelled);
    ``flow`` HxWx2 float32 pixels from this frame to the next (NaN = invalid).
    """

    image: np.ndarray
    name: str
    timestamp: float | None = None
    depth: np.ndarray | None = None
    world_from_cam: np.ndarray | None = None
    instance_mask: np.ndarray | None = None
    flow: np.ndarray | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"Frame {self.name!r}: image must be HxWx3, got {getattr(img, 'shape', type(img))}")
        h, w = img.shape[:2]
        for attr, extra in (("depth", ()), ("instance_mask", ()), ("flow", (2,))):
            arr = getattr(self, attr)
            if arr is not None and tuple(arr.shape) != (h, w, *extra):
                raise ValueError(f"Frame {self.name!r}: {attr} must have shape {(h, w, *extra)}, got {arr.shape}")
        if self.world_from_cam is not None:
            object.__setattr__(self, "world_from_cam", _check_se3(f"Frame {self.name!r} world_from_cam", self.world_from_cam))

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    def with_(self, **changes: Any) -> "Frame":
        """A copy with some fields replaced (frames are frozen)."""
        return replace(self, **changes)


class LazyFrames(SequenceABC):
    """A read-only list of frames loaded on access (a KITTI drive does not fit in memory).

    ``loaders[i]()`` returns frame ``i``; nothing is cached, so memory stays flat.
    ``files[i]`` (optional) maps a role (``sfmbench.data.preflight.Role`` values: ``"image"``,
    ``"depth_png16"``, ...) to the file frame ``i`` reads for it, so that the files can be
    checked before anything is decoded (``sfmbench.data.preflight``).
    """

    def __init__(self, loaders: SequenceABC[Callable[[], Frame]], names: SequenceABC[str] | None = None,
                 files: SequenceABC[Mapping[str, Any]] | None = None):
        self._loaders = list(loaders)
        self._names = list(names) if names is not None else None
        self._files = [dict(f) for f in files] if files is not None else None
        if self._files is not None and len(self._files) != len(self._loaders):
            raise ValueError(f"LazyFrames: {len(self._files)} file maps for {len(self._loaders)} frames")

    def __len__(self) -> int:
        return len(self._loaders)

    def __getitem__(self, index):  # type: ignore[override]
        if isinstance(index, slice):
            idx = range(*index.indices(len(self)))
            names = [self._names[i] for i in idx] if self._names is not None else None
            files = [self._files[i] for i in idx] if self._files is not None else None
            return LazyFrames([self._loaders[i] for i in idx], names, files)
        return self._loaders[index]()

    def __iter__(self) -> Iterator[Frame]:
        for load in self._loaders:
            yield load()

    @property
    def names(self) -> list[str] | None:
        """Frame names without loading images, where the loader knows them."""
        return list(self._names) if self._names is not None else None

    @property
    def files(self) -> list[dict[str, Any]] | None:
        """Per frame, role -> file path, where the loader gave them (nothing is read)."""
        return [dict(f) for f in self._files] if self._files is not None else None


@dataclass(frozen=True, eq=False)
class Sequence:
    """An ordered set of frames from one camera, with optional stereo partner.

    ``right_frames`` (same length as ``frames``) are the stereo partner's images; the right
    camera sits at +``baseline_m`` along the left camera's x axis, so
    ``right_from_left = [[I, (-baseline_m, 0, 0)], [0, 1]]``. ``dataset`` names the loader
    format (``kitti_raw``, ``tum_rgbd``, ...), ``meta`` holds format-specific facts (drive,
    date, split, source files).
    """

    name: str
    intrinsics: Intrinsics
    frames: SequenceABC[Frame]
    dataset: str = ""
    right_frames: SequenceABC[Frame] | None = None
    baseline_m: float | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.right_frames is not None and len(self.right_frames) != len(self.frames):
            raise ValueError(
                f"Sequence {self.name!r}: {len(self.right_frames)} right frames for {len(self.frames)} left frames"
            )
        if self.baseline_m is not None and not (np.isfinite(self.baseline_m) and self.baseline_m > 0):
            raise ValueError(f"Sequence {self.name!r}: baseline_m must be positive, got {self.baseline_m}")

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def right_from_left(self) -> np.ndarray | None:
        """4x4 transform from the left to the right camera, or None without a stereo partner."""
        if self.baseline_m is None:
            return None
        out = np.eye(4)
        out[0, 3] = -self.baseline_m
        return out


class Capability(str, enum.Enum):
    """What a method can predict; a suite asks only for what it scores."""

    DEPTH = "depth"
    POSE = "pose"
    MASKS = "masks"
    FLOW = "flow"


class Supervision(str, enum.Enum):
    """Which ground truth a method may use while fitting."""

    NONE = "none"          # self-supervised (images only)
    STEREO = "stereo"      # the known stereo baseline
    DEPTH = "depth"        # depth maps (e.g. Kinect)
    EGOMOTION = "egomotion"  # camera poses
    FLOW = "flow"          # optical flow
    MASKS = "masks"        # moving-object instance masks
    UNKNOWN = "unknown"    # results read from files made elsewhere: what trained them is not known here


@dataclass(frozen=True, eq=False)
class Prediction:
    """A method's output for frame ``i`` of a sequence (and the pair ``i -> i+1``).

    Shapes: ``depth`` HxW float32 metres (camera z of frame i; 0/NaN = no estimate, as sparse
    methods give); ``cam1_from_cam0`` 4x4 (frame i's camera to frame i+1's; None for the last
    frame or when not estimated); ``masks`` KxHxW float32 in [0, 1] (motion masks of the pair);
    ``flow`` HxWx2 float32 pixels from frame i to frame i+1. ``info`` carries flags such as
    ``{"degenerate": True}`` or the scale protocol that was applied.
    """

    depth: np.ndarray | None = None
    cam1_from_cam0: np.ndarray | None = None
    masks: np.ndarray | None = None
    flow: np.ndarray | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.depth is not None and np.asarray(self.depth).ndim != 2:
            raise ValueError(f"Prediction.depth must be HxW, got shape {np.asarray(self.depth).shape}")
        if self.masks is not None and np.asarray(self.masks).ndim != 3:
            raise ValueError(f"Prediction.masks must be KxHxW, got shape {np.asarray(self.masks).shape}")
        if self.flow is not None:
            f = np.asarray(self.flow)
            if f.ndim != 3 or f.shape[2] != 2:
                raise ValueError(f"Prediction.flow must be HxWx2, got shape {f.shape}")
        if self.cam1_from_cam0 is not None:
            object.__setattr__(self, "cam1_from_cam0", _check_se3("Prediction.cam1_from_cam0", self.cam1_from_cam0))
