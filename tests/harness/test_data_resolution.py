"""Data resolution (--data-root, env vars, built-in), fingerprints, and what methods may see."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.errors import DatasetError
from sfmbench.runner import data as D
from sfmbench.types import Frame, Intrinsics, Sequence, Supervision


def test_data_root_subfolder_then_env_var_then_built_in(tmp_path, monkeypatch):
    (tmp_path / "root" / "kitti_stereo_2015").mkdir(parents=True)
    (tmp_path / "tum").mkdir()
    monkeypatch.setattr(D, "builtin_root", lambda fmt, preset: tmp_path / "builtin" / fmt)
    env = {"SFMBENCH_TUM": str(tmp_path / "tum")}
    src = D.resolve_sources(["kitti_stereo_2015"], data_root=tmp_path / "root", preset="tiny", environ=env)
    assert src["kitti_stereo_2015"].root == tmp_path / "root" / "kitti_stereo_2015"
    assert (src["kitti_stereo_2015"].kind, src["kitti_stereo_2015"].origin) == ("real", "--data-root")
    src = D.resolve_sources(["tum_rgbd", "moseg"], data_root=None, preset="tiny", environ=env)
    assert (src["tum_rgbd"].root, src["tum_rgbd"].origin) == (tmp_path / "tum", "$SFMBENCH_TUM")
    assert src["moseg"].kind == "built-in" and src["moseg"].root == tmp_path / "builtin" / "moseg"
    assert "preset tiny" in src["moseg"].origin


def test_a_data_root_without_the_dataset_is_an_error_not_a_silent_fallback(tmp_path, monkeypatch):
    (tmp_path / "root").mkdir()
    monkeypatch.setattr(D, "builtin_root", lambda fmt, preset: pytest.fail("must not fall back"))
    with pytest.raises(DatasetError, match=r"no moseg dataset there.*SFMBENCH_MOSEG"):
        D.resolve_sources(["moseg"], data_root=tmp_path / "root", preset="tiny", environ={})
    with pytest.raises(DatasetError, match="not a folder"):
        D.resolve_sources(["moseg"], data_root=None, preset="tiny", environ={"SFMBENCH_MOSEG": str(tmp_path / "nope")})


def test_fingerprint_follows_text_content_and_file_lists(tmp_path):
    (tmp_path / "calib.txt").write_text("P2: 1 2 3\n")
    (tmp_path / "img.png").write_bytes(b"\x89PNG....")
    first = D.fingerprint(tmp_path)
    assert D.fingerprint(tmp_path) == first
    (tmp_path / "calib.txt").write_text("P2: 1 2 4\n")
    assert D.fingerprint(tmp_path) != first
    second = D.fingerprint(tmp_path)
    (tmp_path / "extra.png").write_bytes(b"x")
    assert D.fingerprint(tmp_path) != second


def test_fingerprint_sees_through_symlinked_folders(tmp_path):
    # KITTI copies often link their drive folders; pointing a link at other data must change it
    for name, text in (("A", "P2: 1\n"), ("B", "P2: 2\n")):
        (tmp_path / name / "drive").mkdir(parents=True)
        (tmp_path / name / "drive" / "calib.txt").write_text(text)
    root = tmp_path / "root"
    root.mkdir()
    (root / "drive").symlink_to(tmp_path / "A" / "drive", target_is_directory=True)
    (root / "drive" / "loop").symlink_to(root, target_is_directory=True)  # a link loop ends, once
    first = D.fingerprint(root)
    (root / "drive").unlink()
    (root / "drive").symlink_to(tmp_path / "B" / "drive", target_is_directory=True)
    assert D.fingerprint(root) != first
    (root / "drive").unlink()
    (root / "drive").symlink_to(tmp_path / "A" / "drive", target_is_directory=True)
    assert D.fingerprint(root) == first


def _seq() -> Sequence:
    img = np.zeros((4, 6, 3), np.uint8)
    frames = [Frame(image=img, name=f"{i}", depth=np.ones((4, 6), np.float32), world_from_cam=np.eye(4),
                    instance_mask=np.zeros((4, 6), np.int32), flow=np.zeros((4, 6, 2), np.float32)) for i in range(2)]
    right = [Frame(image=img, name=f"{i}", depth=np.ones((4, 6), np.float32)) for i in range(2)]
    return Sequence("s", Intrinsics(5.0, 5.0, 2.5, 1.5, 6, 4), frames, right_frames=right, baseline_m=0.5)


def test_training_view_keeps_only_the_granted_ground_truth():
    seq = _seq()
    none = D.training_view(seq, frozenset({Supervision.NONE}))
    f = none.frames[0]
    assert f.depth is None and f.world_from_cam is None and f.flow is None and f.instance_mask is None
    assert none.right_frames is None and none.baseline_m is None
    both = D.training_view(seq, frozenset({Supervision.DEPTH, Supervision.STEREO}))
    assert both.frames[1].depth is not None and both.frames[1].world_from_cam is None
    assert both.right_frames is not None and both.baseline_m == 0.5 and both.right_frames[0].depth is not None
    assert both.frames[0].instance_mask is None  # masks reach a method only when granted
    assert seq.frames[0].depth is not None       # the original is untouched
    masks = D.training_view(seq, frozenset({Supervision.MASKS}))
    assert masks.frames[0].instance_mask is not None and masks.frames[0].depth is None


def test_prediction_view_keeps_sensor_inputs_only():
    seq = _seq()
    plain = D.prediction_view(seq, frozenset())
    assert plain.frames[0].depth is None and plain.right_frames is None and plain.frames[0].world_from_cam is None
    kinect = D.prediction_view(seq, frozenset({"depth"}))
    assert kinect.frames[0].depth is not None and kinect.frames[0].world_from_cam is None
    assert [f.name for f in kinect.frames] == ["0", "1"] and kinect.frames.names == ["0", "1"]
