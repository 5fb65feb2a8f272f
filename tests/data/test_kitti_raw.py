"""KITTI raw loader: the real tiny sample, tiny drives written here, and the Velodyne projection."""
from __future__ import annotations

import calendar
from datetime import datetime

import numpy as np
import pytest

from sfmbench.data import check_dataset, load_dataset
from sfmbench.data.kitti_velodyne import project_velodyne
from sfmbench.errors import DatasetError
from sfmbench.geometry.transforms import axis_angle_to_rotmat

import sfmbench_test_data_fixtures as fx  # registered by tests/conftest.py


DRIVE = "2011_09_26_drive_0023_sync"


# --- the real sample ----------------------------------------------------------------------

def test_real_sample_loads_seven_stereo_frames_with_lidar_depth(kitti_raw_tiny):
    seqs = load_dataset("kitti_raw", kitti_raw_tiny)
    assert [s.name for s in seqs] == [DRIVE]
    seq = seqs[0]
    assert len(seq) == 7 and len(seq.right_frames) == 7
    assert seq.meta["date"] == "2011_09_26" and seq.meta["drive"] == "0023"
    K = seq.intrinsics
    assert (K.width, K.height) == (1242, 375)
    assert K.fx == pytest.approx(721.5377) and K.fy == pytest.approx(721.5377)
    assert (K.cx, K.cy) == pytest.approx((609.5593, 172.854))
    # Hand computation from the file's P_rect_02 / P_rect_03 x-offsets.
    assert seq.baseline_m == pytest.approx(4.485728e01 / 7.215377e02 + 3.395242e02 / 7.215377e02, rel=1e-9)
    assert 0.52 < seq.baseline_m < 0.55

    drive_dir = kitti_raw_tiny / "2011_09_26" / DRIVE
    for i, frame in enumerate(seq.frames):
        assert frame.name == f"{i:010d}"
        assert frame.image.shape == (375, 1242, 3) and frame.image.dtype == np.uint8
        with np.load(drive_dir / "proj_depth" / "velodyne" / "image_02" / f"{i:010d}.npz") as data:
            expected = data["velodyne_depth"]
        np.testing.assert_array_equal(frame.depth, expected)
        valid = frame.depth > 0
        assert 15_000 < valid.sum() < 25_000  # ~19k LiDAR returns a frame
        assert frame.depth[valid].min() > 1.0 and frame.depth[valid].max() < 100.0
    right = seq.right_frames[2]
    assert right.depth is not None and 15_000 < (right.depth > 0).sum() < 25_000


def test_real_sample_timestamps_from_timestamps_txt(kitti_raw_tiny):
    seq = load_dataset("kitti_raw", kitti_raw_tiny)[0]
    first_line = (kitti_raw_tiny / "2011_09_26" / DRIVE / "image_02" / "timestamps.txt").read_text().splitlines()[0]
    assert first_line == "2011-09-26 13:17:59.287203584"
    whole = calendar.timegm(datetime(2011, 9, 26, 13, 17, 59).timetuple())
    assert seq.frames[0].timestamp == pytest.approx(whole + 0.287203584, abs=1e-6)
    assert seq.frames[1].timestamp - seq.frames[0].timestamp == pytest.approx(0.103764480, abs=1e-6)


def test_real_sample_pair_list_split(kitti_raw_tiny):
    split = kitti_raw_tiny / "kitti_tiny.txt"
    seq = load_dataset("kitti_raw", kitti_raw_tiny, split=split)[0]
    assert seq.frames.names == [f"{i:010d}" for i in range(1, 6)]
    seq = load_dataset("kitti_raw", kitti_raw_tiny, split=split, with_next=True)[0]
    assert seq.meta["frame_indices"] == [1, 2, 3, 4, 5, 6]
    assert seq.meta["split_frame_indices"] == [1, 2, 3, 4, 5]
    seq = load_dataset("kitti_raw", kitti_raw_tiny, split=split, with_next=True, with_prev=True)[0]
    assert seq.meta["frame_indices"] == [0, 1, 2, 3, 4, 5, 6]
    assert seq.meta["split_frame_indices"] == [1, 2, 3, 4, 5]


def test_real_sample_check_passes(kitti_raw_tiny):
    report = check_dataset("kitti_raw", kitti_raw_tiny)
    assert report.ok, report.problems
    assert "7 frame" in report.summary and "721.5377" in report.summary


# --- tiny drives written here ---------------------------------------------------------------

def _depth_maps(n, seed=0):
    rng = np.random.default_rng(seed)
    maps = []
    for _ in range(n):
        d = np.round(rng.uniform(1.0, 80.0, size=(fx.HEIGHT, fx.WIDTH)) * 256) / 256  # exact in /256
        d[rng.random(d.shape) < 0.5] = 0.0
        maps.append(d)
    return maps


def test_depth_png_is_value_over_256_and_zero_invalid(tmp_path):
    maps = _depth_maps(2)
    fx.write_kitti_raw(tmp_path, 2, depths={"velodyne_png": maps})
    seq = load_dataset("kitti_raw", tmp_path)[0]
    assert seq.meta["depth_source"] == "proj_velodyne"
    for frame, expected in zip(seq.frames, maps):
        np.testing.assert_array_equal(frame.depth, expected.astype(np.float32))
    assert seq.baseline_m == pytest.approx(fx.BASELINE)
    assert seq.intrinsics.fx == fx.FX and (seq.intrinsics.cx, seq.intrinsics.cy) == (fx.CX, fx.CY)


def test_depth_source_choice_and_missing_frames(tmp_path):
    velo, gt = _depth_maps(3, 1), _depth_maps(3, 2)
    drive = fx.write_kitti_raw(tmp_path, 3, depths={"velodyne_npz": velo, "groundtruth": gt})
    (drive / "proj_depth" / "groundtruth" / "image_02" / f"{0:010d}.png").unlink()  # annotated maps skip frames
    auto = load_dataset("kitti_raw", tmp_path)[0]
    np.testing.assert_array_equal(auto.frames[1].depth, velo[1].astype(np.float32))
    chosen = load_dataset("kitti_raw", tmp_path, depth_source="groundtruth")[0]
    assert chosen.meta["depth_source"] == "proj_groundtruth"
    assert chosen.frames[0].depth is None
    np.testing.assert_array_equal(chosen.frames[2].depth, gt[2].astype(np.float32))
    assert load_dataset("kitti_raw", tmp_path, depth_source="none")[0].frames[0].depth is None
    with pytest.raises(DatasetError, match="depth_source must be one of"):
        load_dataset("kitti_raw", tmp_path, depth_source="lidar")


def test_timestamps_by_frame_index_and_eigen_split(tmp_path):
    fx.write_kitti_raw(tmp_path, 4, first_index=3)
    split = tmp_path / "splits" / "test.txt"
    split.parent.mkdir()
    split.write_text("2011_09_26/2011_09_26_drive_0001_sync 5 l\n2011_09_26/2011_09_26_drive_0001_sync 3 r\n")
    seq = load_dataset("kitti_raw", tmp_path, split="test")[0]
    assert seq.frames.names == ["0000000003", "0000000005"]
    assert [f.meta["side"] for f in seq.frames] == ["r", "l"]
    t3, t5 = (f.timestamp for f in seq.frames)
    assert t5 - t3 == pytest.approx(2 * fx.TIMESTAMP_STEP_S, abs=1e-6)
    seq = load_dataset("kitti_raw", tmp_path, split=split, with_next=True)[0]
    assert seq.meta["frame_indices"] == [3, 4, 5, 6]


def test_split_naming_an_unknown_drive_or_frame_names_the_line(tmp_path):
    fx.write_kitti_raw(tmp_path, 2)
    split = tmp_path / "bad.txt"
    split.write_text("2011_09_26_drive_0001_sync 0\n2011_09_26/2011_09_26_drive_0099_sync 0 l\n")
    with pytest.raises(DatasetError, match=r"bad\.txt:2: drive '2011_09_26_drive_0099_sync' not found"):
        load_dataset("kitti_raw", tmp_path, split=split)
    split.write_text("2011_09_26_drive_0001_sync 7\n")
    with pytest.raises(DatasetError, match=r"bad\.txt:1: frame 7 not in"):
        load_dataset("kitti_raw", tmp_path, split=split)


@pytest.mark.parametrize("line", ["/data/2011_09_26/2011_09_26_drive_0001_sync 0",
                                  "../2011_09_26/2011_09_26_drive_0001_sync 0 l",
                                  "2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000000.png "
                                  "../../x/image_03/data/0000000000.png"])
def test_split_naming_a_path_outside_the_dataset_is_refused_at_its_line(tmp_path, line):
    fx.write_kitti_raw(tmp_path, 2)
    split = tmp_path / "bad.txt"
    split.write_text(f"2011_09_26_drive_0001_sync 1\n{line}\n")
    with pytest.raises(DatasetError, match=r"bad\.txt:2: '[^']+' is outside the dataset \(an absolute path or '\.\.'\)"):
        load_dataset("kitti_raw", tmp_path, split=split)


# --- Velodyne projection --------------------------------------------------------------------

R_RECT = axis_angle_to_rotmat(np.array([0.0, np.deg2rad(2.0), 0.0]))
CAM0_FROM_VELO = np.eye(4)
CAM0_FROM_VELO[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]  # LiDAR x forward, y left, z up
CAM0_FROM_VELO[:3, 3] = [0.1, -0.2, -0.3]


def _velo_from_cam2(points_cam2):
    """Invert the devkit chain by hand: X2 = R_rect X0 + t2, X0 = R X_velo + T."""
    rect0 = np.asarray(points_cam2, float) - fx.T2
    cam0 = rect0 @ R_RECT  # R_rect^T applied to row vectors
    return (cam0 - CAM0_FROM_VELO[:3, 3]) @ CAM0_FROM_VELO[:3, :3]


def _cam2_point(u, v, z):
    return [(u - fx.CX) * z / fx.FX, (v - fx.CY) * z / fx.FX, z]


HAND_POINTS = [
    (_cam2_point(5, 7, 10.0), (7, 5, 10.0)),       # lands on (row 7, col 5) at z 10
    (_cam2_point(30, 20, 4.0), (20, 30, 4.0)),     # nearer of two on one pixel wins
    (_cam2_point(30, 20, 8.0), None),
    (_cam2_point(12.4, 3.6, 6.0), (4, 12, 6.0)),   # rounds to the nearest pixel centre
    (_cam2_point(50, 5, 5.0), None),               # right of the image
    ([0.1, 0.1, -5.0], None),                      # behind the camera
    (_cam2_point(-0.6, 29.4, 3.0), None),          # u rounds to -1: outside
]


def _expected_depth():
    expected = np.zeros((fx.HEIGHT, fx.WIDTH), np.float32)
    for _, hit in HAND_POINTS:
        if hit is not None:
            expected[hit[0], hit[1]] = hit[2]
    return expected


def test_velodyne_projection_hand_placed_points():
    velo = _velo_from_cam2([p for p, _ in HAND_POINTS])
    depth = project_velodyne(velo, fx.projection(fx.T2), R_RECT, CAM0_FROM_VELO, fx.WIDTH, fx.HEIGHT)
    np.testing.assert_allclose(depth, _expected_depth(), atol=1e-5)
    assert (depth > 0).sum() == 3


def test_velodyne_bin_through_the_loader(tmp_path):
    velo = _velo_from_cam2([p for p, _ in HAND_POINTS])
    scan = np.concatenate([velo, np.full((len(velo), 1), 0.5)], axis=1)  # reflectance column
    fx.write_kitti_raw(tmp_path, 1, R_rect_00=R_RECT, cam0_from_velo=CAM0_FROM_VELO, velodyne=[scan])
    seq = load_dataset("kitti_raw", tmp_path, depth_source="velodyne")[0]
    assert seq.meta["depth_source"] == "velodyne_points"
    np.testing.assert_allclose(seq.frames[0].depth, _expected_depth(), atol=1e-5)
    # The right camera (P_rect_03) sees each point at u - fx * B / z with z unchanged; the
    # pair that shared a pixel separates and the point right of the left image comes in.
    right = seq.right_frames[0].depth
    shift = lambda z: fx.FX * fx.BASELINE / z  # noqa: E731
    assert 5 - shift(10.0) == pytest.approx(-0.4)          # rounds to column 0
    assert right[7, 0] == pytest.approx(10.0)
    assert right[20, 23] == pytest.approx(8.0)              # 30 - 6.75
    assert right[4, 3] == pytest.approx(6.0)                # 12.4 - 9
    assert right[5, 39] == pytest.approx(5.0)               # 50 - 10.8
    assert right[20, 16:18].max() == pytest.approx(4.0)     # 30 - 13.5: on a pixel border
    assert (right > 0).sum() == 5


def test_velodyne_bin_of_wrong_size(tmp_path):
    drive = fx.write_kitti_raw(tmp_path, 1, velodyne=[np.zeros((3, 4))])
    path = drive / "velodyne_points" / "data" / f"{0:010d}.bin"
    path.write_bytes(path.read_bytes()[:-3])
    seq = load_dataset("kitti_raw", tmp_path)[0]
    with pytest.raises(DatasetError, match=r"0000000000\.bin: 45 bytes is not a whole number of Velodyne points"):
        seq.frames[0]


# --- oxts poses --------------------------------------------------------------------------

def _oxts_line(lat, lon, alt, roll=0.0, pitch=0.0, yaw=0.0):
    return " ".join(f"{v:.12f}" for v in [lat, lon, alt, roll, pitch, yaw] + [0.0] * 24) + "\n"


def test_oxts_poses_hand_worked(tmp_path):
    """IMU x forward, y left, z up; yaw 0 faces east. One metre east = one metre forward (+z of camera 2)."""
    drive = fx.write_kitti_raw(tmp_path, 3, cam0_from_velo=CAM0_FROM_VELO)
    (drive.parent / "calib_imu_to_velo.txt").write_text("R: 1 0 0 0 1 0 0 0 1\nT: 0 0 0\n")
    lat0, lon0 = 49.0, 8.4
    scale = np.cos(np.deg2rad(lat0))
    one_metre_east = 180.0 / (np.pi * 6378137.0 * scale)
    yaw = np.deg2rad(10.0)  # counter-clockwise seen from above: a left turn
    oxts = drive / "oxts" / "data"
    oxts.mkdir(parents=True)
    (oxts / f"{0:010d}.txt").write_text(_oxts_line(lat0, lon0, 100.0))
    (oxts / f"{1:010d}.txt").write_text(_oxts_line(lat0, lon0 + one_metre_east, 100.0))
    (oxts / f"{2:010d}.txt").write_text(_oxts_line(lat0, lon0 + one_metre_east, 100.5, yaw=yaw))
    seq = load_dataset("kitti_raw", tmp_path)[0]
    assert seq.meta["has_poses"]
    f0, f1, f2 = seq.frames
    np.testing.assert_allclose(f0.world_from_cam, np.eye(4), atol=1e-9)
    # Camera axes = IMU axes permuted (CAM0_FROM_VELO, identity rectification) and camera 2
    # 6 cm left of camera 0, so pure translation moves camera 2 by (0, 0, 1).
    np.testing.assert_allclose(f1.world_from_cam[:3, 3], [0.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(f1.world_from_cam[:3, :3], np.eye(3), atol=1e-9)
    # Rising 0.5 m moves the camera up: -y.  A left turn swings the forward axis to -x.
    forward = f2.world_from_cam[:3, 2]
    np.testing.assert_allclose(forward, [-np.sin(yaw), 0.0, np.cos(yaw)], atol=1e-9)
    # The IMU turns about its own origin, so camera 2 swings on its lever arm. Camera-2 centre
    # in IMU coordinates: x_cam2 = P x_imu + T + t2 = 0  =>  c = -P^T (T + t2).
    P, T = CAM0_FROM_VELO[:3, :3], CAM0_FROM_VELO[:3, 3]
    centre_imu = -P.T @ (T + fx.T2)
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    centre_world_imu = np.array([1.0, 0.0, 0.5]) + Rz @ centre_imu   # 1 m east, 0.5 m up
    expected = P @ centre_world_imu + T + fx.T2                       # in camera 2 at frame 0
    np.testing.assert_allclose(f2.world_from_cam[:3, 3], expected, atol=1e-6)
    assert expected[1] == pytest.approx(-0.5)                          # up is -y
    R = f2.world_from_cam[:3, :3]
    # The right camera's pose is the left one moved by the baseline along its x axis.
    np.testing.assert_allclose(seq.right_frames[2].world_from_cam[:3, 3], f2.world_from_cam[:3, 3] + R[:, 0] * fx.BASELINE, atol=1e-9)
    assert load_dataset("kitti_raw", tmp_path, poses="none")[0].frames[1].world_from_cam is None


def test_real_sample_oxts_motion_matches_the_recorded_speed(kitti_raw_tiny):
    seq = load_dataset("kitti_raw", kitti_raw_tiny)[0]
    oxts = kitti_raw_tiny / "2011_09_26" / DRIVE / "oxts"
    stamps = [float(line.split(":")[-1]) for line in (oxts / "timestamps.txt").read_text().splitlines()[:7]]
    speeds = [float((oxts / "data" / f"{i:010d}.txt").read_text().split()[8]) for i in range(7)]  # vf, m/s
    travelled = sum(0.5 * (speeds[i] + speeds[i + 1]) * (stamps[i + 1] - stamps[i]) for i in range(6))
    f0, f6 = seq.frames[0], seq.frames[6]
    np.testing.assert_allclose(f0.world_from_cam, np.eye(4), atol=1e-9)
    moved = f6.world_from_cam[:3, 3]
    assert np.linalg.norm(moved) == pytest.approx(travelled, rel=0.05)   # 5.63 m vs 5.48 m integrated
    assert moved[2] > 0.99 * np.linalg.norm(moved)                        # forward along camera z


def test_images_smaller_than_S_rect_scale_the_projection(tmp_path):
    """Images stored at half the calibrated size: K and the Velodyne projection follow them."""
    half_w, half_h = fx.WIDTH // 2, fx.HEIGHT // 2
    velo = np.concatenate([_velo_from_cam2([_cam2_point(30, 20, 4.0)]), [[0.5]]], axis=1)  # full-size pixel (30, 20)
    drive = fx.write_kitti_raw(tmp_path, 1, R_rect_00=R_RECT, cam0_from_velo=CAM0_FROM_VELO, velodyne=[velo])
    for cam in ("image_02", "image_03"):
        path = drive / cam / "data" / f"{0:010d}.png"
        fx.write_rgb(path, fx.image(0, half_w, half_h))
    seq = load_dataset("kitti_raw", tmp_path)[0]
    K = seq.intrinsics
    assert (K.width, K.height) == (half_w, half_h) and seq.meta["calib_image_size"] == (fx.WIDTH, fx.HEIGHT)
    assert (K.fx, K.cx, K.cy) == pytest.approx((fx.FX / 2, (fx.CX + 0.5) / 2 - 0.5, (fx.CY + 0.5) / 2 - 0.5))
    depth = seq.frames[0].depth
    # (30, 20) full size -> (15.25, 9.75) half size -> nearest centre (15, 10).
    assert depth.shape == (half_h, half_w) and depth[10, 15] == pytest.approx(4.0) and (depth > 0).sum() == 1
    assert seq.baseline_m == pytest.approx(fx.BASELINE)


def test_missing_oxts_packet_or_short_timestamps_are_refused_naming_the_file(tmp_path):
    # a missing packet would move the pose origin (the first packet's camera) without a word,
    # and a short timestamps.txt would leave the later frames without a time
    drive = fx.write_kitti_raw(tmp_path, 3, cam0_from_velo=CAM0_FROM_VELO)
    (drive.parent / "calib_imu_to_velo.txt").write_text("R: 1 0 0 0 1 0 0 0 1\nT: 0 0 0\n")
    oxts = drive / "oxts" / "data"
    oxts.mkdir(parents=True)
    for i in (1, 2):
        (oxts / f"{i:010d}.txt").write_text(_oxts_line(49.0, 8.4 + 1e-5 * i, 100.0))
    with pytest.raises(DatasetError, match=r"0000000000\.txt: no oxts packet for 1 of the 3 image_02 frames.*poses='none'"):
        load_dataset("kitti_raw", tmp_path)
    assert load_dataset("kitti_raw", tmp_path, poses="none")[0].frames[0].world_from_cam is None
    stamps = drive / "image_02" / "timestamps.txt"
    stamps.write_text("\n".join(stamps.read_text().splitlines()[:2]) + "\n")
    with pytest.raises(DatasetError, match=r"timestamps\.txt: 2 timestamps, but frame 0000000002\.png needs line 3"):
        load_dataset("kitti_raw", tmp_path, poses="none")


def test_real_sample_without_oxts_or_timestamps_loads_and_says_what_it_lacks(kitti_raw_tiny, tmp_path):
    """A common partial download: images, calibration and depth, no oxts/ and no timestamps."""
    import shutil

    from sfmbench.data import dataset_notes

    root = tmp_path / "raw"
    shutil.copytree(kitti_raw_tiny / "2011_09_26", root / "2011_09_26",
                    ignore=shutil.ignore_patterns("oxts", "timestamps.txt"))
    seq, = load_dataset("kitti_raw", root)
    full, = load_dataset("kitti_raw", kitti_raw_tiny)
    assert len(seq) == len(full) == 7 and seq.meta["has_poses"] is False
    frame = seq.frames[3]
    assert frame.world_from_cam is None and frame.timestamp is None
    np.testing.assert_array_equal(frame.depth, full.frames[3].depth)
    notes = dataset_notes([seq])
    assert notes[0].startswith("no camera poses (oxts/data or its calibration files absent)")
    assert notes[1] == "no frame timestamps (image_02/timestamps.txt absent)"
    assert check_dataset("kitti_raw", root).ok
    assert dataset_notes(load_dataset("kitti_raw", kitti_raw_tiny, poses="none")) == [
        "camera poses not loaded (poses='none')"]
