"""Generated datasets round-trip through the official-layout loaders: each loader recovers the
generator's exact ground truth (sfmbench_gt/*.npz) to the format's precision: depth to
1/256 m (KITTI PNG) or 1/5000 m (TUM), disparity-derived depth to its 1/256 px quantisation,
flow to 1/64 px, poses to 1e-6, masks exactly. Also: byte determinism and idempotent writing."""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from sfmbench.data import load_dataset
from sfmbench.data.synth import read_gt, write_all, write_format
from sfmbench.data.synth.street import STEREO_BASELINE_M
from sfmbench.data.synth.writers.kitti import KITTI_F, kitti_K
from sfmbench.data.synth.writers.tum import tum_intrinsics
from sfmbench.errors import InputError

POSE_TOL = 1e-6
KITTI_DEPTH_TOL = 0.5 / 256 + 1e-6
TUM_DEPTH_TOL = 0.5 / 5000 + 1e-6
FLOW_TOL = 0.5 / 64 + 1e-6


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> dict[str, Path]:
    return write_all(tmp_path_factory.mktemp("synth") / "tiny", "tiny", seed=0)


def _gt(root: Path, seq: str, stem: str):
    return read_gt(root, seq, stem)


def test_kitti_raw_round_trip(tiny):
    root = tiny["kitti_raw"]
    seqs = load_dataset("kitti_raw", root, depth_source="groundtruth")
    assert len(seqs) == 3
    for seq in seqs:
        assert seq.baseline_m == pytest.approx(STEREO_BASELINE_M, abs=1e-9)
        np.testing.assert_allclose(seq.intrinsics.matrix, kitti_K(), atol=1e-9)
        assert (seq.intrinsics.width, seq.intrinsics.height) == (416, 128)
        assert seq.right_frames is not None
        for frame in seq.frames:
            g = _gt(root, seq.name, frame.name)
            assert frame.image.shape == (128, 416, 3)
            np.testing.assert_array_equal(frame.depth > 0, g["depth"] > 0)
            assert np.abs(frame.depth - g["depth"]).max() <= KITTI_DEPTH_TOL
            # Poses through oxts + calib_imu_to_velo + calib_velo_to_cam (world = camera 2 at frame 0).
            np.testing.assert_allclose(frame.world_from_cam, g["world_from_cam"], atol=POSE_TOL)


def test_kitti_raw_splits_use_disjoint_drives(tiny):
    root = tiny["kitti_raw"]
    train = load_dataset("kitti_raw", root, split=root / "splits" / "train.txt")
    test = load_dataset("kitti_raw", root, split=root / "splits" / "test.txt")
    names_train, names_test = {s.name for s in train}, {s.name for s in test}
    assert names_train and names_test and not names_train & names_test
    # Different drives are different layouts (seeds), not re-textured copies.
    widths = {str(_gt(root, s.name, "0000000000")["params"]) for s in train + test}
    assert len(widths) == len(names_train) + len(names_test)


@pytest.mark.parametrize("fmt", ["kitti_stereo_2012", "kitti_stereo_2015"])
def test_kitti_stereo_round_trip(tiny, fmt):
    root = tiny[fmt]
    seqs = load_dataset(fmt, root)
    assert len(seqs) == 2
    for seq in seqs:
        assert seq.baseline_m == pytest.approx(STEREO_BASELINE_M, abs=1e-9)
        np.testing.assert_allclose(seq.intrinsics.matrix, kitti_K(), atol=1e-9)
        f10 = seq.frames[0]
        g = _gt(root, seq.name, f"{seq.name}_10")
        disp_q = np.rint(g["disparity"].astype(np.float64) * 256) / 256
        expected = np.where(disp_q > 0, KITTI_F * STEREO_BASELINE_M / np.where(disp_q > 0, disp_q, 1), 0)
        np.testing.assert_allclose(f10.depth, expected, rtol=1e-5, atol=1e-6)
        valid = np.isfinite(f10.flow).all(axis=-1)
        gt_valid = np.isfinite(g["flow"]).all(axis=-1)
        np.testing.assert_array_equal(valid, gt_valid)
        assert np.abs(f10.flow[valid] - g["flow"][valid]).max() <= FLOW_TOL
        if fmt.endswith("2015"):
            np.testing.assert_array_equal(f10.instance_mask, g["instance_mask"])
        noc = load_dataset(fmt, root, disparity="noc", flow="noc")[[s.name for s in seqs].index(seq.name)].frames[0]
        np.testing.assert_array_equal(noc.depth > 0, g["disparity_valid_noc"] & (g["depth"] > 0))
        np.testing.assert_array_equal(np.isfinite(noc.flow).all(axis=-1), g["flow_valid_noc"])


@pytest.mark.parametrize("camera", [0, 2])
def test_kitti_odometry_round_trip(tiny, camera):
    root = tiny["kitti_odometry"]
    (seq,) = load_dataset("kitti_odometry", root, camera=camera)
    assert len(seq) == 4
    for frame in seq.frames:
        g = _gt(root, seq.name, frame.name)
        want = g["world_from_cam0"] if camera == 0 else g["world_from_cam"]
        np.testing.assert_allclose(frame.world_from_cam, want, atol=POSE_TOL)
    np.testing.assert_allclose(seq.frames[0].world_from_cam if camera == 0 else np.eye(4), np.eye(4), atol=POSE_TOL)


def test_tum_rgbd_round_trip(tiny):
    root = tiny["tum_rgbd"]
    seqs = load_dataset("tum_rgbd", root)
    assert sorted(s.name for s in seqs) == sorted(f"rgbd_dataset_freiburg3_synth_{x}" for x in
                                                  ("360", "desk", "desk2", "plant", "teddy"))
    for seq in seqs:
        assert len(seq) == 4
        for frame in seq.frames:
            g = _gt(root, seq.name, frame.name)
            np.testing.assert_allclose(frame.world_from_cam, g["world_from_cam"], atol=POSE_TOL)
            np.testing.assert_array_equal(frame.depth > 0, g["depth"] > 0)
            assert np.abs(frame.depth - g["depth"]).max() <= TUM_DEPTH_TOL
            assert frame.timestamp == pytest.approx(float(str(g["rgb_stamp"])), abs=1e-6)


def test_tum_rgbd_intrinsics_are_freiburg3_scaled_to_the_image(tiny):
    """Images are 320x240: the published 640x480 freiburg3 calibration scaled by 1/2."""
    (seq, *_) = load_dataset("tum_rgbd", tiny["tum_rgbd"])
    want = tum_intrinsics()
    got = seq.intrinsics
    assert (got.width, got.height) == (want.width, want.height)
    np.testing.assert_allclose([got.fx, got.fy, got.cx, got.cy], [want.fx, want.fy, want.cx, want.cy], atol=1e-9)


def test_moseg_round_trip(tiny):
    root = tiny["moseg"]
    seqs = load_dataset("moseg", root)
    assert sorted(s.name for s in seqs) == ["synth01", "synth02", "synth03"]  # sfmbench_gt/ is not a sequence
    for seq in seqs:
        labelled = 0
        for i, frame in enumerate(seq.frames):
            if frame.instance_mask is None:
                continue
            labelled += 1
            g = read_gt(root, seq.name, frame.name)
            np.testing.assert_array_equal(frame.instance_mask, g["instance_mask"])
            assert (g["instance_mask"] > 0).any()
        assert labelled == 2


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes_different_seed_different_data(tmp_path):
    a = write_format(tmp_path / "a", "kitti_stereo_2015", "tiny", seed=3)
    b = write_format(tmp_path / "b", "kitti_stereo_2015", "tiny", seed=3)
    c = write_format(tmp_path / "c", "kitti_stereo_2015", "tiny", seed=4)
    da, db, dc = _digest(a), _digest(b), _digest(c)
    assert da == db
    assert set(da) == set(dc)
    differing = [k for k in da if k.endswith(".png") and da[k] != dc[k]]
    assert len(differing) == len([k for k in da if k.endswith(".png")])


def test_write_all_is_idempotent_and_refuses_a_different_dataset(tiny):
    root = tiny["moseg"]
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}
    again = write_all(root.parent, "tiny", seed=0, formats=["moseg"])
    assert again["moseg"] == root
    after = {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}
    assert before == after
    with pytest.raises(InputError):
        write_all(root.parent, "tiny", seed=1, formats=["moseg"])
    with pytest.raises(InputError):
        write_all(root.parent, "no_such_preset")


def test_kitti_raw_test_drives_do_not_depend_on_the_number_of_training_drives(tmp_path):
    # The `more_train` preset relies on it: its test frames are the default preset's, byte for byte.
    from dataclasses import replace

    from sfmbench.data.synth import PRESETS
    from sfmbench.data.synth.writers.kitti import write_kitti_raw

    few, many = replace(PRESETS["tiny"], raw_train_drives=1), replace(PRESETS["tiny"], raw_train_drives=3)
    write_kitti_raw(tmp_path / "few", few, 5)
    write_kitti_raw(tmp_path / "many", many, 5)

    def drives(root: Path, name: str) -> list[str]:
        lines = (root / "splits" / f"{name}.txt").read_text().split("\n")
        return list(dict.fromkeys(line.split()[0] for line in lines if line))

    few_test, many_test = drives(tmp_path / "few", "test"), drives(tmp_path / "many", "test")
    assert len(few_test) == len(many_test) == PRESETS["tiny"].raw_test_drives
    for a, b in zip(few_test, many_test):
        assert a != b  # the drives are numbered after the training drives...
        assert _digest(tmp_path / "few" / a) == _digest(tmp_path / "many" / b)  # ...with the same bytes
    # The first training drive is shared, and the other two are new layouts.
    few_train, many_train = drives(tmp_path / "few", "train"), drives(tmp_path / "many", "train")
    assert _digest(tmp_path / "few" / few_train[0]) == _digest(tmp_path / "many" / many_train[0])
    train_digests = [_digest(tmp_path / "many" / d) for d in many_train]
    assert len(train_digests) == 3
    assert all(x != y for i, x in enumerate(train_digests) for y in train_digests[i + 1:])
    assert replace(PRESETS["more_train"], name="default", raw_train_drives=PRESETS["default"].raw_train_drives) \
        == PRESETS["default"]
