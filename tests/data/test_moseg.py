"""MoSeg (BMS-26 / FBMS-59) loader: the .dat definition format and marked frames."""
from __future__ import annotations


import numpy as np
import pytest

from sfmbench.data import load_dataset
from sfmbench.data.moseg import parse_definition, unknown_values, values_to_regions
from sfmbench.errors import DatasetError

import sfmbench_test_data_fixtures as fx  # registered by tests/conftest.py



DAT = """Ground truth definition file; do not change!

Total number of regions:
3
Scale of region 0:
0
Scale of region 1:
255
Scale of region 2:
128

Confusion penality matrix
0 1 1
1 0 1
1 1 0

Total number of frames in this shot:
20
Total number of labeled frames for this shot:
2
Frame number:
0
File name:
cars1_01_gt.pgm
Input file name:
cars1_01.ppm
Frame number:
19
File name:
cars1_20_gt.pgm
Input file name:
cars1_20.ppm
"""


def test_parse_definition_fields(tmp_path):
    path = tmp_path / "cars1Def.dat"
    path.write_text(DAT)
    d = parse_definition(path)
    assert d.region_values == (0, 255, 128)
    assert d.total_frames == 20
    np.testing.assert_array_equal(d.confusion_penalty, 1 - np.eye(3))
    assert [(f.frame_number, f.file_name, f.input_name) for f in d.labelled] == [
        (0, "cars1_01_gt.pgm", "cars1_01.ppm"), (19, "cars1_20_gt.pgm", "cars1_20.ppm")]


def test_parse_definition_errors_name_the_line(tmp_path):
    path = tmp_path / "xDef.dat"
    path.write_text(DAT.replace("Scale of region 1:\n255", "Scale of region 1:\nwhite"))
    with pytest.raises(DatasetError, match=r"xDef\.dat:8: expected the value of region 1 \(an integer\), got 'white'"):
        parse_definition(path)
    path.write_text(DAT.split("Frame number:")[0])
    with pytest.raises(DatasetError, match=r"xDef\.dat: ended early, expected 'Frame number'"):
        parse_definition(path)


def test_values_not_in_the_dat_are_found_and_counted():
    values = np.array([[0, 255, 128, 77], [255, 3, 128, 77]])
    assert unknown_values(values, (0, 255, 128)) == {77: 2, 3: 1}
    assert unknown_values(values, (0, 255, 128, 77, 3)) == {}
    # MoSegEval's zero-filled table (the loader's unknown_values='background')
    assert values_to_regions(values, (0, 255, 128)).tolist() == [[0, 1, 2, 0], [1, 0, 2, 0]]


def test_pgm_sequence(tmp_path):
    marked = np.zeros((fx.HEIGHT, fx.WIDTH), np.uint8)
    marked[5:10, 5:10] = 255
    marked[20:25, 30:35] = 128
    marked[0, :] = 77                       # a grey level the .dat does not define
    seq_dir = fx.write_moseg_sequence(tmp_path / "cars1", 4, [0, 255, 128], {0: marked, 2: marked[::-1]})
    with pytest.raises(DatasetError, match=r"cars1_01_gt\.pgm: 40 of 1200 pixels have values that cars1Def\.dat does "
                                           r"not define \(grey 77: 40 px; it defines \[0, 255, 128\]\)"):
        load_dataset("moseg", tmp_path)[0].frames[0]
    seq = load_dataset("moseg", tmp_path, unknown_values="background")[0]
    assert seq.meta["notes"] and "background" in seq.meta["notes"][0]
    assert seq.name == "cars1" and len(seq) == 4 and seq.frames.names == ["cars1_01", "cars1_02", "cars1_03", "cars1_04"]
    assert seq.meta["labelled_frames"] == [0, 2]
    K = seq.intrinsics  # paper defaults (0.5, 0.5, 1.0) in normalised units
    assert (K.fx, K.fy, K.cx, K.cy) == (fx.WIDTH, fx.HEIGHT, fx.WIDTH / 2, fx.HEIGHT / 2)
    f0, f1, f2, _ = seq.frames
    expected = np.zeros((fx.HEIGHT, fx.WIDTH), np.int32)
    expected[5:10, 5:10] = 1
    expected[20:25, 30:35] = 2
    np.testing.assert_array_equal(f0.instance_mask, expected)
    np.testing.assert_array_equal(f2.instance_mask, expected[::-1])
    assert f1.instance_mask is None and not f1.meta["labelled"]
    assert seq_dir.is_dir()


def test_ppm_colours(tmp_path):
    marked = np.zeros((fx.HEIGHT, fx.WIDTH, 3), np.uint8)
    marked[...] = (0, 0, 255)               # background region 0 is blue: value 255
    marked[2:6, 2:6] = (255, 0, 0)          # 255 * 65536 = 16711680 -> region 1
    marked[10:12, 10:12] = (0, 255, 0)      # 65280 -> region 2
    marked[20, 20] = (1, 2, 3)              # not in the .dat -> background
    fx.write_moseg_sequence(tmp_path / "people1", 3, [255, 16711680, 65280], {1: marked}, ext=".ppm", frame_ext=".png")
    with pytest.raises(DatasetError, match=r"people1_02_gt\.ppm: 1 of 1200 pixels .* \(66051 \(RGB 1, 2, 3\): 1 px;"):
        load_dataset("moseg", tmp_path / "people1")[0].frames[1]
    frame = load_dataset("moseg", tmp_path / "people1", unknown_values="background")[0].frames[1]
    assert frame.instance_mask[3, 3] == 1 and frame.instance_mask[10, 11] == 2
    assert frame.instance_mask[20, 20] == 0 and frame.instance_mask[0, 0] == 0
    assert (frame.instance_mask == 1).sum() == 16 and (frame.instance_mask == 2).sum() == 4


def test_input_file_name_and_bmf_order(tmp_path):
    marked = np.full((fx.HEIGHT, fx.WIDTH), 255, np.uint8)
    seq_dir = fx.write_moseg_sequence(tmp_path / "tennis", 3, [0, 255], {1: marked})
    # A .bmf frame list reverses the order: the .dat's input name still finds tennis_02.
    (seq_dir / "tennis.bmf").write_text("3 1\ntennis_03.jpg\ntennis_02.jpg\ntennis_01.jpg\n")
    seq = load_dataset("moseg", tmp_path)[0]
    assert seq.frames.names == ["tennis_03", "tennis_02", "tennis_01"]
    assert seq.meta["labelled_frames"] == [1]
    (seq_dir / "tennis.bmf").write_text("3 1\ntennis_03.jpg\ntennis_01.jpg\ntennis_02.jpg\n")
    seq = load_dataset("moseg", tmp_path)[0]
    assert seq.meta["labelled_frames"] == [2]
    assert (seq.frames[2].instance_mask == 1).all()


@pytest.mark.parametrize("name", ["/etc/cars1_01_gt.pgm", "../cars1_01_gt.pgm", "sub/../../x.pgm"])
def test_dat_and_bmf_naming_a_path_outside_the_dataset_are_refused_at_their_line(tmp_path, name):
    marked = np.full((fx.HEIGHT, fx.WIDTH), 255, np.uint8)
    seq_dir = fx.write_moseg_sequence(tmp_path / "cars1", 2, [0, 255], {0: marked})
    dat = seq_dir / "GroundTruth" / "cars1Def.dat"
    text = dat.read_text()
    dat.write_text(text.replace("cars1_01_gt.pgm", name))
    line = text.splitlines().index("cars1_01_gt.pgm") + 1
    with pytest.raises(DatasetError, match=rf"{dat}:{line}: '{name}' is outside the dataset folder"):
        load_dataset("moseg", tmp_path)
    dat.write_text(text)
    (seq_dir / "cars1.bmf").write_text(f"2 1\ncars1_01.jpg\n{name}\n")
    with pytest.raises(DatasetError, match=rf"cars1\.bmf:3: '{name}' is outside the dataset folder"):
        load_dataset("moseg", tmp_path)
