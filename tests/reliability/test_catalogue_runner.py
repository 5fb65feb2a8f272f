"""Catalogue of malformed inputs, the runner's part: outputs that cannot be written (refused before
anything is computed, or stopping the run at the write that fails: exit 2, the path named), test
data that slips through to scoring (exit 3, the row not ok, the file named, never averaged over
silently), the cache and what an interrupted run left, and the exit status of rows that are
skipped or fail as a method's result. See catalogue.py for what every case asserts."""
from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

import sfmbench_test_catalogue as cat  # registered by tests/conftest.py
from sfmbench_test_catalogue import EXIT_BAD_INPUT, EXIT_OK, EXIT_ROW_FAILED, Case

FLOORS = "const_depth,layout_prior"
S15 = "kitti_stereo_2015/training"
ODO = "kitti_odometry/sequences/00"
TUM = "tum_rgbd/rgbd_dataset_freiburg3_synth_360"
TUM_SEQUENCES = ("--sequences", "synth_360,synth_plant")
#: A temporary file as an interrupted atomic write leaves it (mkstemp's 8 random characters).
STALE = ".a1b2c3d4e5f6.npz.q7r8s9t0.tmp"


def _run(suite: str, models: str, *extra: str, out: str | None = None):
    """``sfmbench run`` on the case's data; ``out`` relative to the case's folder (default: out)."""
    def argv(data, default_out, tmp):
        target = tmp / out if out else default_out
        return ["run", "--suite", suite, "--profile", "smoke", "--data-root", str(data), "--models", models,
                "--out", str(target), "--no-progress", "--no-figures", *extra]
    return argv


def _nothing(data: Path) -> None:
    pass


def _in_case_folder(rel: str, what: str = "file"):
    """Make ``<case folder>/<rel>`` (beside the data root) a file, or its parent a folder and it a file."""
    def corrupt(data: Path) -> None:
        path = data.parent / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("not a folder\n")
    return corrupt


def _truncate(rel: str):
    def corrupt(data: Path) -> None:
        path = data / rel
        raw = path.read_bytes()
        path.write_bytes(raw[: len(raw) // 2])
    return corrupt


def _png(rel: str, fn):
    """Rewrite the PNG ``rel`` as ``fn(array as stored)`` (dtype and size as fn returns them)."""
    def corrupt(data: Path) -> None:
        from PIL import Image

        path = data / rel
        with Image.open(path) as img:
            arr = np.asarray(img)
        Image.fromarray(fn(arr)).save(path)
    return corrupt


def _after_a_run(argv, then):
    """Run the case's own command once (into its out folder), then ``then(out)``."""
    def corrupt(data: Path) -> None:
        from sfmbench.cli.main import main

        assert main(argv(data, data.parent / "out", data.parent)) == EXIT_OK
        then(data.parent / "out")
    return corrupt


def _halve_a_cache_entry(out: Path) -> None:
    npz = sorted((out / ".cache" / "predictions").glob("*.npz"))[0]
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])


def _stale(rel: str):
    """A temporary file an atomic write killed an hour ago left at ``<out>/<rel>``."""
    def corrupt(data: Path) -> None:
        path = data.parent / "out" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"")
        old = time.time() - 3600
        os.utime(path, (old, old))
    return corrupt


DEPTH = _run("kitti_depth", FLOORS)
#: a pre-flight check of the test data may refuse these before computing (2); a run scores the rest (3)
SLIPS = (EXIT_BAD_INPUT,)

CASES = [
    # --- the output cannot be written: refused before any data or model, the path named ---------
    Case("out-is-a-file", (), _in_case_folder("out"), DEPTH, EXIT_BAD_INPUT,
         ("/out is a file, expected a folder: cannot write the results into ", "(give --out a folder)")),
    Case("out-inside-a-file", (), _in_case_folder("afile"), _run("kitti_depth", FLOORS, out="afile/out"),
         EXIT_BAD_INPUT, ("/afile is a file, expected a folder: cannot write the results into ", "/afile/out/.cache")),
    Case("out-cache-folder-is-a-file", (), _in_case_folder("out/.cache"), DEPTH, EXIT_BAD_INPUT,
         ("/out/.cache is a file, expected a folder",)),
    Case("out-suite-folder-is-a-file", (), _in_case_folder("out/kitti_depth"), DEPTH, EXIT_BAD_INPUT,
         ("/out/kitti_depth is a file, expected a folder",)),
    # --- a write fails in the middle of the run: it stops there, naming the file ---------------
    Case("cache-predictions-folder-is-a-file", (), _in_case_folder("out/.cache/predictions"), DEPTH, EXIT_BAD_INPUT,
         ("/out/.cache/predictions/", ".npz: cannot write: a part of the path is a file, not a folder",
          "rerun the same command: finished results are kept")),
    Case("export-folder-is-a-file", (), _in_case_folder("out/kitti_depth/predictions"), DEPTH, EXIT_BAD_INPUT,
         ("/out/kitti_depth/predictions/const_depth/kitti_stereo_2012/000000_10.npy: cannot write: a part of the "
          "path is a file, not a folder",)),
    # --- test data that slips through to scoring: the frame named, the row not ok -------------
    Case("truncated-test-image", ("kitti_stereo_2015",), _truncate(f"{S15}/image_2/000001_10.png"), DEPTH,
         EXIT_ROW_FAILED, ("image_2/000001_10.png",), row="const_depth",
         or_exit=SLIPS),
    Case("truncated-right-image-read-by-the-method", ("kitti_stereo_2015",),
         _truncate(f"{S15}/image_3/000001_10.png"), _run("kitti_depth", "opencv_sgbm"), EXIT_ROW_FAILED,
         ("image_3/000001_10.png",), row="opencv_sgbm",
         or_exit=SLIPS),
    Case("truncated-disparity", ("kitti_stereo_2015",), _truncate(f"{S15}/disp_occ_0/000001_10.png"), DEPTH,
         EXIT_ROW_FAILED, ("disp_occ_0/000001_10.png",), row="layout_prior", or_exit=SLIPS),
    Case("8-bit-disparity", ("kitti_stereo_2015",),
         _png(f"{S15}/disp_occ_0/000000_10.png", lambda a: np.clip(a // 256, 0, 255).astype(np.uint8)), DEPTH,
         EXIT_ROW_FAILED, ("disp_occ_0/000000_10.png",), row="const_depth", or_exit=SLIPS),
    Case("wrong-size-disparity", ("kitti_stereo_2015",),
         _png(f"{S15}/disp_occ_0/000001_10.png", lambda a: a[:-8, :-8].copy()), DEPTH, EXIT_ROW_FAILED,
         ("disp_occ_0/000001_10.png",), row="const_depth", or_exit=SLIPS),
    Case("all-zero-disparity", ("kitti_stereo_2015",),
         _png(f"{S15}/disp_occ_0/000001_10.png", lambda a: np.zeros_like(a)), DEPTH, EXIT_ROW_FAILED,
         ("disp_occ_0/000001_10.png",), row="const_depth", or_exit=SLIPS),
    Case("truncated-object-map", ("kitti_stereo_2015",), _truncate(f"{S15}/obj_map/000000_10.png"), DEPTH,
         EXIT_ROW_FAILED, ("obj_map/000000_10.png",), row="const_depth", or_exit=SLIPS),
    Case("truncated-tum-depth", ("tum_rgbd",), _truncate(f"{TUM}/depth/1341840359.029742.png"),
         _run("tum_pose", "identity_pose", *TUM_SEQUENCES), EXIT_ROW_FAILED, ("depth/1341840359.029742.png",),
         row="identity_pose", or_exit=SLIPS),
    Case("truncated-odometry-image", ("kitti_odometry",), _truncate(f"{ODO}/image_2/000001.png"),
         _run("kitti_odometry", "opencv_vo"), EXIT_ROW_FAILED, ("image_2/000001.png",), row="opencv_vo",
         or_exit=SLIPS),
    # --- the cache and what an interrupted run left ---------------------------------------------
    Case("damaged-cache-entry", (), _after_a_run(DEPTH, _halve_a_cache_entry), DEPTH, EXIT_OK,
         ("/out/.cache/predictions/", ".npz: damaged cache entry", "moved aside (.damaged) and computed again")),
    Case("stale-temporary-in-the-cache", (), _stale(f".cache/predictions/{STALE}"), DEPTH, EXIT_OK,
         (f"removed 1 temporary file(s) an interrupted run left (first: ", f"/out/.cache/predictions/{STALE})"),
         extra={"gone": f"out/.cache/predictions/{STALE}"}),
    Case("stale-temporary-in-the-suite-folder", (), _stale("kitti_depth/.table.md.zz00yy11.tmp"), DEPTH, EXIT_OK,
         ("/out/kitti_depth/.table.md.zz00yy11.tmp)",), extra={"gone": "out/kitti_depth/.table.md.zz00yy11.tmp"}),
    # --- what a row's status means for the exit status -----------------------------------------
    Case("a-skipped-row-is-not-a-failure", (), _nothing, _run("kitti_depth", "const_depth,identity_pose"), EXIT_OK,
         ("skipped because identity_pose does not predict depth",)),
    Case("a-method-that-fails-on-a-sequence", (), _nothing, _run("tum_pose", "colmap", *TUM_SEQUENCES),
         EXIT_ROW_FAILED, ("Failed sequences (the method's result):", "rgbd_dataset_freiburg3_synth_360"),
         row="colmap"),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_catalogue_runner(case, tiny_data, tmp_path, capsys):
    cat.check_case(case, tiny_data, tmp_path, capsys)
    if "gone" in case.extra:
        assert not (tmp_path / case.extra["gone"]).exists()


def _mount(args: list[str]) -> str | None:
    """Run ``mount args``; the reason it failed, or None."""
    res = subprocess.run(["mount", *args], capture_output=True, text=True)
    return None if res.returncode == 0 else (res.stderr.strip() or f"mount exited {res.returncode}")


MOUNTED = {   # id -> (mount arguments after the folder, or a bind, the expected names)
    "out-on-a-read-only-file-system": ("bind-ro", ("/disk/out/.cache", "cannot write: the file system is read-only")),
    "out-on-a-full-disk": (["-t", "tmpfs", "-o", "size=512k", "tmpfs"],
                           ("/disk/out/.cache/.sfmbench-write-probe.", ": cannot write: no space left on the device")),
}


@pytest.mark.parametrize("case_id", list(MOUNTED))
def test_catalogue_runner_on_a_mounted_file_system(case_id, tiny_data, tmp_path, capsys):
    """We run as root, which permission bits do not stop: a read-only bind mount and a tiny tmpfs are
    real refusals. Skipped where this machine does not let us mount."""
    how, names = MOUNTED[case_id]
    disk = tmp_path / "disk"
    disk.mkdir()
    if how == "bind-ro":
        why = _mount(["--bind", str(disk), str(disk)])
        if why is None and (why := _mount(["-o", "remount,bind,ro", str(disk)])) is not None:
            subprocess.run(["umount", str(disk)], capture_output=True)
    else:
        why = _mount([*how, str(disk)])
    if why is not None:
        pytest.skip(f"cannot mount here ({why}); the cases with a path through a file cover an unwritable --out")
    try:
        case = Case(case_id, (), _nothing, _run("kitti_depth", FLOORS, out="disk/out"), EXIT_BAD_INPUT, names)
        cat.check_case(case, tiny_data, tmp_path, capsys)
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)
