"""SfM-Net's training pairs: which frames pair up, and what a pair carries."""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import pytest
import torch

from sfmbench.errors import DatasetError
from sfmbench.models.sfmnet.data import SequencePairs, consecutive_pairs, make_dataset, relative_pose, resize_image
from sfmbench.models.sfmnet.toy_scene import toy_street

H, W = 32, 96


def _seq(n: int, frame_indices=None):
    return SimpleNamespace(frames=[None] * n, meta={} if frame_indices is None else {"frame_indices": frame_indices})


def _tensor(image) -> torch.Tensor:
    """A frame's image as the datasets give it: (3, H, W) float in [0, 1] at H x W."""
    return torch.from_numpy(resize_image(image, W, H)).permute(2, 0, 1).float() / 255


def test_pairs_by_list_position_without_recorded_indices():
    assert consecutive_pairs(_seq(5)) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    assert consecutive_pairs(_seq(1)) == []
    assert consecutive_pairs(_seq(0)) == []


def test_pairs_follow_the_recorded_indices_across_gaps():
    # a split kept recorded frames 0 1 2 4 5 6 (frame 3 missing): positions 0..5
    assert consecutive_pairs(_seq(6, [0, 1, 2, 4, 5, 6])) == [(0, 1), (1, 2), (3, 4), (4, 5)]
    assert consecutive_pairs(_seq(3, [10, 12, 14])) == []
    # indices of another length than the frames: list positions count
    assert consecutive_pairs(_seq(3, [0, 5])) == [(0, 1), (1, 2)]


def test_pairs_with_the_previous_frame_carry_it_and_say_where_it_is_missing():
    street = toy_street(4, H, W, seed=5)
    ds = SequencePairs([street], H, W, with_prev=True)
    assert len(ds) == 3
    first, second = ds[0], ds[1]
    assert float(first["prev_valid"]) == 0.0  # frame 0 has no predecessor: t+1 stands in, not counted
    torch.testing.assert_close(first["image_tm1"], first["image_t1"])
    assert float(second["prev_valid"]) == 1.0
    torch.testing.assert_close(second["image_tm1"], _tensor(street.frames[0].image))
    torch.testing.assert_close(second["image_t"], _tensor(street.frames[1].image))
    expected = torch.from_numpy(relative_pose(street.frames[1], street.frames[2])).float()
    torch.testing.assert_close(second["cam1_from_cam0"], expected)
    assert "image_tm1" not in SequencePairs([street], H, W)[1]


def test_datasets_without_what_the_loss_needs_say_so():
    street = toy_street(3, H, W, seed=5)
    with pytest.raises(DatasetError, match="no consecutive frame pairs"):
        make_dataset("seq_nomasks", [toy_street(1, H, W, seed=5)], H, W)
    with pytest.raises(DatasetError, match="recorded predecessor"):
        make_dataset("seq_nomasks", [toy_street(2, H, W, seed=5)], H, W, with_prev=True)
    mono = dataclasses.replace(street, right_frames=None, baseline_m=None)
    with pytest.raises(DatasetError, match="right frames"):
        make_dataset("seq_nomasks", [mono], H, W, with_right=True)
    with pytest.raises(DatasetError, match="stereo pairs"):
        make_dataset("stereo", [mono], H, W)
