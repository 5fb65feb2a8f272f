"""KITTI pose files: the real ground truth of sequence 00 is accepted as printed; a block that
is not a rotation is refused at its line."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.errors import InputError
from sfmbench.data.kitti_format import ROTATION_ORTHONORMALITY_TOL as KITTI_ROTATION_ORTHONORMALITY_TOL
from sfmbench.evaluate.trajectory_io import read_kitti_poses

#: A line of sequence 00 to corrupt (any line past the first few, where R is near I).
CORRUPT_LINE = 1234
KITTI00_POSES = 4541


@pytest.fixture(scope="module")
def kitti00(kitti_odometry_00_poses):
    path = kitti_odometry_00_poses / "poses" / "00.txt"
    return path, path.read_text().splitlines()


def _numbers(line):
    return np.array([float(v) for v in line.split()])


def _write(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


def _with_rotation(lines, lineno, transform):
    """The lines with the 3x3 block of line ``lineno`` (1-based) replaced by transform(R)."""
    m = _numbers(lines[lineno - 1]).reshape(3, 4)
    m[:, :3] = transform(m[:, :3])
    out = list(lines)
    out[lineno - 1] = " ".join(f"{v:e}" for v in m.ravel())
    return out


def test_real_sequence_00_is_accepted_as_printed(kitti00):
    path, lines = kitti00
    traj = read_kitti_poses(path)
    assert len(traj) == KITTI00_POSES
    np.testing.assert_array_equal(traj.poses[CORRUPT_LINE - 1, :3, :].ravel(), _numbers(lines[CORRUPT_LINE - 1]))
    R = traj.poses[:, :3, :3]
    assert np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max() > 0  # not re-orthonormalised


@pytest.mark.parametrize("fmt", ["%e", "%.4e"])
def test_real_sequence_00_reprinted_with_5_or_more_digits_is_accepted(kitti00, tmp_path, fmt):
    _, lines = kitti00
    reprinted = [" ".join(fmt % v for v in _numbers(line)) for line in lines]
    assert len(read_kitti_poses(_write(tmp_path / "00.txt", reprinted))) == KITTI00_POSES


def test_real_sequence_00_reprinted_with_3_digits_is_refused(kitti00, tmp_path):
    _, lines = kitti00
    reprinted = [" ".join(f"{v:.2e}" for v in _numbers(line)) for line in lines]
    with pytest.raises(InputError, match=r"00\.txt:\d+: the 3x3 block is not a rotation"):
        read_kitti_poses(_write(tmp_path / "00.txt", reprinted))


@pytest.mark.parametrize("name,transform,message", [
    ("scaled", lambda R: 1.02 * R, "not a rotation"),
    ("row_scaled", lambda R: R * np.array([[1.0], [1.0 + 2 * KITTI_ROTATION_ORTHONORMALITY_TOL], [1.0]]),
     "not a rotation"),
    ("reflection", lambda R: -R, "reflection"),
    ("zero", lambda R: 0 * R, "not a rotation"),
])
def test_corrupted_rotation_is_refused_at_its_line(kitti00, tmp_path, name, transform, message):
    _, lines = kitti00
    path = _write(tmp_path / f"{name}.txt", _with_rotation(lines, CORRUPT_LINE, transform))
    with pytest.raises(InputError, match=rf"{name}\.txt:{CORRUPT_LINE}: .*{message}"):
        read_kitti_poses(path)


def test_deviation_just_inside_the_tolerance_is_accepted(kitti00, tmp_path):
    _, lines = kitti00
    # a row scaled by (1 + e) moves one diagonal entry of R^T R by about 2 e
    inside = _with_rotation(lines, CORRUPT_LINE,
                            lambda R: R * np.array([[1.0], [1.0 + 0.4 * KITTI_ROTATION_ORTHONORMALITY_TOL], [1.0]]))
    assert len(read_kitti_poses(_write(tmp_path / "inside.txt", inside))) == KITTI00_POSES


def test_non_finite_value_is_refused_at_its_line(kitti00, tmp_path):
    _, lines = kitti00
    bad = list(lines)
    fields = bad[CORRUPT_LINE - 1].split()
    bad[CORRUPT_LINE - 1] = " ".join(fields[:3] + ["nan"] + fields[4:])
    with pytest.raises(InputError, match=rf"nan\.txt:{CORRUPT_LINE}: NaN or infinite"):
        read_kitti_poses(_write(tmp_path / "nan.txt", bad))
