"""score_flow: the records of one pair by hand (regions from flow_occ, flow_noc and obj_map), and
every frame it cannot score named with its reason."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.data.kitti_stereo import FLOW_NOC_META_KEY
from sfmbench.report import records as R
from sfmbench.runner.outcome import expected_frames
from sfmbench.runner.scoring import score
from sfmbench.suites import SUITES
from sfmbench.suites.spec import Task
from sfmbench.types import Frame, Intrinsics, Prediction, Sequence

SUITE = SUITES["kitti_flow"]
SPEC = SUITE.method("zero_flow")


def _pair(flow=None, noc=None, objects=None, n=2):
    img = np.zeros((2, 3, 3), np.uint8)
    meta = {} if noc is None else {FLOW_NOC_META_KEY: noc}
    frames = [Frame(image=img, name="000000_10", flow=flow, instance_mask=objects, meta=meta),
              Frame(image=img, name="000000_11")][:n]
    return Sequence("000000", Intrinsics(2.0, 2.0, 1.0, 0.5, 3, 2), frames, "kitti_stereo_2015")


def _values(records):
    return {r.metric: r.value for r in records}


def test_the_records_of_one_pair_by_hand():
    gt = np.zeros((2, 3, 2), np.float32)
    gt[1, 0] = np.nan                                    # no ground truth there
    noc = np.array([[True, True, True], [False, False, False]])
    objects = np.array([[0, 0, 2], [0, 1, 1]])
    pred = np.zeros((2, 3, 2), np.float32)
    pred[0, 0] = (10, 0)                                 # background, non-occluded: outlier
    pred[1, 1] = (0, 20)                                 # object 1, occluded: outlier
    pred[0, 2] = (1, 0)                                  # object 2, non-occluded: inlier
    recs = score(SUITE, SPEC, "kitti_stereo_2015", _pair(gt, noc, objects), [Prediction(flow=pred), Prediction()])
    v = _values(recs)
    assert {r.frame for r in recs} == {"000000_10"}
    assert v["flow_epe_all"] == pytest.approx(31 / 5)
    assert v["flow_epe_fg"] == pytest.approx(21 / 3) and v["flow_epe_bg"] == pytest.approx(10 / 2)
    assert v["flow_epe_noc"] == pytest.approx(11 / 3)
    assert (v["fl_all_bad_px"], v["fl_all_gt_px"], v["fl_all"]) == (2, 5, pytest.approx(40.0))
    assert (v["fl_bg_bad_px"], v["fl_bg_gt_px"]) == (1, 2) and (v["fl_fg_bad_px"], v["fl_fg_gt_px"]) == (1, 3)
    assert (v["fl_occ_bad_px"], v["fl_occ_gt_px"]) == (1, 2)
    # without flow_noc or obj_map only the regions they define
    v = _values(score(SUITE, SPEC, "kitti_stereo_2015", _pair(gt), [Prediction(flow=pred), Prediction()]))
    assert "fl_all_gt_px" in v and not any(k.startswith(("fl_bg", "fl_noc", "flow_epe_fg")) for k in v)


def test_what_cannot_be_scored_is_named():
    gt = np.zeros((2, 3, 2), np.float32)
    flow = Prediction(flow=np.zeros((2, 3, 2), np.float32))
    [rec] = score(SUITE, SPEC, "kitti_stereo_2015", _pair(None), [flow, Prediction()])
    assert rec.metric == R.INPUT_ERROR and "no ground-truth flow" in rec.value
    [rec] = score(SUITE, SPEC, "kitti_stereo_2015", _pair(np.full((2, 3, 2), np.nan)), [flow, Prediction()])
    assert rec.metric == R.INPUT_ERROR and "no valid ground-truth flow" in rec.value
    [rec] = score(SUITE, SPEC, "kitti_stereo_2015", _pair(gt, n=1), [flow])
    assert rec.metric == R.INPUT_ERROR and "no next frame" in rec.value
    [rec] = score(SUITE, SPEC, "kitti_stereo_2015", _pair(gt), [Prediction(), Prediction()])
    assert rec.metric == R.ERROR and "no flow predicted for the pair 000000_10 -> 000000_11" in rec.value


def test_a_flow_row_is_scored_on_the_frames_that_start_a_pair():
    assert expected_frames(Task.FLOW, _pair()) == ["000000_10"]
    assert expected_frames(Task.FLOW, _pair(n=1)) == ["000000_10"]   # it fails there, with the reason
