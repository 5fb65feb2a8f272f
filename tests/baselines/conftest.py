"""Fixtures for the baseline tests: the real KITTI raw tiny sample and small analytic scenes.

``box_room``: a ray-cast textured box room (exact depth, exact poses, optional moving
sphere with its instance mask) rendered here in a few lines, so the baselines are tested
against ground truth that does not depend on the scene generator's code.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sfmbench.geometry.distortion import undistort_normalized
from sfmbench.geometry.transforms import axis_angle_to_rotmat, make_se3
from sfmbench.types import Frame, Intrinsics, Sequence

KITTI_DRIVE = "2011_09_26/2011_09_26_drive_0023_sync"
KITTI_N_FRAMES = 7

# Box room, metres, camera frame convention (x right, y down, z forward) in the world too.
ROOM_HALF_WIDTH = 3.0
ROOM_FLOOR_Y = 1.5
ROOM_CEILING_Y = -1.5
ROOM_BACK_Z = 9.0
ROOM_FRONT_Z = -3.0
NOISE_LATTICE = 64          # lattice cells of the solid noise (periodic)
NOISE_OCTAVES = 5
NOISE_BASE_FREQ = 3.0       # lattice cells per metre of the first octave
NOISE_CONTRAST = 3.0        # stretch of the noise about mid-grey


def _solid_noise(points: np.ndarray, seed: int) -> np.ndarray:
    """Multi-octave trilinear value noise in [0, 1] at Nx3 points (metres); a fixed function of seed."""
    from scipy.ndimage import map_coordinates

    rng = np.random.default_rng(seed)
    lattice = rng.random((NOISE_LATTICE,) * 3)
    out = np.zeros(len(points))
    amp_total = 0.0
    for k in range(NOISE_OCTAVES):
        freq, amp = NOISE_BASE_FREQ * 2**k, 0.5**k
        coords = (points * freq).T + 17.0 * k
        out += amp * map_coordinates(lattice, coords, order=1, mode="grid-wrap")
        amp_total += amp
    return out / amp_total


def _ray_box_room(origins, dirs):
    """Distance along each ray to the room's walls from inside (N)."""
    best = np.full(len(dirs), np.inf)
    for axis, lo, hi in ((0, -ROOM_HALF_WIDTH, ROOM_HALF_WIDTH), (1, ROOM_CEILING_Y, ROOM_FLOOR_Y), (2, ROOM_FRONT_Z, ROOM_BACK_Z)):
        d = dirs[:, axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            for bound in (lo, hi):
                s = (bound - origins[:, axis]) / d
                best = np.where((s > 1e-9) & (s < best), s, best)
    return best


def render(world_from_cam: np.ndarray, K: np.ndarray, size: tuple[int, int], sphere=None, seed: int = 0,
           distortion: tuple[float, ...] = ()):
    """Render one view: (HxWx3 uint8 image, HxW float32 depth, HxW int32 instance mask).

    ``sphere`` = (world_from_obj 4x4, radius): a textured sphere whose texture moves with it.
    ``distortion`` (OpenCV k1, k2, p1, p2[, k3]): render the image a lens with that distortion
    stores (each pixel's ray is its undistorted normalised coordinate); depth stays camera z.
    """
    h, w = size
    v, u = np.meshgrid(np.arange(h, dtype=np.float64), np.arange(w, dtype=np.float64), indexing="ij")
    rays_c = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1).reshape(-1, 3)
    if distortion:
        rays_c[:, :2] = undistort_normalized(rays_c[:, :2], distortion)
    R, c = world_from_cam[:3, :3], world_from_cam[:3, 3]
    dirs = rays_c @ R.T                       # not normalised: ray parameter s is camera z
    origins = np.broadcast_to(c, dirs.shape)
    s = _ray_box_room(origins, dirs)
    inst = np.zeros(len(dirs), dtype=np.int32)
    if sphere is not None:
        world_from_obj, radius = sphere
        centre = world_from_obj[:3, 3]
        oc = origins - centre
        a = np.sum(dirs * dirs, 1)
        b = 2 * np.sum(oc * dirs, 1)
        cc = np.sum(oc * oc, 1) - radius**2
        disc = b * b - 4 * a * cc
        with np.errstate(invalid="ignore"):
            s_sph = (-b - np.sqrt(disc)) / (2 * a)
        hit = (disc > 0) & (s_sph > 1e-9) & (s_sph < s)
        s = np.where(hit, s_sph, s)
        inst[hit] = 1
    pts = origins + dirs * s[:, None]
    tex = _solid_noise(pts, seed)
    if sphere is not None and inst.any():
        obj = (pts[inst == 1] - world_from_obj[:3, 3]) @ world_from_obj[:3, :3]   # object frame
        tex[inst == 1] = _solid_noise(obj * 3.0, seed + 1)
    grey = np.clip(((tex - 0.5) * NOISE_CONTRAST + 0.5) * 255.0, 0, 255).reshape(h, w)
    img = np.repeat(grey[..., None], 3, axis=2)
    img[..., 0] *= 0.9
    return img.astype(np.uint8), s.reshape(h, w).astype(np.float32), inst.reshape(h, w)


def box_room_sequence(n_frames=5, size=(240, 320), step=(0.08, -0.02, 0.25), rot_deg=(0.4, 1.5, 0.2),
                      sphere_motion=None, seed=0, name="box_room", distortion: tuple[float, ...] = ()) -> Sequence:
    """A camera moving through the box room by a constant relative motion per frame.

    ``sphere_motion`` = (start centre (3,), velocity per frame (3,), radius) adds a moving sphere.
    ``distortion``: images (and depth maps, registered to them) as a lens with these OpenCV
    coefficients stores them; the intrinsics carry the coefficients.
    Frames carry exact depth, world_from_cam and instance_mask.
    """
    h, w = size
    f = 0.9 * w
    intr = Intrinsics(f, f, (w - 1) / 2 + 3.0, (h - 1) / 2 - 2.0, w, h, tuple(distortion))
    step_pose = make_se3(axis_angle_to_rotmat(np.radians(np.asarray(rot_deg, float))), np.asarray(step, float))
    world_from_cam = make_se3(np.eye(3), np.array([0.3, 0.2, -1.5]))
    frames = []
    for i in range(n_frames):
        sphere = None
        if sphere_motion is not None:
            c0, vel, radius = sphere_motion
            sphere = (make_se3(axis_angle_to_rotmat(np.radians([0, 8.0 * i, 0])), np.asarray(c0) + i * np.asarray(vel)), radius)
        img, depth, inst = render(world_from_cam, intr.matrix, size, sphere, seed, distortion)
        frames.append(Frame(image=img, name=f"{i:06d}", depth=depth, world_from_cam=world_from_cam,
                            instance_mask=inst, timestamp=0.1 * i))
        world_from_cam = world_from_cam @ step_pose
    return Sequence(name=name, intrinsics=intr, frames=frames, dataset="test_box_room")


@pytest.fixture(scope="session")
def box_room() -> Sequence:
    return box_room_sequence()


@pytest.fixture(scope="session")
def box_room_moving() -> Sequence:
    """Static camera motion as box_room plus a sphere moving sideways in front of the camera."""
    return box_room_sequence(n_frames=3, sphere_motion=((0.0, 0.2, 2.5), (0.25, 0.0, 0.0), 0.8), name="box_room_moving")


@pytest.fixture(scope="session")
def box_room_seg() -> Sequence:
    """Translating camera, sphere moving up and away (across the epipolar lines, so visible)."""
    return box_room_sequence(n_frames=3, sphere_motion=((0.5, 0.0, 2.5), (0.0, -0.2, 0.1), 0.7), name="box_room_seg")


@pytest.fixture(scope="session")
def box_room_static_camera() -> Sequence:
    """A static camera watching a sphere move sideways and up."""
    return box_room_sequence(n_frames=3, step=(0.0, 0.0, 0.0), rot_deg=(0.0, 0.0, 0.0),
                             sphere_motion=((0.5, 0.0, 2.5), (0.2, -0.1, 0.0), 0.7), name="box_room_static_camera")


#: TUM RGB-D freiburg1's published distortion (k1, k2, p1, p2, k3), for the distorted box room.
FREIBURG1_DISTORTION = (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)


#: The distorted room's motion per frame: larger than box_room's, as the error of ignoring the
#: distortion grows with how far the scene moves across the image between frames.
DISTORTED_STEP_M = (0.15, -0.03, 0.25)
DISTORTED_ROT_DEG = (1.0, 4.0, 0.5)


@pytest.fixture(scope="session")
def box_room_distorted() -> Sequence:
    """3 frames of the box room as a lens with freiburg1's distortion stores them (depth registered)."""
    return box_room_sequence(n_frames=3, step=DISTORTED_STEP_M, rot_deg=DISTORTED_ROT_DEG,
                             distortion=FREIBURG1_DISTORTION, name="box_room_distorted")


@pytest.fixture(scope="session")
def box_room_distorted_slow() -> Sequence:
    """3 frames with box_room's own (smaller) motion through freiburg1's distortion: dense RGB-D
    odometry, which has no wide convergence basin, is tested at this motion."""
    return box_room_sequence(n_frames=3, distortion=FREIBURG1_DISTORTION, name="box_room_distorted_slow")


def _kitti_calib(root: Path) -> dict[str, np.ndarray]:
    out = {}
    for line in (root / "2011_09_26" / "calib_cam_to_cam.txt").read_text().splitlines():
        key, _, value = line.partition(":")
        try:
            out[key] = np.array(value.split(), dtype=np.float64)
        except ValueError:
            pass
    return out


@pytest.fixture(scope="session")
def kitti_sequence(kitti_raw_tiny: Path) -> Sequence:
    """The 7 real KITTI frames (camera 2) with projected LiDAR depth and poses.txt as world_from_cam.

    Read straight from the files (not through the loader, so these tests do not depend on it).
    """
    from sfmbench.io.images import read_rgb

    drive = kitti_raw_tiny / KITTI_DRIVE
    P2 = _kitti_calib(kitti_raw_tiny)["P_rect_02"].reshape(3, 4)
    poses = np.loadtxt(drive / "image_02" / "poses.txt").reshape(-1, 3, 4)
    frames = []
    for i in range(KITTI_N_FRAMES):
        stem = f"{i:010d}"
        img = read_rgb(drive / "image_02" / "data" / f"{stem}.png")
        with np.load(drive / "proj_depth" / "velodyne" / "image_02" / f"{stem}.npz") as z:
            depth = z["velodyne_depth"].astype(np.float32)
        frames.append(Frame(image=img, name=stem, depth=depth, world_from_cam=np.vstack([poses[i], [0, 0, 0, 1]])))
    h, w = frames[0].image.shape[:2]
    return Sequence(name="2011_09_26_drive_0023_sync", intrinsics=Intrinsics.from_matrix(P2, w, h), frames=frames,
                    dataset="kitti_raw")


@pytest.fixture(scope="session")
def kitti_oxts_world_from_cam2(kitti_raw_tiny: Path) -> np.ndarray:
    """7x4x4 world_from_cam2 from the OXTS GPS/IMU packets (KITTI devkit: Mercator, R = Rz Ry Rx).

    cam2_from_imu = T(P_rect_02 x offset) @ R_rect_00 @ cam0_from_velo @ velo_from_imu.
    """
    root = kitti_raw_tiny / "2011_09_26"

    def rigid(path: Path) -> np.ndarray:
        vals = {ln.split(":")[0]: ln.split(":", 1)[1] for ln in path.read_text().splitlines() if ":" in ln}
        return make_se3(np.array(vals["R"].split(), float).reshape(3, 3), np.array(vals["T"].split(), float))

    calib = _kitti_calib(kitti_raw_tiny)
    rect = make_se3(calib["R_rect_00"].reshape(3, 3), np.zeros(3))
    P2 = calib["P_rect_02"].reshape(3, 4)
    offset = make_se3(np.eye(3), np.array([P2[0, 3] / P2[0, 0], 0.0, 0.0]))
    cam2_from_imu = offset @ rect @ rigid(root / "calib_velo_to_cam.txt") @ rigid(root / "calib_imu_to_velo.txt")
    oxts = np.array([np.loadtxt(kitti_raw_tiny / KITTI_DRIVE / "oxts" / "data" / f"{i:010d}.txt")
                     for i in range(KITTI_N_FRAMES)])
    earth_radius = 6378137.0
    scale = np.cos(np.radians(oxts[0, 0]))
    out = []
    for lat, lon, alt, roll, pitch, yaw in oxts[:, :6]:
        R = axis_angle_to_rotmat(np.array([0, 0, yaw])) @ axis_angle_to_rotmat(np.array([0, pitch, 0])) \
            @ axis_angle_to_rotmat(np.array([roll, 0, 0]))
        t = [scale * earth_radius * np.radians(lon), scale * earth_radius * np.log(np.tan(np.pi * (90 + lat) / 360)), alt]
        out.append(make_se3(R, np.array(t)) @ np.linalg.inv(cam2_from_imu))
    return np.array(out)
