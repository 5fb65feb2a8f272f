"""KITTI stereo 2012 / 2015 loaders on tiny datasets written in the official layouts."""
from __future__ import annotations


import numpy as np
import pytest

from sfmbench.data import check_dataset, load_dataset
from sfmbench.data.kitti_stereo import FLOW_NOC_META_KEY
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
    assert FLOW_NOC_META_KEY not in frame.meta          # no flow_noc file: no non-occluded subset
    # with flow_noc (its valid pixels a subset of flow_occ's) the loader gives that subset
    from sfmbench.data.kitti_flow import write_flow_png

    noc = ok.copy()
    noc[:, :4] = False
    write_flow_png(tmp_path / "training" / "flow_noc" / "000007_10.png", flow, noc)
    frame = load_dataset("kitti_stereo_2015", tmp_path)[0].frames[0]
    np.testing.assert_array_equal(frame.meta[FLOW_NOC_META_KEY], noc)
    assert load_dataset("kitti_stereo_2015", tmp_path, flow="noc")[0].frames[0].meta.get(FLOW_NOC_META_KEY) is None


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


# --- calibration: the benchmark's files, monodepth's width table, one file for all ------------

def test_missing_calibration_names_the_download_and_the_options(tmp_path):
    base = fx.write_kitti_stereo(tmp_path, 2015, {"000000": _disparity(0)})
    import shutil

    shutil.rmtree(base / "calib_cam_to_cam")
    report = check_dataset("kitti_stereo_2015", tmp_path)
    assert not report.ok and len(report.problems) == 1
    problem = report.problems[0]
    assert "data_scene_flow_calib.zip" in problem and "training/calib_cam_to_cam/" in problem
    assert "calibration='monodepth'" in problem and "--data-option kitti_stereo_2015.calibration" in problem
    with pytest.raises(DatasetError, match="data_scene_flow_calib.zip"):
        load_dataset("kitti_stereo_2015", tmp_path)
    base12 = fx.write_kitti_stereo(tmp_path / "k12", 2012, {"000000": _disparity(0)})
    shutil.rmtree(base12 / "calib")
    with pytest.raises(DatasetError, match=r"data_stereo_flow_calib\.zip.*training/calib/"):
        load_dataset("kitti_stereo_2012", tmp_path / "k12")


def test_monodepth_table_refuses_a_width_it_does_not_know(tmp_path):
    fx.write_kitti_stereo(tmp_path, 2015, {"000000": _disparity(0)})
    with pytest.raises(DatasetError, match=rf"width {fx.WIDTH} px is not in monodepth's.*1224, 1238, 1241, 1242"):
        load_dataset("kitti_stereo_2015", tmp_path, calibration="monodepth")


def test_one_calibration_file_for_every_image(tmp_path):
    disps = {"000000": _disparity(0), "000001": _disparity(1)}
    fx.write_kitti_stereo(tmp_path, 2015, disps)
    own = load_dataset("kitti_stereo_2015", tmp_path)
    # the per-image file of 000000, given for every image, reproduces the per-image calibration
    given = load_dataset("kitti_stereo_2015", tmp_path,
                         calibration=tmp_path / "training" / "calib_cam_to_cam" / "000000.txt")
    for a, b in zip(own, given):
        assert a.intrinsics == b.intrinsics and a.baseline_m == pytest.approx(b.baseline_m)
        np.testing.assert_array_equal(a.frames[0].depth, b.frames[0].depth)
        assert a.meta["notes"] == () and b.meta["notes"][0].startswith("calibration: calibration file")
    with pytest.raises(DatasetError, match="calibration file .*nowhere.txt not found"):
        load_dataset("kitti_stereo_2015", tmp_path, calibration=tmp_path / "nowhere.txt")
    bad = tmp_path / "bad.txt"
    bad.write_text("K: 1 2 3\n")
    with pytest.raises(DatasetError, match="bad.txt: expected a calib_cam_to_cam.txt"):
        load_dataset("kitti_stereo_2015", tmp_path, calibration=bad)


def test_a_t_plus_1_frame_is_optional_but_comes_as_a_stereo_pair(tmp_path):
    base = fx.write_kitti_stereo(tmp_path, 2015, {"000000": _disparity(0), "000001": _disparity(1)})
    for side in ("image_2", "image_3"):
        (base / side / "000001_11.png").unlink()
    seqs = load_dataset("kitti_stereo_2015", tmp_path)
    assert [len(s) for s in seqs] == [2, 1] and seqs[1].frames.names == ["000001_10"]
    assert len(seqs[1].right_frames) == 1
    report = check_dataset("kitti_stereo_2015", tmp_path)
    assert report.ok and "1 of 2 sequence(s) have a single frame (e.g. 000001)" in report.summary
    (base / "image_3" / "000000_11.png").unlink()
    report = check_dataset("kitti_stereo_2015", tmp_path)
    assert not report.ok
    assert any("image_3/000000_11.png missing (its stereo partner" in p for p in report.problems)


# --- the real KITTI 2015 frame 000046 (no calibration, no _11 frame) ----------------------------

REAL_ID = "000046"
#: monodepth's focal for 1242-pixel images and the fx of P_rect_02 of 2011_09_26 (KITTI raw)
FX_1242 = 721.5377


def test_real_2015_frame_is_refused_without_calibration(kitti_stereo_2015_sample):
    report = check_dataset("kitti_stereo_2015", kitti_stereo_2015_sample)
    assert not report.ok and "data_scene_flow_calib.zip" in report.problems[0]


def test_real_2015_frame_with_monodepths_width_table(kitti_stereo_2015_sample):
    from sfmbench.data.kitti_flow import read_disparity_png

    seq, = load_dataset("kitti_stereo_2015", kitti_stereo_2015_sample, calibration="monodepth")
    assert seq.name == REAL_ID and len(seq) == 1 and len(seq.right_frames) == 1
    assert (seq.intrinsics.width, seq.intrinsics.height) == (1242, 375)
    assert seq.intrinsics.fx == FX_1242 and seq.baseline_m == 0.54
    assert "monodepth's width-to-focal table" in seq.meta["notes"][0]
    frame = seq.frames[0]
    disp = read_disparity_png(kitti_stereo_2015_sample / "training" / "disp_occ_0" / f"{REAL_ID}_10.png")
    valid = disp > 0
    # the sample's README gives the fraction of pixels with a disparity
    assert valid.mean() == pytest.approx(0.118, abs=1e-3)
    np.testing.assert_allclose(frame.depth[valid], FX_1242 * 0.54 / disp[valid], rtol=1e-6)
    assert np.all(frame.depth[~valid] == 0)
    # one known pixel: the first valid one in row-major order, disparity 14660 / 256 px
    assert disp[126, 342] == pytest.approx(14660 / 256)
    assert frame.depth[126, 342] == pytest.approx(FX_1242 * 0.54 * 256 / 14660, rel=1e-6)


def test_real_2015_frame_with_the_drives_own_calibration_file(kitti_stereo_2015_sample, kitti_raw_tiny):
    calib = kitti_raw_tiny / "2011_09_26" / "calib_cam_to_cam.txt"
    seq, = load_dataset("kitti_stereo_2015", kitti_stereo_2015_sample, calibration=calib)
    assert (seq.intrinsics.fx, seq.intrinsics.cx, seq.intrinsics.cy) == (FX_1242, 609.5593, 172.854)
    # the rig's own baseline from P_rect_02 / P_rect_03: 0.4485728e2/fx + 3.395242e2/fx
    assert seq.baseline_m == pytest.approx((44.85728 + 339.5242) / FX_1242, rel=1e-9)
    mono, = load_dataset("kitti_stereo_2015", kitti_stereo_2015_sample, calibration="monodepth")
    assert (mono.intrinsics.cx, mono.intrinsics.cy) == (seq.intrinsics.cx, seq.intrinsics.cy)


def test_data_check_cli_takes_the_calibration_option(kitti_stereo_2015_sample, capsys):
    from sfmbench.cli.main import main

    assert main(["data", "check", str(kitti_stereo_2015_sample), "--format", "kitti_stereo_2015"]) == 1
    assert "data_scene_flow_calib.zip" in capsys.readouterr().out
    assert main(["data", "check", str(kitti_stereo_2015_sample), "--format", "kitti_stereo_2015",
                 "--option", "calibration=monodepth"]) == 0
    out = capsys.readouterr().out
    assert "note: calibration: monodepth's width-to-focal table (fx 721.5377 px for width 1242)" in out
    assert main(["data", "check", str(kitti_stereo_2015_sample), "--format", "kitti_stereo_2015",
                 "--option", "calib=monodepth"]) == 2
    assert "no loader option 'calib'; did you mean calibration?" in capsys.readouterr().err
