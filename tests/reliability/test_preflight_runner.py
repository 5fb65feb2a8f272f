"""The runner's pre-flight: bad test files are refused before any row runs (no model is even
created), with every bad file listed; good data reaches the rows."""
from __future__ import annotations

import shutil

import numpy as np
import pytest
from PIL import Image

from sfmbench.errors import DatasetError
from sfmbench.io.images import write_png_u16
from sfmbench.runner import run as run_module
from sfmbench.suites import get_profile, get_suite

S15 = "kitti_stereo_2015/training"


def _truncate(path):
    path.write_bytes(path.read_bytes()[:200])


def _eight_bit(path):
    arr = np.asarray(Image.open(path))
    Image.fromarray(np.clip(arr // 256, 0, 255).astype(np.uint8)).save(path)


def _half_size(path):
    arr = np.asarray(Image.open(path)).astype(np.uint16)
    write_png_u16(path, arr[::2, ::2].copy())


@pytest.fixture
def models_created(monkeypatch):
    """Every model the runner creates is recorded (and would fail its row)."""
    created = []

    def create_model(name, **config):
        created.append(name)
        raise AssertionError(f"model {name} created although the test data is bad")

    monkeypatch.setattr(run_module, "create_model", create_model)
    return created


def _run(data, out):
    return run_module.run_suite(get_suite("kitti_depth"), get_profile("smoke"), out=out, data_root=data,
                                models=["const_depth"], progress=False, only_datasets=["kitti_stereo_2015"],
                                log=lambda msg: None)


def test_bad_test_files_are_refused_before_any_model_is_created(tiny_data, tmp_path, models_created):
    data = tmp_path / "data"
    shutil.copytree(tiny_data / "kitti_stereo_2015", data / "kitti_stereo_2015")
    truncated = data / S15 / "image_2" / "000000_11.png"
    eight_bit = data / S15 / "disp_occ_0" / "000000_10.png"
    small = data / S15 / "disp_occ_0" / "000001_10.png"
    _truncate(truncated)
    _eight_bit(eight_bit)
    _half_size(small)
    with pytest.raises(DatasetError) as info:
        _run(data, tmp_path / "out")
    message = str(info.value)
    assert models_created == []
    assert "3 problem(s) in the test data, found before computing anything" in message
    assert f"{truncated}: truncated PNG" in message
    assert f"{eight_bit}: ground-truth disparity (value / 256) must be a single-channel 16-bit PNG, got a 8-bit" in message
    h, w = np.asarray(Image.open(data / S15 / "image_2" / "000001_10.png")).shape[:2]
    assert f"{small}: ground-truth disparity (value / 256) is {w // 2}x{h // 2}, expected {w}x{h}" in message


def test_good_test_files_reach_the_rows(tiny_data, tmp_path, models_created):
    data = tmp_path / "data"
    shutil.copytree(tiny_data / "kitti_stereo_2015", data / "kitti_stereo_2015")
    run = _run(data, tmp_path / "out")
    assert models_created == ["const_depth"]   # the row was reached (and failed: the stand-in raises)
    assert run.rows[0].status == "failed"
