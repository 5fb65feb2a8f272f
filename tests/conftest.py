"""Shared fixtures.

Real data samples live in ``../shared/data`` beside the repository, one folder per sample (the
fixtures below name them: ``kitti_raw_tiny``, ``tum_trajectories``, ``tum_frame``,
``kitti_stereo_2015_sample``, ``kitti_odometry_00_poses``, ``tum_rgbd_sample``; the README's
"Tests and real data samples" says what each holds); ``SFMBENCH_SHARED_DATA`` points the same
tests at a user's own copy. Tests that need them skip with the reason when they are absent.
"""
from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

#: Helper modules (not tests) shared by test files. With pytest's importlib import mode the test
#: folders are not packages, so each helper is registered here once, under a unique name, before
#: any test module is imported: ``import sfmbench_test_data_fixtures as fx``.
TEST_HELPERS = {"sfmbench_test_data_fixtures": REPO_ROOT / "tests" / "data" / "fixtures.py",
                "sfmbench_test_pose_checks": REPO_ROOT / "tests" / "baselines" / "pose_checks.py",
                "sfmbench_test_sfmnet": REPO_ROOT / "tests" / "models" / "sfmnet_helpers.py",
                "sfmbench_test_catalogue": REPO_ROOT / "tests" / "reliability" / "catalogue.py",
                # the benchmark scripts whose scoring the tests check (not packages either)
                "sfmbench_bench_sfmnet_learning": REPO_ROOT / "benchmarks" / "sfmnet_learning.py",
                "sfmbench_bench_sfmnet_masks": REPO_ROOT / "benchmarks" / "sfmnet_masks.py"}


def _register_test_helpers() -> None:
    for name, path in TEST_HELPERS.items():
        if name in sys.modules:
            continue
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)


_register_test_helpers()


def shared_data_root() -> Path:
    env = os.environ.get("SFMBENCH_SHARED_DATA")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    root = shared_data_root()
    if not root.is_dir():
        pytest.skip(f"real data samples not found at {root} (set SFMBENCH_SHARED_DATA to a copy)")
    return root


@pytest.fixture(scope="session")
def kitti_raw_tiny(shared_data: Path) -> Path:
    path = shared_data / "kitti_raw_tiny"
    if not path.is_dir():
        pytest.skip(f"KITTI raw tiny sample not found at {path}")
    return path


@pytest.fixture(scope="session")
def tum_trajectories(shared_data: Path) -> Path:
    path = shared_data / "tum_trajectories"
    if not path.is_dir():
        pytest.skip(f"TUM trajectories not found at {path}")
    return path


@pytest.fixture(scope="session")
def tum_frame(shared_data: Path) -> Path:
    path = shared_data / "tum_frame"
    if not path.is_dir():
        pytest.skip(f"TUM frame not found at {path}")
    return path


def _sample(shared_data: Path, name: str, what: str) -> Path:
    path = shared_data / name
    if not path.is_dir():
        pytest.skip(f"{what} not found at {path}")
    return path


@pytest.fixture(scope="session")
def kitti_stereo_2015_sample(shared_data: Path) -> Path:
    return _sample(shared_data, "kitti_stereo_2015_sample", "KITTI stereo 2015 sample (frame 000046)")


@pytest.fixture(scope="session")
def kitti_odometry_00_poses(shared_data: Path) -> Path:
    return _sample(shared_data, "kitti_odometry_00_poses", "KITTI odometry 00 poses and times")


@pytest.fixture(scope="session")
def tum_rgbd_sample(shared_data: Path) -> Path:
    return _sample(shared_data, "tum_rgbd_sample", "TUM RGB-D freiburg1_xyz sample")
