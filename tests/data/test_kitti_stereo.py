"""KITTI stereo 2012 / 2015 loaders on tiny datasets written in the official layouts."""
from __future__ import annotations


import numpy as np
import pytest

from sfmbench.data import check_dataset, load_dataset
from sfmbench.errors import DatasetError

import sfmbench_test_data_fixtures as fx  # registered by tests/conftest.py




def _disparity(seed):
    rng = np.random.default_rng(seed)
    d = np.round(rng.uniform(1.0, 90.0, size=(fx.HEIGHT, fx.WIDTH)) * 256) / 256
    d[rng.random(d.shape) < 0.3] = 0.0
    d[0, 0], d[0, 1] = 12.5, 0.0
    return d


@pytest.mark.parametrize("version", [2012, 2015])
def test_disparity_to_depth_exactly(tmp_path, version):
    disps = {"000000": _disparity(0), "000001": _disparity(1)}
    fx.write_kitti_stereo(tmp_path, version, disps)
    seqs = load_dataset(f"kitti_stereo_{version}", tmp_path)
    assert [s.name for s in seqs] == ["000000", "000001"]
    for seq in seqs:
        assert seq.baseline_m == pytest.approx(0.54)
        assert (seq.intrinsics.fx, seq.intrinsics.cx, seq.intrinsics.cy) == (fx.FX, fx.CX, fx.CY)
        assert len(seq) == 2 and len(seq.right_frames) == 2
        assert seq.frames.names == [f"{seq.name}_10", f"{seq.name}_11"]
        first, second = seq.frames
        disp = disps[seq.name]
        expected = np.zeros(disp.shape)
        expected[disp > 0] = fx.FX * 0.54 / disp[disp > 0]
        np.testing.assert_allclose(first.depth, expected, rtol=1e-6)
        assert first.depth[0, 0] == pytest.approx(100 * 0.54 / 12.5) and first.depth[0, 1] == 0.0
        np.testing.assert_array_equal(first.meta["disparity"], disp.astype(np.float32))
        assert second.depth is None and second.flow is None


def test_2012_uses_the_colour_pair_P2_P3(tmp_path):
    fx.write_kitti_stereo(tmp_path, 2012, {"000000": _disparity(0)})
    calib = tmp_path / "training" / "calib" / "000000.txt"
    text = calib.read_text()
    assert text.startswith("P0:")  # P0/P1 are the grey pair, with another baseline
    seq = load_dataset("kitti_stereo_2012", tmp_path)[0]
    assert seq.baseline_m == pytest.approx(fx.T2[0] - fx.T3[0])


def test_flow_and_obj_map_2015(tmp_path):
    rng = np.random.default_rng(3)
    flow = rng.uniform(-20, 20, size=(fx.HEIGHT, fx.WIDTH, 2))
    flow[5:8, 2:6] = np.nan
    obj = np.zeros((fx.HEIGHT, fx.WIDTH), np.uint8)
    obj[10:20, 5:15] = 1
    obj[2:6, 30:38] = 2
    fx.write_kitti_stereo(tmp_path, 2015, {"000007": _disparity(7)}, flows={"000007": flow}, obj_maps={"000007": obj})
    frame = load_dataset("kitti_stereo_2015", tmp_path)[0].frames[0]
    ok = np.all(np.isfinite(flow), axis=2)
    assert np.all(np.abs(frame.flow[ok] - flow[ok]) <= 1 / 128 + 1e-6)
    assert np.all(np.isnan(frame.flow[~ok]))
    np.testing.assert_array_equal(frame.instance_mask, obj.astype(np.int32))


def test_subset_folder_as_root_and_testing_split(tmp_path):
    base = fx.write_kitti_stereo(tmp_path, 2015, {"000000": _disparity(0)})
    assert load_dataset("kitti_stereo_2015", base)[0].name == "000000"
    with pytest.raises(DatasetError, match="testing missing"):
        load_dataset("kitti_stereo_2015", tmp_path, split="testing")


def test_missing_right_frame_and_calib_are_listed(tmp_path):
    base = fx.write_kitti_stereo(tmp_path, 2012, {"000000": _disparity(0), "000001": _disparity(1)})
    (base / "colored_1" / "000001_11.png").unlink()
    (base / "calib" / "000000.txt").unlink()
    report = check_dataset("kitti_stereo_2012", tmp_path)
    assert not report.ok
    assert any("colored_1/000001_11.png missing" in p for p in report.problems)
    assert any("calib/000000.txt missing" in p for p in report.problems)
    assert "colored_0/<6 digits>_10.png" in report.expected_layout


def test_missing_ground_truth_disparity_is_listed(tmp_path):
    # before, the frame loaded with depth None and the image scored nothing, unseen
    base = fx.write_kitti_stereo(tmp_path, 2015, {"000000": _disparity(0), "000001": _disparity(1)})
    (base / "disp_occ_0" / "000001_10.png").unlink()
    with pytest.raises(DatasetError, match=r"disp_occ_0/000001_10\.png missing \(the ground-truth disparity"):
        load_dataset("kitti_stereo_2015", tmp_path)
    fx.write_disparity_png(base / "disp_noc_0" / "000000_10.png", _disparity(2))
    fx.write_disparity_png(base / "disp_noc_0" / "000001_10.png", _disparity(3))
    assert len(load_dataset("kitti_stereo_2015", tmp_path, disparity="noc")) == 2  # the option's folder counts


def test_disparity_option_noc(tmp_path):
    base = fx.write_kitti_stereo(tmp_path, 2015, {"000000": _disparity(0)})
    noc = _disparity(9)
    fx.write_disparity_png(base / "disp_noc_0" / "000000_10.png", noc)
    frame = load_dataset("kitti_stereo_2015", tmp_path, disparity="noc")[0].frames[0]
    np.testing.assert_array_equal(frame.meta["disparity"], noc.astype(np.float32))
    with pytest.raises(DatasetError, match="disparity must be one of"):
        load_dataset("kitti_stereo_2015", tmp_path, disparity="all")
