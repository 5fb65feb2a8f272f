"""Pre-flight checks: image headers and completeness, 16-bit ground truth, sizes, label maps,
from the files' headers only (sfmbench.io.headers, sfmbench.data.preflight)."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest
from PIL import Image

from sfmbench.data import check_dataset, preflight
from sfmbench.data.preflight import Role, file_problem
from sfmbench.errors import DatasetError
from sfmbench.io.headers import read_image_header
from sfmbench.io.images import write_png_u16, write_rgb

import sfmbench_test_data_fixtures as fx  # registered by tests/conftest.py

W, H = fx.WIDTH, fx.HEIGHT


def _truncate(path, keep=0.5):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def test_png_header_known_answers(tmp_path):
    write_rgb(tmp_path / "rgb.png", fx.image(0))
    write_png_u16(tmp_path / "d16.png", np.full((H, W), 7, np.uint16))
    Image.fromarray(np.zeros((H, W), np.uint8)).save(tmp_path / "g8.png")
    Image.fromarray(np.zeros((H, W), np.uint8)).convert("P").save(tmp_path / "p.png")
    rgb, d16, g8, p = (read_image_header(tmp_path / n) for n in ("rgb.png", "d16.png", "g8.png", "p.png"))
    assert (rgb.kind, rgb.size, rgb.channels, rgb.bit_depth, rgb.palette) == ("png", (W, H), 3, 8, False)
    assert (d16.channels, d16.bit_depth) == (1, 16)
    assert (g8.channels, g8.bit_depth) == (1, 8)
    assert (p.channels, p.palette) == (1, True)


@pytest.mark.parametrize("suffix, what", [(".png", "truncated PNG: no IEND chunk"),
                                          (".jpg", "truncated JPEG: no end-of-image marker"),
                                          (".ppm", "truncated PGM/PPM"), (".pgm", "truncated PGM/PPM")])
def test_a_truncated_image_is_found_from_its_ends(tmp_path, suffix, what):
    path = tmp_path / f"x{suffix}"
    img = fx.image(1)
    Image.fromarray(img[:, :, 0] if suffix == ".pgm" else img).save(path, quality=90) if suffix == ".jpg" else \
        write_rgb(path, img[:, :, 0] if suffix == ".pgm" else img)
    assert read_image_header(path).size == (W, H)
    _truncate(path, 0.6)
    with pytest.raises(DatasetError, match=rf"^{path}: {what}"):
        read_image_header(path)
    path.write_bytes(b"")
    with pytest.raises(DatasetError, match=rf"^{path}: "):
        read_image_header(path)


def test_a_png_cut_inside_its_header_or_with_a_bad_header_crc(tmp_path):
    path = tmp_path / "x.png"
    write_rgb(path, fx.image(2))
    data = path.read_bytes()
    path.write_bytes(data[:20])
    with pytest.raises(DatasetError, match="no complete IHDR header"):
        read_image_header(path)
    path.write_bytes(data[:17] + bytes([data[17] ^ 1]) + data[18:])  # one bit of the width flipped
    with pytest.raises(DatasetError, match="IHDR length or CRC wrong"):
        read_image_header(path)


def test_file_roles(tmp_path):
    write_rgb(tmp_path / "img.png", fx.image(0))
    write_png_u16(tmp_path / "d16.png", np.full((H, W), 7, np.uint16))
    Image.fromarray(np.full((H, W), 7, np.uint8)).save(tmp_path / "d8.png")
    write_png_u16(tmp_path / "small.png", np.full((H // 2, W // 2), 7, np.uint16))
    write_png_u16(tmp_path / "flow.png", np.zeros((H, W, 3), np.uint16))
    assert file_problem(Role.IMAGE, tmp_path / "img.png", W, H) is None
    assert file_problem(Role.DISPARITY_PNG16, tmp_path / "d16.png", W, H) is None
    assert file_problem(Role.FLOW_PNG16, tmp_path / "flow.png", W, H) is None
    assert "must be a single-channel 16-bit PNG, got a 8-bit grey PNG" in file_problem(
        Role.DISPARITY_PNG16, tmp_path / "d8.png", W, H)
    assert "must be a single-channel 16-bit PNG, got a 8-bit RGB PNG" in file_problem(
        Role.DEPTH_PNG16, tmp_path / "img.png", W, H)
    assert file_problem(Role.DEPTH_PNG16, tmp_path / "small.png", W, H) == (
        f"{tmp_path / 'small.png'}: ground-truth depth is {W // 2}x{H // 2}, expected {W}x{H} "
        "(the size of the sequence's frames)")
    assert "must be single-channel" in file_problem(Role.LABEL, tmp_path / "img.png", W, H)
    assert "3-channel 16-bit" in file_problem(Role.FLOW_PNG16, tmp_path / "d16.png", W, H)
    assert file_problem(Role.IMAGE, tmp_path / "img.png", W + 1, H).endswith("expected 41x30 (the size of the "
                                                                            "sequence's frames)")
    assert "8-bit grey or colour frame" in file_problem(Role.IMAGE, tmp_path / "d16.png", W, H)
    assert file_problem(Role.IMAGE, tmp_path / "nope.png", W, H) == f"{tmp_path / 'nope.png'}: not found"


def test_npz_and_velodyne_files(tmp_path):
    np.savez(tmp_path / "d.npz", velodyne_depth=np.zeros((H, W), np.float32))
    np.savez(tmp_path / "wrong.npz", depth=np.zeros((H, W), np.float32))
    np.savez(tmp_path / "small.npz", velodyne_depth=np.zeros((H, W - 1), np.float32))
    assert file_problem(Role.DEPTH_NPZ, tmp_path / "d.npz", W, H) is None
    assert "no array 'velodyne_depth' (found depth.npy)" in file_problem(Role.DEPTH_NPZ, tmp_path / "wrong.npz", W, H)
    assert "depth map is (30, 39), expected the image's (30, 40)" in file_problem(
        Role.DEPTH_NPZ, tmp_path / "small.npz", W, H)
    _truncate(tmp_path / "d.npz", 0.7)
    assert "cannot read npz" in file_problem(Role.DEPTH_NPZ, tmp_path / "d.npz", W, H)
    assert zipfile.is_zipfile(tmp_path / "wrong.npz")
    (tmp_path / "v.bin").write_bytes(np.zeros((5, 4), np.float32).tobytes())
    assert file_problem(Role.VELODYNE_BIN, tmp_path / "v.bin", W, H) is None
    (tmp_path / "v.bin").write_bytes(np.zeros((5, 4), np.float32).tobytes()[:-3])
    assert "not whole 16-byte" in file_problem(Role.VELODYNE_BIN, tmp_path / "v.bin", W, H)


def _stereo(tmp_path):
    disp = np.full((H, W), 20.0)
    return fx.write_kitti_stereo(tmp_path, 2015, {"000000": disp, "000001": disp})


def test_stereo_dataset_problems_listed_from_headers(tmp_path):
    base = _stereo(tmp_path)
    assert preflight("kitti_stereo_2015", tmp_path) == []
    _truncate(base / "image_3" / "000001_11.png")
    Image.fromarray(np.full((H, W), 20, np.uint8)).save(base / "disp_occ_0" / "000000_10.png")
    problems = preflight("kitti_stereo_2015", tmp_path)
    assert [p.split(": ")[0] for p in problems] == [str(base / "disp_occ_0" / "000000_10.png"),
                                                   str(base / "image_3" / "000001_11.png")]
    report = check_dataset("kitti_stereo_2015", tmp_path)
    assert not report.ok and report.problems == problems


def test_frames_of_another_size_in_one_sequence(tmp_path):
    folder = fx.write_tum_sequence(tmp_path / "rgbd_dataset_freiburg1_x", [1.0, 2.0], [1.0, 2.0])
    write_rgb(folder / "rgb" / "2.000000.png", fx.image(3, W, H + 2))
    write_png_u16(folder / "depth" / "1.000000.png", np.zeros((H, W + 2), np.uint16))
    problems = preflight("tum_rgbd", tmp_path)
    assert problems == [f"{folder / 'depth' / '1.000000.png'}: ground-truth depth is {W + 2}x{H}, expected {W}x{H} "
                        "(the size of the sequence's frames)",
                        f"{folder / 'rgb' / '2.000000.png'}: image is {W}x{H + 2}, expected {W}x{H} "
                        "(the size of the sequence's frames)"]


def test_moseg_marked_frames_checked_and_decoded(tmp_path):
    marked = np.zeros((H, W), np.uint8)
    marked[3:6, 3:6] = 255
    marked[0, :4] = 9  # not in the .dat
    folder = fx.write_moseg_sequence(tmp_path / "cars1", 3, [0, 255], {0: marked, 2: marked[:, ::-1]})
    problems = preflight("moseg", tmp_path)
    assert len(problems) == 2 and all("grey 9: 4 px" in p for p in problems)
    assert preflight("moseg", tmp_path, unknown_values="background") == []
    _truncate(folder / "cars1_02.jpg")
    _truncate(folder / "GroundTruth" / "cars1_03_gt.pgm")
    problems = preflight("moseg", tmp_path, unknown_values="background")
    assert [p.split(": ")[1] for p in problems] == ["truncated JPEG", "truncated PGM/PPM"]
