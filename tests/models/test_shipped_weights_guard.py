"""A guard against silent drift of the shipped weights (sfmbench/weights/): each checkpoint still
predicts on the probe frame what its manifest recorded (1e-4), its row's configuration is still the
one it was trained with (else every run would train instead of loading it), and every SfM-Net row
of the suites' default profile that the package ships weights for has them. A change that moves a
shipped row's output retrains and commits new weights (benchmarks/shipped_weights.py)."""
from __future__ import annotations

import pytest

from sfmbench.registry import create_model
from sfmbench.runner import shipped as SH
from sfmbench.runner.cache import to_plain

INDEX = SH.load_index()
#: the fits the package ships weights for, by file name
TUM_ROOMS = ("360", "desk", "desk2", "plant", "teddy")
SHIPPED = {
    "kitti_raw-sfmnet_stereo-stereo", "kitti_raw-sfmnet_seq_masks-seq_masks", "kitti_raw-sfmnet_seq_nomasks-seq_nomasks",
    "kitti_raw-sfmnet_seq_masks-seq_masks_stereo_loss", "kitti_raw-sfmnet_seq_nomasks-seq_nomasks_stereo_loss",
    "kitti_raw-const_depth", "kitti_raw-layout_prior", "moseg-sfmnet_seq_masks-seq_masks",
    *(f"tum_rgbd-sfmnet_seq_masks-depth_supervised-rgbd_dataset_freiburg3_synth_{room}" for room in TUM_ROOMS),
}
MIB = 2**20


def test_the_package_ships_the_weights_it_names_within_their_size():
    assert {s.path.stem for s in INDEX} == SHIPPED
    # tum_pose's five per-room fits are the bulk; the rest stays within 25 MiB
    assert sum(s.path.stat().st_size for s in INDEX if not s.path.stem.startswith("tum_rgbd")) <= 25 * MIB
    assert sum(s.path.stat().st_size for s in INDEX) <= 60 * MIB


@pytest.mark.parametrize("shipped", INDEX, ids=[s.path.stem for s in INDEX])
def test_a_shipped_checkpoint_predicts_what_its_manifest_recorded(shipped):
    m = shipped.manifest
    assert SH.probe_differences(m["probe"], SH.probe_values(m["model"], m["row_config"], shipped.path)) == []


@pytest.mark.parametrize("shipped", INDEX, ids=[s.path.stem for s in INDEX])
def test_its_row_still_has_the_configuration_it_was_trained_with(shipped):
    m = shipped.manifest
    assert m["key"] == SH.fit_key(m["model"], m["method_config"], m["seed"], m["fit"])
    assert to_plain(create_model(m["model"], **m["row_config"]).config()) == m["method_config"]
    from sfmbench.runner.run import row_config
    from sfmbench.suites import SUITES

    # every suite with this row on this fit's data is named, so a suite added later is checked too
    assert m["suites"] == SH.serving_suites(m["row"], m["fit"])
    for suite in m["suites"]:   # the row as the runner builds it for the default profile
        spec = next(s for s in SUITES[suite].methods if s.label == m["row"])
        assert to_plain(row_config(spec, "default")) == m["row_config"], suite


def test_every_shipped_file_is_package_data():
    """A non-editable install (the README's first command) copies only the package-data patterns:
    a shipped file outside them would be missing there and every learned row would fail."""
    import fnmatch
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    patterns = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["sfmbench"]
    for s in INDEX:
        rel = s.path.relative_to(root / "sfmbench").as_posix()
        for f in (rel, s.path.with_suffix(".json").relative_to(root / "sfmbench").as_posix()):
            assert any(fnmatch.fnmatch(f, p) or fnmatch.fnmatch(Path(f).name, p.split("/")[-1]) for p in patterns), f
