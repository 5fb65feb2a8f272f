"""MoSeg best-match IoU with complements: hand-computed IoUs, self/complement cases,
empty masks, empty objects, frames without objects, averaging, per sequence."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sfmbench.errors import InputError
from sfmbench.metrics import segmentation as S


def _gt():
    g = np.zeros((4, 4), dtype=np.int32)
    g[:2, :2] = 1  # object 1: 4 pixels
    g[3, :] = 2  # object 2: 4 pixels
    return g


def test_iou_of_mask_with_itself_is_one_and_with_complement_zero():
    rng = np.random.default_rng(0)
    a = rng.random((5, 7)) > 0.5
    assert S.iou(a, a) == 1.0
    assert S.iou(a, ~a) == 0.0
    assert math.isnan(S.iou(np.zeros(3, bool), np.zeros(3, bool)))


def test_hand_computed_best_match():
    g = _gt()
    m = np.zeros((2, 4, 4))
    m[0, :2, :3] = 0.9  # 6 px: IoU with obj1 = 4/6
    m[1, :3, :] = 0.8  # rows 0-2: complement = row 3 = object 2 exactly
    matches, n_empty = S.frame_best_matches(g, m)
    assert n_empty == 0
    by_id = {x.object_id: x for x in matches}
    assert by_id[1].iou == pytest.approx(4 / 6) and by_id[1].proposal == 0
    assert by_id[2].iou == pytest.approx(1.0) and by_id[2].proposal == 3  # complement of mask 1
    assert by_id[1].n_pixels == 4


def test_threshold_is_strict_half():
    g = _gt()
    m = np.full((1, 4, 4), 0.5)
    m[0, :2, :2] = 0.51
    matches, _ = S.frame_best_matches(g, m)
    assert {x.object_id: x.iou for x in matches}[1] == 1.0


def test_empty_masks_are_ordinary_proposals():
    g = _gt()
    m = np.zeros((3, 4, 4))  # all masks empty: complements are the full image
    matches, _ = S.frame_best_matches(g, m)
    for x in matches:
        assert x.iou == pytest.approx(4 / 16)  # |O| / (H W)
        assert x.proposal == 3  # first complement


def test_mask_equal_to_object_and_its_complement():
    g = _gt()
    obj = (g == 1).astype(float)
    matches, _ = S.frame_best_matches(g, obj[None], object_ids=[1])
    assert matches[0].iou == 1.0
    # a prediction equal to the complement of the object still finds it through the complement
    matches, _ = S.frame_best_matches(g, (1 - obj)[None], object_ids=[1])
    assert matches[0].iou == 1.0 and matches[0].proposal == 1


def test_empty_gt_object_frame_without_objects_and_averaging():
    g1 = _gt()
    g2 = np.zeros((4, 4), dtype=np.int32)  # only background
    g3 = np.zeros((4, 4), dtype=np.int32)
    g3[0, 0] = 1
    m = np.zeros((1, 4, 4))
    m[0, :2, :2] = 1.0
    r = S.evaluate_sequence([g1, g2, g3], [m, m, m], names=["a", "b", "c"], object_ids=[1, 2])
    # a: obj1 IoU 1 (mask 0); obj2 (row 3) best with the complement (12 px containing row 3): 4/12
    comp = ~(m[0] > 0.5)
    iou_a2 = np.count_nonzero(comp & (g1 == 2)) / np.count_nonzero(comp | (g1 == 2))
    assert iou_a2 == pytest.approx(4 / 12)
    # c: obj1 is one pixel inside the mask: IoU 1/4; obj2 absent -> empty
    assert r.n_frames == 3 and r.n_frames_without_objects == 1
    assert r.n_empty_objects == 1 + 2  # c's object 2, b's objects 1 and 2
    assert r.n_objects == 3 and r.n_proposals == 2
    assert r.mean_iou == pytest.approx((1.0 + 4 / 12 + 1 / 4) / 3)
    assert r.mean_iou_frames == pytest.approx(((1.0 + 4 / 12) / 2 + 1 / 4) / 2)
    d = r.to_dict()
    assert d["n_objects"] == 3 and d["mean_iou"] == pytest.approx(r.mean_iou)


def test_background_only_if_asked_and_nothing_scored_is_nan():
    g = _gt()
    m = np.zeros((1, 4, 4))
    m[0][g == 0] = 1.0
    matches, _ = S.frame_best_matches(g, m, include_background=True)
    assert {x.object_id: x.iou for x in matches}[0] == 1.0
    r = S.evaluate_sequence([np.zeros((4, 4), np.int32)], [m])
    assert math.isnan(r.mean_iou) and math.isnan(r.mean_iou_frames)
    assert r.to_dict()["mean_iou"] is None


def test_per_sequence_combination():
    g = _gt()
    good = (g == 1).astype(float)[None]
    bad = np.zeros((1, 4, 4))
    ra = S.evaluate_sequence([g], [good], object_ids=[1])
    rb = S.evaluate_sequence([g], [bad], object_ids=[1])
    both = S.combine_sequences({"seqA": ra, "seqB": rb})
    assert both.per_sequence["seqA"].mean_iou == 1.0
    assert both.per_sequence["seqB"].mean_iou == pytest.approx(4 / 16)
    assert both.mean_iou == pytest.approx((1 + 4 / 16) / 2)
    assert {m.frame for m in both.matches} == {"seqA/000000", "seqB/000000"}


def test_unlabelled_pixels_are_ignored():
    g = _gt()
    g[2, :] = -1  # row 2 not labelled
    m = np.zeros((1, 4, 4))
    m[0, 2:, :] = 1.0  # rows 2-3: object 2 plus the unlabelled row
    matches, _ = S.frame_best_matches(g, m, object_ids=[2])
    assert matches[0].iou == 1.0
    # by default the objects are the ids present: the unlabelled -1 is none of them, not an
    # empty object
    matches, n_empty = S.frame_best_matches(g, m)
    assert n_empty == 0 and -1 not in {x.object_id for x in matches}
    assert {x.object_id for x in matches} == set(np.unique(g[g > 0]).tolist())
    with pytest.raises(InputError, match="negative"):
        S.frame_best_matches(g, m, object_ids=[-1, 2])


def test_input_errors():
    g = _gt()
    with pytest.raises(InputError, match="KxHxW"):
        S.frame_best_matches(g, np.zeros((1, 3, 4)))
    with pytest.raises(InputError, match="integer"):
        S.frame_best_matches(g.astype(float), np.zeros((1, 4, 4)))
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        S.frame_best_matches(g, np.full((1, 4, 4), 2.0))
    with pytest.raises(InputError, match="NaN"):
        S.frame_best_matches(g, np.full((1, 4, 4), np.nan))
    with pytest.raises(InputError, match="earlier frames"):
        S.evaluate_sequence([g, g], [np.zeros((1, 4, 4)), np.zeros((2, 4, 4))])

