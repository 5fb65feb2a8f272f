"""Catalogue of malformed inputs: dataset layouts and command lines that are refused before
anything runs (exit 2, the file named). See catalogue.py for what every case asserts."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import sfmbench_test_catalogue as cat  # registered by tests/conftest.py
from sfmbench_test_catalogue import EXIT_BAD_INPUT, Case

FLOORS_DEPTH = "const_depth,layout_prior"


def _run(suite: str, models: str, *extra: str):
    return lambda data, out, tmp: ["run", "--suite", suite, "--profile", "smoke", "--data-root", str(data),
                                   "--models", models, "--out", str(out), "--no-progress", "--no-figures", *extra]


def _nothing(data: Path) -> None:
    pass


def _drop(rel: str):
    def corrupt(data: Path) -> None:
        path = data / rel
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    return corrupt


def _rewrite(rel: str, fn):
    def corrupt(data: Path) -> None:
        path = data / rel
        path.write_text(fn(path.read_text()))
    return corrupt


def _line(rel: str, index: int, text: str):
    def edit(content: str) -> str:
        lines = content.splitlines()
        lines[index] = text
        return "\n".join(lines) + "\n"
    return _rewrite(rel, edit)


def _key(rel: str, key: str, text: str | None):
    """The line of ``key`` replaced by ``text`` (dropped for None)."""
    def edit(content: str) -> str:
        lines = [text if ln.startswith(f"{key}:") else ln for ln in content.splitlines()]
        return "\n".join(ln for ln in lines if ln is not None) + "\n"
    return _rewrite(rel, edit)


S15 = "kitti_stereo_2015/training"
ODO = "kitti_odometry/sequences/00"

CASES = [
    Case("data-root-lacks-a-test-dataset", ("kitti_stereo_2012",), _drop("kitti_stereo_2012"),
         _run("kitti_depth", FLOORS_DEPTH), EXIT_BAD_INPUT, ("no kitti_stereo_2012 dataset there",)),
    Case("stereo-2015-without-calibration", ("kitti_stereo_2015",), _drop(f"{S15}/calib_cam_to_cam"),
         _run("kitti_depth", FLOORS_DEPTH), EXIT_BAD_INPUT, ("calib_cam_to_cam missing", "data_scene_flow_calib.zip")),
    Case("stereo-2015-calibration-with-a-short-row", ("kitti_stereo_2015",),
         _key(f"{S15}/calib_cam_to_cam/000000.txt", "P_rect_02", "P_rect_02: 1 2 3"),
         _run("kitti_depth", FLOORS_DEPTH), EXIT_BAD_INPUT, ("000000.txt: key 'P_rect_02' has 3 numbers, expected 12",)),
    Case("stereo-2015-calibration-with-a-key-twice", ("kitti_stereo_2015",),
         _rewrite(f"{S15}/calib_cam_to_cam/000001.txt", lambda t: t + "P_rect_03: 1 0 0 0 0 1 0 0 0 0 1 0\n"),
         _run("kitti_depth", FLOORS_DEPTH), EXIT_BAD_INPUT, ("000001.txt:", "key 'P_rect_03' appears a second time")),
    Case("stereo-2015-missing-ground-truth-disparity", ("kitti_stereo_2015",), _drop(f"{S15}/disp_occ_0/000001_10.png"),
         _run("kitti_depth", FLOORS_DEPTH), EXIT_BAD_INPUT, ("disp_occ_0/000001_10.png missing",)),
    Case("stereo-2015-monodepth-table-on-an-unknown-width", (), _nothing,
         _run("kitti_depth", FLOORS_DEPTH, "--data-option", "kitti_stereo_2015.calibration=monodepth"),
         EXIT_BAD_INPUT, ("is not in monodepth's KITTI width-to-focal table", "000000_10.png")),
    Case("odometry-pose-line-too-short", ("kitti_odometry",), _line("kitti_odometry/poses/00.txt", 1, "1 0 0"),
         _run("kitti_odometry", "identity_pose"), EXIT_BAD_INPUT, ("poses/00.txt:2",)),
    Case("odometry-pose-not-a-rotation", ("kitti_odometry",),
         _line("kitti_odometry/poses/00.txt", 2, "2 0 0 0 0 1 0 0 0 0 1 0"),
         _run("kitti_odometry", "identity_pose"), EXIT_BAD_INPUT, ("poses/00.txt:3: the 3x3 block is not a rotation",)),
    Case("odometry-times-not-numbers", ("kitti_odometry",), _line(f"{ODO}/times.txt", 0, "zero"),
         _run("kitti_odometry", "identity_pose"), EXIT_BAD_INPUT, ("times.txt:1",)),
    Case("odometry-calib-without-P2", ("kitti_odometry",),
         _key(f"{ODO}/calib.txt", "P2", None),
         _run("kitti_odometry", "identity_pose"), EXIT_BAD_INPUT, ("calib.txt: missing key 'P2'",)),
    Case("odometry-camera-that-does-not-exist", (), _nothing,
         _run("kitti_odometry", "identity_pose", "--data-option", "kitti_odometry.camera=7"),
         EXIT_BAD_INPUT, ("camera must be one of 0, 1, 2, 3 or 'auto'",)),
    Case("unknown-loader-option", (), _nothing,
         _run("kitti_odometry", "identity_pose", "--data-option", "kitti_odometry.camra=0"),
         EXIT_BAD_INPUT, ("no loader option 'camra'; did you mean camera?",)),
    Case("datasets-names-no-test-dataset", (), _nothing, _run("kitti_depth", FLOORS_DEPTH, "--datasets", "tum_rgbd"),
         EXIT_BAD_INPUT, ("--datasets tum_rgbd: no suite of kitti_depth tests it",)),
    Case("sequences-names-no-sequence", (), _nothing, _run("kitti_odometry", "identity_pose", "--sequences", "42"),
         EXIT_BAD_INPUT, ("--sequences 42: no such sequence in kitti_odometry",)),
    Case("results-folder-missing", (), _nothing,
         lambda data, out, tmp: _run("kitti_depth", FLOORS_DEPTH, "--results", f"x={tmp / 'nope'}")(data, out, tmp),
         EXIT_BAD_INPUT, ("nope is not a folder",)),
    Case("results-scale-of-another-task", (), _nothing,
         lambda data, out, tmp: _run("kitti_depth", FLOORS_DEPTH, "--results", f"x={data}:sim3")(data, out, tmp),
         EXIT_BAD_INPUT, ("whose rows take the scale protocols", "not sim3-aligned")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_catalogue_layout(case, tiny_data, tmp_path, capsys):
    cat.check_case(case, tiny_data, tmp_path, capsys)
