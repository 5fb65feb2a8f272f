"""KITTI calibration files: raw ``calib_cam_to_cam.txt`` / ``calib_velo_to_cam.txt``, the
stereo 2012 ``calib/*.txt`` (``P0:`` .. ``P3:``), the stereo 2015 ``calib_cam_to_cam/*.txt``
(same keys as raw) and odometry ``calib.txt`` (``P0:`` .. ``P3:``, ``Tr:``).

All files are ``key: v1 v2 ...`` lines; non-numeric lines (``calib_time: 09-Jan-2012 ...``)
are kept as text. A missing key raises :class:`~sfmbench.errors.DatasetError` naming the
file, the key and how many numbers were expected.

Projection matrices of the rectified cameras have the form ``P_i = K [I | t_i]`` with a
common K (KITTI rectifies all cameras to the same image plane), so the optical centre of
camera i sits at ``-t_i`` in the rectified reference frame (camera 0 rectified) and
``t_i = K^-1 P_i[:, 3]`` is the translation of ``cam_i_from_rect0``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError

CalibDict = dict[str, "np.ndarray | str"]


def read_calib_file(path: str | Path) -> CalibDict:
    """Parse a KITTI ``key: values`` calibration file.

    Returns key -> float64 1-D array for numeric lines, key -> str for others (``calib_time``).
    Lines without a colon and blank lines are ignored; a key given twice is refused at its line.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: calibration file not found")
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read calibration file ({exc})") from exc
    out: CalibDict = {}
    for no, line in enumerate(text.splitlines(), start=1):
        if ":" not in line:
            continue
        key, _, rest = line.partition(":")
        key = key.strip()
        if not key:
            continue
        if key in out:  # which of the two would be meant cannot be known
            raise DatasetError(f"{path}:{no}: key {key!r} appears a second time")
        try:
            out[key] = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            out[key] = rest.strip()
    return out


def require(calib: CalibDict, path: str | Path, key: str, count: int) -> np.ndarray:
    """The numeric values of ``key`` (exactly ``count`` numbers) or a DatasetError naming file and key."""
    value = calib.get(key)
    if value is None:
        raise DatasetError(f"{path}: missing key {key!r} (expected a line '{key}: <{count} numbers>')")
    if isinstance(value, str) or value.shape != (count,):
        got = "text" if isinstance(value, str) else f"{value.size} numbers"
        raise DatasetError(f"{path}: key {key!r} has {got}, expected {count} numbers")
    if not np.all(np.isfinite(value)):
        raise DatasetError(f"{path}: key {key!r} contains NaN or inf")
    return value


def require_projection(calib: CalibDict, path: str | Path, key: str) -> np.ndarray:
    """3x4 projection matrix ``key`` (row-major, 12 numbers) with a positive focal length."""
    P = require(calib, path, key, 12).reshape(3, 4)
    if P[0, 0] <= 0 or P[1, 1] <= 0:
        raise DatasetError(f"{path}: {key} has a non-positive focal length ({P[0, 0]}, {P[1, 1]})")
    return P


def camera_translation(P: np.ndarray) -> np.ndarray:
    """Translation t (3,) of ``cam_from_rect0`` for a rectified ``P = K [I | t]`` (metres): K^-1 P[:, 3]."""
    P = np.asarray(P, dtype=np.float64)
    if P.shape != (3, 4):
        raise ValueError(f"P must be 3x4, got {P.shape}")
    return np.linalg.solve(P[:, :3], P[:, 3])


def stereo_baseline(P_left: np.ndarray, P_right: np.ndarray) -> float:
    """Baseline (metres) between two rectified cameras, KITTI devkit style.

    ``baseline = P_left[0,3]/P_left[0,0] - P_right[0,3]/P_right[0,0]`` (the x offsets of the
    two optical centres; the right camera sits at +baseline along the left camera's x axis).
    """
    P_left = np.asarray(P_left, dtype=np.float64)
    P_right = np.asarray(P_right, dtype=np.float64)
    return float(P_left[0, 3] / P_left[0, 0] - P_right[0, 3] / P_right[0, 0])


def scale_projection(P: np.ndarray, from_size: tuple[int, int], to_size: tuple[int, int]) -> np.ndarray:
    """3x4 projection for images resized from ``from_size`` to ``to_size`` (width, height).

    With integer pixel centres a pixel coordinate maps as ``u' = s (u + 0.5) - 0.5``, so
    ``P' = A P`` with ``A = [[sx, 0, sx/2 - 1/2], [0, sy, sy/2 - 1/2], [0, 0, 1]]`` (the same
    rule as :meth:`sfmbench.types.Intrinsics.scaled`).
    """
    sx, sy = to_size[0] / from_size[0], to_size[1] / from_size[1]
    A = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
    return A @ np.asarray(P, dtype=np.float64)


@dataclass(frozen=True)
class CamToCam:
    """Rectified stereo calibration of cameras 2 (left colour) and 3 (right colour).

    ``P_rect_02``, ``P_rect_03``: 3x4; ``R_rect_00``: 3x3 (rectifying rotation of the
    reference camera 0); ``image_size``: (width, height) from ``S_rect_02`` or None.
    """

    path: Path
    P_rect_02: np.ndarray
    P_rect_03: np.ndarray
    R_rect_00: np.ndarray
    image_size: tuple[int, int] | None

    @property
    def baseline_m(self) -> float:
        return stereo_baseline(self.P_rect_02, self.P_rect_03)

    def projections_for(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """(P_rect_02, P_rect_03) for images of ``width`` x ``height``: as stored when that is the
        ``S_rect_02`` size (or no size is given), else scaled by :func:`scale_projection`."""
        if self.image_size is None or self.image_size == (int(width), int(height)):
            return self.P_rect_02, self.P_rect_03
        to = (int(width), int(height))
        return scale_projection(self.P_rect_02, self.image_size, to), scale_projection(self.P_rect_03, self.image_size, to)


def read_cam_to_cam(path: str | Path, *, need_rect: bool = True) -> CamToCam:
    """Read ``calib_cam_to_cam.txt`` (KITTI raw, and stereo 2015's ``calib_cam_to_cam/*.txt``).

    ``R_rect_00`` is required when ``need_rect`` (Velodyne projection), else identity if absent.
    """
    path = Path(path)
    calib = read_calib_file(path)
    P2 = require_projection(calib, path, "P_rect_02")
    P3 = require_projection(calib, path, "P_rect_03")
    if need_rect or "R_rect_00" in calib:
        R = require(calib, path, "R_rect_00", 9).reshape(3, 3)
    else:
        R = np.eye(3)
    size = None
    if "S_rect_02" in calib:
        s = require(calib, path, "S_rect_02", 2)
        size = (int(round(s[0])), int(round(s[1])))
    return CamToCam(path, P2, P3, R, size)


def read_velo_to_cam(path: str | Path) -> np.ndarray:
    """``calib_velo_to_cam.txt`` (keys ``R``: 9, ``T``: 3) -> 4x4 ``cam0_from_velo`` (unrectified camera 0)."""
    path = Path(path)
    calib = read_calib_file(path)
    R = require(calib, path, "R", 9).reshape(3, 3)
    T = require(calib, path, "T", 3)
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = T
    return out


@dataclass(frozen=True)
class ProjectionCalib:
    """``P0`` .. ``P3`` (3x4 each) and, for odometry, ``Tr`` (4x4 ``cam0_from_velo``) or None."""

    path: Path
    P: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    Tr: np.ndarray | None


def read_projection_calib(path: str | Path) -> ProjectionCalib:
    """Read a ``P0:`` .. ``P3:`` file: KITTI stereo 2012 ``calib/*.txt`` and odometry ``calib.txt``."""
    path = Path(path)
    calib = read_calib_file(path)
    Ps = tuple(require_projection(calib, path, f"P{i}") for i in range(4))
    Tr = None
    if "Tr" in calib:
        Tr = np.eye(4)
        Tr[:3, :] = require(calib, path, "Tr", 12).reshape(3, 4)
    return ProjectionCalib(path, Ps, Tr)  # type: ignore[arg-type]


# --- calibration without the calibration files ------------------------------------------------

#: monodepth's KITTI evaluation (Godard et al., ``evaluation_utils.py``) takes the focal length
#: from the image width, since every KITTI stereo image of one width comes from drives of one
#: recording day, and a nominal 0.54 m baseline. Width -> fx of P_rect_02 (pixels).
MONODEPTH_WIDTH_TO_FOCAL: dict[int, float] = {1242: 721.5377, 1241: 718.856, 1224: 707.0493, 1238: 718.3351}
#: monodepth's nominal stereo baseline (m); each drive's own P_rect_02 / P_rect_03 give a slightly
#: shorter one.
MONODEPTH_BASELINE_M = 0.54
#: The principal point of P_rect_02 of the same recording days (KITTI raw calibration), pixels
#: (cx, cy); monodepth needs none, the methods here do.
KITTI_WIDTH_TO_PRINCIPAL_POINT: dict[int, tuple[float, float]] = {
    1242: (609.5593, 172.854), 1241: (607.1928, 185.2157), 1224: (604.0814, 180.5066), 1238: (600.3891, 181.5122),
}


@dataclass(frozen=True)
class StereoRig:
    """A rectified stereo pair's left projection ``P_left`` (3x4, pixels), its baseline (m) and
    where they came from (``source``: printed in tables and manifests)."""

    P_left: np.ndarray
    baseline_m: float
    source: str


def monodepth_rig(width: int, height: int, where: str = "") -> StereoRig:
    """The rig of a ``width`` x ``height`` KITTI stereo image from monodepth's width table
    (:data:`MONODEPTH_WIDTH_TO_FOCAL`, :data:`MONODEPTH_BASELINE_M`) and the principal point of
    the same drives (:data:`KITTI_WIDTH_TO_PRINCIPAL_POINT`). A width outside the table is a
    DatasetError naming ``where`` (the image) and the known widths."""
    w = int(width)
    if w not in MONODEPTH_WIDTH_TO_FOCAL:
        known = ", ".join(str(k) for k in sorted(MONODEPTH_WIDTH_TO_FOCAL))
        raise DatasetError(f"{where or 'image'}: width {w} px is not in monodepth's KITTI width-to-focal table "
                           f"(known widths: {known}); give the calibration file instead")
    f = MONODEPTH_WIDTH_TO_FOCAL[w]
    cx, cy = KITTI_WIDTH_TO_PRINCIPAL_POINT[w]
    P = np.array([[f, 0.0, cx, 0.0], [0.0, f, cy, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return StereoRig(P, MONODEPTH_BASELINE_M,
                     f"monodepth's width-to-focal table (fx {f} px for width {w}), baseline {MONODEPTH_BASELINE_M} m")


def read_rig_file(path: str | Path, width: int, height: int) -> StereoRig:
    """The colour pair's rig from one calibration file a user gives for every image: a
    ``calib_cam_to_cam.txt`` (keys ``P_rect_02``, ``P_rect_03``; scaled to the image size as
    :meth:`CamToCam.projections_for`) or a ``P0:`` .. ``P3:`` file (``P2``, ``P3``)."""
    path = Path(path)
    calib = read_calib_file(path)
    if "P_rect_02" in calib:
        P_left, P_right = read_cam_to_cam(path, need_rect=False).projections_for(width, height)
    elif "P2" in calib:
        cal = read_projection_calib(path)
        P_left, P_right = cal.P[2], cal.P[3]
    else:
        raise DatasetError(f"{path}: expected a calib_cam_to_cam.txt (P_rect_02, P_rect_03) or a P0..P3 "
                           "calibration file (P2, P3)")
    return StereoRig(P_left, stereo_baseline(P_left, P_right), f"calibration file {path}")


def format_matrix_line(key: str, values: np.ndarray) -> str:
    """``key: v1 v2 ...`` in KITTI's ``%e`` style (for writers and tests)."""
    flat = np.asarray(values, dtype=np.float64).ravel()
    return f"{key}: " + " ".join(f"{v:.12e}" for v in flat)
