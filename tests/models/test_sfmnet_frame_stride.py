"""The ``frame_stride`` option: training pairs of frames recorded s apart (the pairing by recorded
index, the samples' images and ground-truth motions, the refusals, the training loop's use)."""
from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from sfmbench.errors import DatasetError
from sfmbench.models.sfmnet.config import make_config
from sfmbench.models.sfmnet.data import SequencePairs, consecutive_pairs, make_dataset, resize_image
from sfmbench.models.sfmnet.toy_scene import toy_street
from sfmbench.models.sfmnet.train import train

H, W = 32, 96


def _tensor(image) -> torch.Tensor:
    """A frame's image as the datasets give it: (3, H, W) float in [0, 1] at H x W."""
    return torch.from_numpy(resize_image(image, W, H)).permute(2, 0, 1).float() / 255


def _seq(n: int, frame_indices=None):
    return SimpleNamespace(frames=[None] * n, meta={} if frame_indices is None else {"frame_indices": frame_indices})


def test_pairs_by_list_position_without_recorded_indices():
    assert consecutive_pairs(_seq(5)) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    assert consecutive_pairs(_seq(5), 2) == [(0, 2), (1, 3), (2, 4)]
    assert consecutive_pairs(_seq(5), 4) == [(0, 4)]
    assert consecutive_pairs(_seq(5), 5) == []
    assert consecutive_pairs(_seq(0), 1) == []


def test_pairs_follow_the_recorded_indices_across_gaps():
    # a split kept recorded frames 0 1 2 4 5 6 (frame 3 missing): positions 0..5
    seq = _seq(6, [0, 1, 2, 4, 5, 6])
    assert consecutive_pairs(seq) == [(0, 1), (1, 2), (3, 4), (4, 5)]
    # recorded 0->2, 2->4, 4->6 (1->3 and 5->7 have no partner)
    assert consecutive_pairs(seq, 2) == [(0, 2), (2, 3), (3, 5)]
    assert consecutive_pairs(_seq(3, [10, 12, 14]), 2) == [(0, 1), (1, 2)]
    assert consecutive_pairs(_seq(3, [10, 12, 14])) == []


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_pairs_refuse_a_bad_stride(bad):
    with pytest.raises(ValueError, match="stride must be an integer >= 1"):
        consecutive_pairs(_seq(4), bad)


def test_samples_of_stride_two_pair_frames_two_apart():
    street = toy_street(5, H, W, seed=5)
    ds = SequencePairs([street], H, W, with_prev=True, stride=2)
    assert len(ds) == 3  # (0, 2), (1, 3), (2, 4)
    for n, (i, j) in enumerate([(0, 2), (1, 3), (2, 4)]):
        s = ds[n]
        torch.testing.assert_close(s["image_t"], _tensor(street.frames[i].image))
        torch.testing.assert_close(s["image_t1"], _tensor(street.frames[j].image))
        # the toy camera drives 0.6 m forward a frame: the scene comes 1.2 m nearer over two
        assert abs(float(s["cam1_from_cam0"][2, 3]) + 1.2) < 1e-5
        torch.testing.assert_close(s["cam1_from_cam0"][:3, :3], torch.eye(3), atol=1e-6, rtol=0)
    # frame t-2 exists only for t = 2 (frame 0), 1.2 m behind it
    assert [float(ds[n]["prev_valid"]) for n in range(3)] == [0.0, 0.0, 1.0]
    torch.testing.assert_close(ds[2]["image_tm1"], _tensor(street.frames[0].image))
    assert abs(float(ds[2]["tm1_from_t"][2, 3]) - 1.2) < 1e-5
    # stride 1 is the consecutive pairing (unchanged)
    one = SequencePairs([street], H, W, with_prev=True)
    assert len(one) == 4 and abs(float(one[0]["cam1_from_cam0"][2, 3]) + 0.6) < 1e-5


def test_a_dataset_without_pairs_that_far_apart_says_so():
    short = toy_street(2, H, W, seed=5)
    with pytest.raises(DatasetError, match="no frame pairs recorded 2 frames apart"):
        make_dataset("seq_nomasks", [short], H, W, stride=2)
    with pytest.raises(DatasetError, match="frame t-2 of some training pair"):
        make_dataset("seq_nomasks", [toy_street(3, H, W, seed=5)], H, W, with_prev=True, stride=2)
    assert len(make_dataset("seq_nomasks", [short], H, W)) == 1


def test_configuration():
    cfg = make_config("cpu_small", "seq_masks", frame_stride=3)
    assert cfg.frame_stride == 3
    assert make_config("cpu_small", "seq_nomasks").frame_stride == 1  # the presets pair consecutive frames
    assert make_config("paper", "seq_nomasks").frame_stride == 1
    with pytest.raises(ValueError, match="sequence variants"):
        make_config("cpu_small", "stereo", frame_stride=2)
    for bad in (0, 2.0, True):
        with pytest.raises(ValueError, match="integer frame_stride >= 1"):
            make_config("cpu_small", "seq_nomasks", frame_stride=bad)


def test_training_pairs_frames_by_the_configured_stride(tmp_path):
    # two frames make one consecutive pair and no pair two apart: the loop must build its
    # dataset with the stride, and refuse before any step
    cfg = make_config("cpu_small", "seq_nomasks", height=H, width=W, frame_stride=2, min_reprojection=False, steps=1)
    with pytest.raises(DatasetError, match="recorded 2 frames apart"):
        train(cfg, [toy_street(2, H, W, seed=5)], tmp_path / "run", progress=False)
    assert not (tmp_path / "run" / "checkpoint.pt").exists()
