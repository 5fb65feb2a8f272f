"""KITTI odometry loader: camera-0 poses converted to camera 2 with the calib.txt offset."""
from __future__ import annotations


import numpy as np
import pytest

from sfmbench.data import load_dataset
from sfmbench.data.kitti_calib import camera_translation
from sfmbench.data.kitti_odometry import cam_from_cam0
from sfmbench.errors import DatasetError
from sfmbench.geometry.transforms import axis_angle_to_rotmat, make_se3, se3_inverse

import sfmbench_test_data_fixtures as fx  # registered by tests/conftest.py




def _poses():
    """world_from_cam0: forward drive with a 5-degree yaw a frame."""
    out = []
    for i in range(4):
        R = axis_angle_to_rotmat(np.array([0.0, np.deg2rad(5.0 * i), 0.0]))
        out.append(make_se3(R, np.array([0.1 * i, 0.0, 1.0 * i])))
    return np.stack(out)


def test_camera_translation_is_K_inverse_of_the_fourth_column():
    t = np.array([0.06, 0.001, 0.002])
    P = fx.projection(t)
    np.testing.assert_allclose(camera_translation(P), t, atol=1e-12)
    # The x-only shortcut P[0,3]/fx is off by cx * tz / fx (here 0.4 mm).
    assert P[0, 3] / P[0, 0] - t[0] == pytest.approx(fx.CX * t[2] / fx.FX)


def test_camera2_poses_from_camera0_poses(tmp_path):
    poses0 = _poses()
    fx.write_kitti_odometry(tmp_path, "04", poses0)
    seq = load_dataset("kitti_odometry", tmp_path)[0]
    assert seq.name == "04" and len(seq) == 4 and seq.meta["camera"] == 2
    assert seq.intrinsics.fx == fx.FX
    for i, frame in enumerate(seq.frames):
        # Camera 2's centre sits at -t2 = (-0.06, 0, 0) in camera 0 (6 cm to its left), same axes.
        centre_in_world = poses0[i][:3, :3] @ (-fx.T2) + poses0[i][:3, 3]
        np.testing.assert_allclose(frame.world_from_cam[:3, 3], centre_in_world, atol=1e-9)
        np.testing.assert_allclose(frame.world_from_cam[:3, :3], poses0[i][:3, :3], atol=1e-9)
        assert frame.timestamp == pytest.approx(0.1 * i)
        assert frame.name == f"{i:06d}"
    # Relative motion of camera 2 = camera-0 motion conjugated by the fixed offset.
    f0, f1 = seq.frames[0], seq.frames[1]
    rel2 = se3_inverse(f1.world_from_cam) @ f0.world_from_cam
    rel0 = se3_inverse(poses0[1]) @ poses0[0]
    offset = cam_from_cam0(fx.projection(fx.T2))
    np.testing.assert_allclose(rel2, offset @ rel0 @ se3_inverse(offset), atol=1e-9)


def test_camera0_is_grey_and_keeps_the_file_poses(tmp_path):
    poses0 = _poses()
    fx.write_kitti_odometry(tmp_path, "00", poses0)
    seq = load_dataset("kitti_odometry", tmp_path, camera=0)[0]
    frame = seq.frames[2]
    np.testing.assert_allclose(frame.world_from_cam, poses0[2], atol=1e-9)
    assert np.all(frame.image[..., 0] == frame.image[..., 1])
    with pytest.raises(DatasetError, match="camera must be one of"):
        load_dataset("kitti_odometry", tmp_path, camera=5)


def test_sequence_without_poses_and_split(tmp_path):
    fx.write_kitti_odometry(tmp_path, "00", _poses())
    fx.write_kitti_odometry(tmp_path, "11", _poses())
    (tmp_path / "poses" / "11.txt").unlink()
    seqs = load_dataset("kitti_odometry", tmp_path, split="11")
    assert [s.name for s in seqs] == ["11"] and seqs[0].frames[0].world_from_cam is None
    with pytest.raises(DatasetError, match="sequences not found"):
        load_dataset("kitti_odometry", tmp_path, split="12")


def test_pose_count_mismatch_and_bad_pose_line(tmp_path):
    fx.write_kitti_odometry(tmp_path, "00", _poses())
    poses = tmp_path / "poses" / "00.txt"
    lines = poses.read_text().splitlines()
    poses.write_text("\n".join(lines[:3]) + "\n")
    with pytest.raises(DatasetError, match=r"00\.txt: 3 poses for 4 frames"):
        load_dataset("kitti_odometry", tmp_path)
    poses.write_text("\n".join(lines[:3] + ["1 0 0"]) + "\n")
    with pytest.raises(DatasetError, match=r"00\.txt:4: expected 12 numbers \(a 3x4 pose, row-major\), got 3 values"):
        load_dataset("kitti_odometry", tmp_path)


# --- the grey archive, every camera, real calib.txt / times.txt / poses ------------------------

def test_grey_archive_alone_is_read_from_camera_0_and_says_so(tmp_path):
    import shutil

    poses0 = _poses()
    folder = fx.write_kitti_odometry(tmp_path, "00", poses0)
    shutil.rmtree(folder / "image_2")
    seq = load_dataset("kitti_odometry", tmp_path)[0]
    assert seq.meta["camera"] == 0 and seq.meta["notes"][0] == "camera 0 (image_0; no image_2 frames)"
    np.testing.assert_allclose(seq.frames[1].world_from_cam, poses0[1], atol=1e-9)  # camera 0 keeps the file poses
    assert np.all(seq.frames[0].image[..., 0] == seq.frames[0].image[..., 2])
    with pytest.raises(DatasetError, match=r"image_2: no <6 digits>.png frames \(image_0 has frames: option camera=0\)"):
        load_dataset("kitti_odometry", tmp_path, camera=2)


def test_right_camera_3_uses_its_own_offset(tmp_path):
    import shutil

    poses0 = _poses()
    folder = fx.write_kitti_odometry(tmp_path, "00", poses0)
    shutil.copytree(folder / "image_2", folder / "image_3")
    seq = load_dataset("kitti_odometry", tmp_path, camera=3)[0]
    assert seq.meta["camera"] == 3 and seq.meta["notes"] == ()
    np.testing.assert_allclose(seq.meta["cam_from_cam0"][:3, 3], fx.T3, atol=1e-12)
    np.testing.assert_allclose(seq.frames[2].world_from_cam, poses0[2] @ se3_inverse(cam_from_cam0(fx.projection(fx.T3))),
                               atol=1e-9)


def test_a_test_sequence_without_poses_is_noted(tmp_path):
    from sfmbench.data import dataset_notes

    fx.write_kitti_odometry(tmp_path, "00", _poses())
    fx.write_kitti_odometry(tmp_path, "11", _poses())
    (tmp_path / "poses" / "11.txt").unlink()
    seqs = load_dataset("kitti_odometry", tmp_path)
    notes = dataset_notes(seqs)
    assert notes == ["no ground-truth poses (no poses/<NN>.txt: a test sequence): not scored, trajectories written "
                     "for the KITTI server (sequence 11)"]


def test_calib_txt_in_the_official_format_with_Tr(tmp_path):
    """calib.txt as the odometry archive writes it: 'P0:' .. 'P3:' and 'Tr:' with 12 numbers in
    %e notation; Tr (cam0_from_velo) is kept in the sequence's meta."""
    fx.write_kitti_odometry(tmp_path, "00", _poses())
    Tr = np.array([[4.3e-04, -9.9e-01, -8.1e-03, -1.2e-02], [-7.2e-03, 8.1e-03, -9.9e-01, -5.4e-02],
                   [9.9e-01, 4.9e-04, -7.2e-03, -2.9e-01]])
    calib = tmp_path / "sequences" / "00" / "calib.txt"
    lines = [ln for ln in calib.read_text().splitlines() if not ln.startswith("Tr:")]
    calib.write_text("\n".join(lines + ["Tr: " + " ".join(f"{v:.12e}" for v in Tr.ravel())]) + "\n")
    seq = load_dataset("kitti_odometry", tmp_path)[0]
    np.testing.assert_array_equal(seq.meta["velo_to_cam0"][:3], Tr)
    calib.write_text("\n".join(lines + ["Tr: 1 0 0"]) + "\n")
    with pytest.raises(DatasetError, match=r"calib.txt: key 'Tr' has 3 numbers, expected 12"):
        load_dataset("kitti_odometry", tmp_path)


def test_real_times_and_poses_of_sequence_00(kitti_odometry_00_poses):
    from sfmbench.data.kitti_odometry import read_poses, read_times

    times = read_times(kitti_odometry_00_poses / "sequences" / "00" / "times.txt")
    poses = read_poses(kitti_odometry_00_poses / "poses" / "00.txt")
    assert times.shape == (4541,) and poses.shape == (4541, 4, 4)  # the sample's README: 4541 poses
    assert times[0] == 0.0 and times[1] == pytest.approx(1.037359e-01) and np.all(np.diff(times) > 0)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-6)
    R = poses[:, :3, :3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
    assert 0 < err < 1e-5  # 6 significant digits: orthonormal to ~1e-6, not exactly


def test_ground_truth_pose_that_is_not_a_rotation_is_refused_at_its_line(tmp_path):
    fx.write_kitti_odometry(tmp_path, "00", _poses())
    poses = tmp_path / "poses" / "00.txt"
    lines = poses.read_text().splitlines()
    vals = [float(v) for v in lines[2].split()]
    vals[0] *= 1.01  # a 1 % stretch of the first row of R
    lines[2] = " ".join(f"{v:.12e}" for v in vals)
    poses.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"00\.txt:3: the 3x3 block is not a rotation"):
        load_dataset("kitti_odometry", tmp_path)
