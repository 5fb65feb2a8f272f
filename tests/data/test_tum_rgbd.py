"""TUM RGB-D loader: the real frame's depth, associate.py's matching, and tiny sequences."""
from __future__ import annotations


import numpy as np
import pytest
from PIL import Image

from sfmbench.data import check_dataset, load_dataset
from sfmbench.data.tum_rgbd import associate, read_depth, read_file_list
from sfmbench.errors import DatasetError

import sfmbench_test_data_fixtures as fx  # registered by tests/conftest.py




def test_real_depth_frame_decodes_to_metres(tum_frame):
    path = tum_frame / "TUM_depth.png"
    raw = np.asarray(Image.open(path)).astype(np.float64)
    depth = read_depth(path)
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    np.testing.assert_array_equal(depth, (raw / 5000.0).astype(np.float32))  # hand computation
    valid = depth > 0
    assert np.array_equal(valid, raw > 0)
    assert 0.1 * depth.size < valid.sum() < depth.size
    assert 0.3 < depth[valid].min() and depth[valid].max() < 10.0  # a Kinect's range
    assert 0.5 < np.median(depth[valid]) < 5.0


def _reference_associate(first, second, offset, max_difference):
    """associate.py's loop, written out as the benchmark does (all pairs)."""
    first_keys, second_keys = list(first), list(second)
    potential = sorted((abs(a - (b + offset)), a, b) for a in first_keys for b in second_keys
                       if abs(a - (b + offset)) < max_difference)
    matches = []
    for _diff, a, b in potential:
        if a in first_keys and b in second_keys:
            first_keys.remove(a)
            second_keys.remove(b)
            matches.append((a, b))
    return sorted(matches)


def test_associate_hand_worked_example():
    rgb = dict.fromkeys([1.000, 1.033, 1.066, 1.100, 1.200])
    depth = dict.fromkeys([1.010, 1.030, 1.045, 1.250])
    # Candidates under 0.02 s: (1.033, 1.030) 0.003, (1.000, 1.010) 0.010, (1.033, 1.045) 0.012.
    # Greedy: 1.033 takes 1.030 first, so (1.033, 1.045) is refused; 1.066 is 0.021 s from
    # 1.045 (beyond 0.02) and left out, as are 1.100 and 1.200.
    assert associate(rgb, depth) == [(1.000, 1.010), (1.033, 1.030)]


def test_associate_is_greedy_by_difference_not_by_order():
    # Taking rgb stamps in order would pair 2.000 with 2.010; the closest pair goes first.
    assert associate(dict.fromkeys([2.000, 2.012]), dict.fromkeys([2.010])) == [(2.012, 2.010)]


def test_associate_offset_and_radius():
    rgb, depth = dict.fromkeys([1.0, 2.0]), dict.fromkeys([0.9, 1.95])
    assert associate(rgb, depth, offset=0.1) == [(1.0, 0.9)]
    assert associate(rgb, depth, max_difference=0.06) == [(2.0, 1.95)]


def test_associate_matches_the_all_pairs_reference():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = dict.fromkeys(np.round(np.sort(rng.uniform(0, 3, 60)), 4).tolist())
        b = dict.fromkeys(np.round(np.sort(rng.uniform(0, 3, 50)), 4).tolist())
        offset = float(rng.uniform(-0.01, 0.01))
        assert associate(a, b, offset, 0.02) == _reference_associate(a, b, offset, 0.02)


GT = """# ground truth trajectory
# timestamp tx ty tz qx qy qz qw
1.001 1.0 2.0 3.0 0 0 0 1
1.040 4.0 5.0 6.0 0 0 1 0
"""


def test_sequence_pairs_depth_and_groundtruth(tmp_path):
    rgb = [1.000, 1.033, 1.066, 1.100, 1.200]
    depth = [1.010, 1.030, 1.045, 1.205]
    values = {1.010: np.full((fx.HEIGHT, fx.WIDTH), 6000, np.uint16)}
    values[1.010][0, 0] = 0
    fx.write_tum_sequence(tmp_path / "rgbd_dataset_freiburg1_desk", rgb, depth, depth_values=values, groundtruth=GT)
    seq = load_dataset("tum_rgbd", tmp_path)[0]
    assert seq.name == "rgbd_dataset_freiburg1_desk"
    assert seq.frames.names == ["1.000000", "1.033000", "1.200000"]
    f0, f1, f2 = seq.frames
    assert f0.timestamp == 1.0 and f0.meta["depth_timestamp"] == 1.010
    assert f0.depth[0, 0] == 0.0 and f0.depth[1, 1] == pytest.approx(1.2)  # 6000 / 5000
    assert f1.meta["depth_timestamp"] == 1.030
    np.testing.assert_allclose(f0.world_from_cam[:3, 3], [1, 2, 3])      # gt 1.001 is 1 ms away
    np.testing.assert_allclose(f1.world_from_cam[:3, 3], [4, 5, 6])      # gt 1.040 is 7 ms away
    np.testing.assert_allclose(f1.world_from_cam[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    assert f2.world_from_cam is None                                       # nearest gt 160 ms away
    K = seq.intrinsics  # published for 640x480, scaled to these 40x30 images: s = 1/16
    assert (K.fx, K.fy) == pytest.approx((517.3 / 16, 516.5 / 16))
    assert (K.cx, K.cy) == pytest.approx(((318.6 + 0.5) / 16 - 0.5, (255.3 + 0.5) / 16 - 0.5))
    assert K.distortion == (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
    assert (K.width, K.height) == (fx.WIDTH, fx.HEIGHT)


def test_groundtruth_on_another_clock_is_refused(tmp_path):
    # a groundtruth.txt whose stamps meet no frame (another sequence's, or shifted) used to give
    # every frame world_from_cam None without a word
    shifted = GT.replace("1.001 ", "101.001 ").replace("1.040 ", "101.040 ")
    fx.write_tum_sequence(tmp_path / "rgbd_dataset_freiburg1_desk", [1.000, 1.033], [1.010, 1.030], groundtruth=shifted)
    with pytest.raises(DatasetError, match=r"groundtruth\.txt: no ground-truth stamp within 0\.02 s of any of the 2 "
                                           r"associated RGB frames \(ground truth 101\.001\.\.101\.040 s, RGB 1\.000\.\.1\.033 s\)"):
        load_dataset("tum_rgbd", tmp_path)


@pytest.mark.parametrize("name, expected, dist", [
    ("rgbd_dataset_freiburg2_desk", (520.9, 521.0, 325.1, 249.7), 5),
    ("rgbd_dataset_freiburg3_teddy", (535.4, 539.2, 320.1, 247.6), 0),
    ("my_room", (525.0, 525.0, 319.5, 239.5), 0),
])
def test_intrinsics_by_name(tmp_path, name, expected, dist):
    fx.write_tum_sequence(tmp_path / name, [1.0], [1.0], width=640, height=480)
    K = load_dataset("tum_rgbd", tmp_path / name)[0].intrinsics  # a sequence folder as root
    assert (K.fx, K.fy, K.cx, K.cy) == expected and len(K.distortion) == dist


def test_read_file_list_like_associate_py(tmp_path):
    path = tmp_path / "rgb.txt"
    path.write_text("# comment\n1.5 rgb/1.5.png\n2.5,rgb/2.5.png\n3.5\n\n 4.5 x\n")
    assert read_file_list(path) == {1.5: ["rgb/1.5.png"], 2.5: ["rgb/2.5.png"], 4.5: ["x"]}
    path.write_text("abc rgb/x.png\n")
    with pytest.raises(DatasetError, match=r"rgb\.txt:1: expected '<timestamp> <data\.\.\.>'"):
        read_file_list(path)


def test_split_selects_sequences(tmp_path):
    for name in ("rgbd_dataset_freiburg3_a", "rgbd_dataset_freiburg3_b"):
        fx.write_tum_sequence(tmp_path / name, [1.0, 2.0], [1.0, 2.0])
    assert [s.name for s in load_dataset("tum_rgbd", tmp_path)] == ["rgbd_dataset_freiburg3_a", "rgbd_dataset_freiburg3_b"]
    assert [s.name for s in load_dataset("tum_rgbd", tmp_path, split="rgbd_dataset_freiburg3_b")] == ["rgbd_dataset_freiburg3_b"]


GT_DUPLICATE = GT + "1.001 7.0 8.0 9.0 0 0 0 1\n"   # line 5 repeats line 3's stamp


def test_groundtruth_is_validated_not_repaired(tmp_path):
    folder = fx.write_tum_sequence(tmp_path / "rgbd_dataset_freiburg1_desk", [1.000, 1.033], [1.010, 1.030],
                                   groundtruth=GT_DUPLICATE)
    gt = folder / "groundtruth.txt"
    with pytest.raises(DatasetError, match=rf"{gt}:5: timestamp 1\.001000 repeats line 3 \(expected strictly "
                                           r"increasing timestamps; load with groundtruth='as_evaluate_rpe'"):
        load_dataset("tum_rgbd", tmp_path)
    seq = load_dataset("tum_rgbd", tmp_path, groundtruth="as_evaluate_rpe")[0]
    np.testing.assert_allclose(seq.frames[0].world_from_cam[:3, 3], [7, 8, 9])   # the script's last line
    assert seq.meta["notes"] == (f"{gt} read as evaluate_rpe.py does (stamps sorted, a repeated stamp keeps its last "
                                 "line): 1 repeated-stamp line(s) dropped, 1 line(s) out of order",)
    gt.write_text("# ground truth trajectory\n")
    with pytest.raises(DatasetError, match=rf"{gt}: no poses \(expected"):
        load_dataset("tum_rgbd", tmp_path, groundtruth="as_evaluate_rpe")
    with pytest.raises(DatasetError, match="groundtruth must be one of strict, as_evaluate_rpe"):
        load_dataset("tum_rgbd", tmp_path, groundtruth="sorted")


@pytest.mark.parametrize("entry", ["/tmp/rgb/1.000000.png", "../x/rgb/1.000000.png", "rgb/../../1.000000.png"])
def test_lists_naming_a_path_outside_the_sequence_are_refused_at_their_line(tmp_path, entry):
    folder = fx.write_tum_sequence(tmp_path / "s", [1.0, 2.0], [1.0, 2.0])
    text = (folder / "rgb.txt").read_text()
    (folder / "rgb.txt").write_text(text.replace("1.000000 rgb/1.000000.png", f"1.000000 {entry}"))
    report = check_dataset("tum_rgbd", tmp_path)
    assert report.problems == [f"{folder / 'rgb.txt'}:4: '{entry}' is outside the sequence folder {folder} (an "
                               "absolute path or '..'); expected a path relative to it, like rgb/<timestamp>.png"]


def test_a_list_repeating_a_stamp_is_refused(tmp_path):
    folder = fx.write_tum_sequence(tmp_path / "s", [1.0, 2.0], [1.0, 2.0])
    with open(folder / "depth.txt", "a") as f:
        f.write("1.000000 depth/2.000000.png\n")
    with pytest.raises(DatasetError, match=r"depth\.txt:6: timestamp 1\.000000 repeats line 4"):
        load_dataset("tum_rgbd", tmp_path)
