"""TUM trajectory files: the real freiburg1_xyz files, round trips and bad lines."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sfmbench.data.tum_format import QUAT_NORM_TOL, read_tum_file, read_tum_trajectory, write_tum_trajectory
from sfmbench.metrics.pose import StampPolicy
from sfmbench.errors import DatasetError, InputError
from sfmbench.geometry.transforms import axis_angle_to_rotmat, make_se3


@pytest.mark.parametrize("name", ["freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"])
def test_real_trajectories_parse(tum_trajectories, name):
    path = tum_trajectories / name
    data_lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    stamps, poses = read_tum_trajectory(path)
    assert stamps.shape == (len(data_lines),) and poses.shape == (len(data_lines), 4, 4)
    first = [float(v) for v in data_lines[0].split()]
    assert stamps[0] == first[0]
    np.testing.assert_allclose(poses[0][:3, 3], first[1:4])
    R = Rotation.from_quat(first[4:8]).as_matrix()  # scipy: scalar-last, normalises
    np.testing.assert_allclose(poses[0][:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(poses[:, :3, :3] @ np.swapaxes(poses[:, :3, :3], 1, 2), np.tile(np.eye(3), (len(poses), 1, 1)), atol=1e-9)
    assert np.all(np.diff(stamps) > 0)


def test_groundtruth_line_count(tum_trajectories):
    stamps, _ = read_tum_trajectory(tum_trajectories / "freiburg1_xyz-groundtruth.txt")
    assert len(stamps) == 3000  # 3003 lines, 3 comments
    assert stamps[0] == 1305031098.6659


def test_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    poses = make_se3(axis_angle_to_rotmat(rng.normal(size=(5, 3))), rng.normal(size=(5, 3)))
    stamps = 1305031098.0 + np.arange(5) * 0.033
    path = tmp_path / "traj.txt"
    write_tum_trajectory(path, stamps, poses)
    back_t, back_p = read_tum_trajectory(path)
    np.testing.assert_allclose(back_t, stamps, atol=1e-9)
    np.testing.assert_allclose(back_p, poses, atol=1e-9)


def test_comments_blank_lines_commas_and_tabs(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("# header\n\n1.0 0 0 0 0 0 0 1\n  \n2.0,1,2,3,0,0,0,1.005\n3.0\t1\t1\t1\t0\t0\t1\t0\n")
    stamps, poses = read_tum_trajectory(path)
    assert stamps.tolist() == [1.0, 2.0, 3.0]
    np.testing.assert_allclose(poses[1], make_se3(np.eye(3), np.array([1.0, 2, 3])))   # quaternion normalised
    np.testing.assert_allclose(poses[2][:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)  # 180 deg about z


@pytest.mark.parametrize("line, message", [
    ("1.0 0 0 0 0 0 1", r"t\.txt:3: expected 8 numbers"),
    ("1.0 0 0 zero 0 0 0 1", r"t\.txt:3: expected numbers"),
    ("1.0 0 0 nan 0 0 0 1", r"t\.txt:3: NaN or inf"),
    ("1.0 0 0 0 0 0 0 0", r"t\.txt:3: zero quaternion"),
    ("1.0 0 0 0 0 0 0 1.02", r"t\.txt:3: quaternion \(qx qy qz qw\) has norm 1\.02, expected 1 within 0\.01"),
    ("1.0 0 0 0 0.1 0.2 0.3 0.9", r"t\.txt:3: quaternion \(qx qy qz qw\) has norm 0\.974679"),
    ("0.5 0 0 0 0 0 0 1", r"t\.txt:3: timestamp 0\.500000 repeats line 2 \(expected strictly increasing"),
    ("0.4 0 0 0 0 0 0 1", r"t\.txt:3: timestamp 0\.400000 is earlier than line 2's 0\.500000"),
])
def test_bad_lines_name_file_and_line(tmp_path, line, message):
    path = tmp_path / "t.txt"
    path.write_text(f"# c\n0.5 0 0 0 0 0 0 1\n{line}\n")
    with pytest.raises(InputError, match=message):
        read_tum_trajectory(path)
    with pytest.raises(DatasetError, match=message):
        read_tum_trajectory(path, error=DatasetError)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="trajectory file not found"):
        read_tum_trajectory(tmp_path / "nope.txt")


def test_real_quaternions_are_within_the_tolerance(tum_trajectories):
    """The tolerance admits the real files with a wide margin (their worst norm is printed in the
    report), and the rounding bound of a 4-decimal print (the ground truth's) is inside it."""
    for name in ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"):
        rows = np.array([[float(v) for v in ln.split()] for ln in (tum_trajectories / name).read_text().splitlines()
                         if ln.strip() and not ln.startswith("#")])
        assert np.abs(np.linalg.norm(rows[:, 4:8], axis=1) - 1).max() < QUAT_NORM_TOL / 10
    assert 4 * 0.5e-4 < QUAT_NORM_TOL


def test_as_evaluate_rpe_sorts_and_keeps_the_last_of_a_repeated_stamp(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("2.0 2 0 0 0 0 0 1\n1.0 1 0 0 0 0 0 1\n3.0 3 0 0 0 0 0 1\n2.0 9 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match=r"t\.txt:2: timestamp 1\.000000 is earlier than line 1's"):
        read_tum_file(path)
    traj = read_tum_file(path, policy=StampPolicy.AS_EVALUATE_RPE)
    assert traj.stamps.tolist() == [1.0, 2.0, 3.0]
    assert traj.poses[:, 0, 3].tolist() == [1.0, 9.0, 3.0]   # stamp 2.0: its last line wins, as a dict
    assert (traj.repeated, traj.out_of_order) == (1, 2)
    assert "read as evaluate_rpe.py does" in traj.note() and "1 repeated-stamp line(s) dropped, 2 line(s) out" in traj.note()
    assert read_tum_file(path, policy=StampPolicy.AS_EVALUATE_RPE).note() == traj.note()
