"""Bad input: each case gives ONE DatasetError naming the file and what was expected."""
from __future__ import annotations


import numpy as np
import pytest

from sfmbench.data import FORMATS, check_dataset, load_dataset
from sfmbench.errors import DatasetError

import sfmbench_test_data_fixtures as fx  # registered by tests/conftest.py




@pytest.mark.parametrize("fmt", list(FORMATS))
def test_missing_folder_shows_the_expected_layout(tmp_path, fmt):
    missing = tmp_path / "nowhere"
    with pytest.raises(DatasetError) as info:
        load_dataset(fmt, missing)
    message = str(info.value)
    assert f"folder {missing} does not exist" in message
    assert "expected layout:" in message and FORMATS[fmt].EXPECTED_LAYOUT in message


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_empty_folder_is_reported_with_the_layout(tmp_path, fmt):
    report = check_dataset(fmt, tmp_path)
    assert not report.ok and report.problems
    assert str(tmp_path) in report.problems[0]
    assert report.expected_layout == FORMATS[fmt].EXPECTED_LAYOUT


def test_kitti_raw_missing_image_folder(tmp_path):
    drive = fx.write_kitti_raw(tmp_path, 1)
    for p in (drive / "image_02" / "data").iterdir():
        p.unlink()
    with pytest.raises(DatasetError, match=r"image_02/data: no <10 digits>\.png frames[\s\S]*expected layout:"):
        load_dataset("kitti_raw", tmp_path)


def test_truncated_png(tmp_path):
    drive = fx.write_kitti_raw(tmp_path, 2)
    path = drive / "image_02" / "data" / f"{1:010d}.png"
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    seq = load_dataset("kitti_raw", tmp_path)[0]
    seq.frames[0]  # intact
    with pytest.raises(DatasetError) as info:
        seq.frames[1]
    assert str(path) in str(info.value)
    assert "expected a complete PNG" in str(info.value)
    report = check_dataset("kitti_raw", tmp_path)  # every frame's header and end are checked, nothing decoded
    assert not report.ok
    assert [p for p in report.problems if p.startswith(f"{path}: truncated PNG: no IEND chunk")], report.problems
    assert check_dataset("kitti_raw", tmp_path, files=False).ok  # the layout alone is fine


def test_truncated_depth_png(tmp_path):
    maps = [np.full((fx.HEIGHT, fx.WIDTH), 10.0)]
    drive = fx.write_kitti_raw(tmp_path, 1, depths={"groundtruth": maps})
    path = drive / "proj_depth" / "groundtruth" / "image_02" / f"{0:010d}.png"
    path.write_bytes(path.read_bytes()[:60])
    report = check_dataset("kitti_raw", tmp_path)
    assert not report.ok and len(report.problems) == 1
    assert report.problems[0].startswith(f"{path}: truncated PNG")
    assert check_dataset("kitti_raw", tmp_path, files=False).ok


def test_calib_without_P_rect_02(tmp_path):
    drive = fx.write_kitti_raw(tmp_path, 1)
    calib = drive.parent / "calib_cam_to_cam.txt"
    fx.write_cam_to_cam(calib, fx.projection(fx.T2), fx.projection(fx.T3), omit=("P_rect_02",))
    with pytest.raises(DatasetError) as info:
        load_dataset("kitti_raw", tmp_path)
    message = str(info.value)
    assert f"{calib}: missing key 'P_rect_02' (expected a line 'P_rect_02: <12 numbers>')" in message
    assert message.count("P_rect_02") >= 2 and "Traceback" not in message


def test_calib_with_a_short_row(tmp_path):
    base = fx.write_kitti_stereo(tmp_path, 2015, {"000000": np.ones((fx.HEIGHT, fx.WIDTH))})
    calib = base / "calib_cam_to_cam" / "000000.txt"
    calib.write_text(calib.read_text().replace("P_rect_03: ", "P_rect_03: 1 2 3\nignored: "))
    seq_error = None
    try:
        load_dataset("kitti_stereo_2015", tmp_path)
    except DatasetError as exc:
        seq_error = str(exc)
    assert seq_error is not None and f"{calib}: key 'P_rect_03' has 3 numbers, expected 12 numbers" in seq_error


def test_rgb_txt_with_no_matching_depth(tmp_path):
    folder = fx.write_tum_sequence(tmp_path / "rgbd_dataset_freiburg1_xyz", [1.0, 2.0, 3.0], [1.5, 2.5, 3.5])
    with pytest.raises(DatasetError) as info:
        load_dataset("tum_rgbd", tmp_path)
    message = str(info.value)
    assert f"{folder / 'rgb.txt'}: none of its 3 stamps has a depth stamp in {folder / 'depth.txt'} within 0.02 s" in message
    assert "expected layout:" in message


def test_tum_listed_file_missing(tmp_path):
    folder = fx.write_tum_sequence(tmp_path / "s", [1.0, 2.0], [1.0, 2.0])
    (folder / "depth" / "2.000000.png").unlink()
    report = check_dataset("tum_rgbd", tmp_path)
    assert not report.ok
    assert report.problems == [f"{folder / 'depth.txt'}: 1 listed files missing (first {folder / 'depth/2.000000.png'}, line 5)"]


def test_tum_bad_groundtruth_line(tmp_path):
    fx.write_tum_sequence(tmp_path / "s", [1.0], [1.0], groundtruth="# gt\n1.0 0 0 0 0 0 1\n")
    with pytest.raises(DatasetError, match=r"groundtruth\.txt:2: expected 8 numbers"):
        load_dataset("tum_rgbd", tmp_path)


def test_dat_naming_a_missing_file(tmp_path):
    marked = np.zeros((fx.HEIGHT, fx.WIDTH), np.uint8)
    seq = fx.write_moseg_sequence(tmp_path / "cars1", 3, [0, 255], {0: marked, 2: marked})
    missing = seq / "GroundTruth" / "cars1_03_gt.pgm"
    missing.unlink()
    with pytest.raises(DatasetError) as info:
        load_dataset("moseg", tmp_path)
    message = str(info.value)
    assert f"cars1Def.dat: frame 2 names 'cars1_03_gt.pgm', but {missing} does not exist" in message
    assert "expected layout:" in message


def test_marked_frame_of_the_wrong_size(tmp_path):
    marked = np.zeros((fx.HEIGHT // 2, fx.WIDTH), np.uint8)
    fx.write_moseg_sequence(tmp_path / "cars1", 2, [0, 255], {0: marked})
    seq = load_dataset("moseg", tmp_path)[0]
    with pytest.raises(DatasetError, match=r"cars1_01_gt\.pgm: marked frame is 40x15, frame cars1_01\.jpg is 40x30"):
        seq.frames[0]


def test_unknown_format_suggests_close_names(tmp_path):
    with pytest.raises(DatasetError, match="unknown dataset format 'kitti_stereo'; did you mean"):
        load_dataset("kitti_stereo", tmp_path)


def test_depth_map_of_the_wrong_shape(tmp_path):
    maps = [np.ones((fx.HEIGHT, fx.WIDTH + 1))]
    fx.write_kitti_raw(tmp_path, 1, depths={"velodyne_npz": maps})
    seq = load_dataset("kitti_raw", tmp_path)[0]
    with pytest.raises(DatasetError, match=r"0000000000\.npz: depth map is \(30, 41\), expected the image's \(30, 40\)"):
        seq.frames[0]


def test_eight_bit_depth_png_is_refused(tmp_path):
    folder = fx.write_tum_sequence(tmp_path / "s", [1.0], [1.0])
    path = folder / "depth" / "1.000000.png"
    fx.write_rgb(path, np.full((fx.HEIGHT, fx.WIDTH), 200, np.uint8))  # 8-bit grey: 200 / 5000 m would be nonsense
    seq = load_dataset("tum_rgbd", tmp_path)[0]
    with pytest.raises(DatasetError, match=r"1\.000000\.png: expected a single-channel 16-bit PNG, got Pillow mode L"):
        seq.frames[0]


def test_frame_of_another_size_in_a_sequence(tmp_path):
    drive = fx.write_kitti_raw(tmp_path, 2)
    path = drive / "image_02" / "data" / f"{1:010d}.png"
    fx.write_rgb(path, fx.image(0, fx.WIDTH + 2, fx.HEIGHT))
    seq = load_dataset("kitti_raw", tmp_path)[0]
    with pytest.raises(DatasetError, match=r"0000000001\.png: image is 42x30, expected 40x30"):
        seq.frames[1]
