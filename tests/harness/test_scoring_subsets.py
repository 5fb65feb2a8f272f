"""The harness's moving/static depth records: one scale per image, fitted on the whole image."""
from __future__ import annotations

import numpy as np
import pytest

from sfmbench.runner.scoring import score_depth
from sfmbench.suites import SUITES, MethodSpec, ScaleProtocol
from sfmbench.types import Frame, Intrinsics, Prediction, Sequence


def _values(records, metric):
    return [r.value for r in records if r.metric == metric]


@pytest.mark.parametrize("scale, expected", [(ScaleProtocol.MEDIAN, (5.0, 0.0)), (ScaleProtocol.METRIC, (2.0, 0.5))])
def test_subset_abs_rel_at_the_whole_image_scale(scale, expected):
    # truth 4 m; static 2/3 of the pixels predicted at 2 m, a moving third at 12 m. Median
    # scaling of the whole image (x 2) puts the moving pixels at 24 m: abs_rel 5, static 0. A
    # scale fitted on the moving pixels alone would have scored them 0. Metric rows: no scale.
    h, w = 6, 9
    gt = np.full((h, w), 4.0)
    moving = np.zeros((h, w), bool)
    moving[:2] = True
    pred = np.where(moving, 12.0, 2.0)
    seq = Sequence("s", Intrinsics(10.0, 10.0, w / 2, h / 2, w, h),
                   [Frame(image=np.zeros((h, w, 3), np.uint8), name="000000", depth=gt)])
    spec = MethodSpec("m", scale=scale)
    recs = score_depth(SUITES["kitti_depth"], spec, "kitti_stereo_2015", seq, [Prediction(depth=pred)],
                       moving_mask=lambda s, i: moving)
    assert _values(recs, "scale") == [pytest.approx(2.0 if scale is ScaleProtocol.MEDIAN else 1.0)]
    assert _values(recs, "abs_rel_moving") == [pytest.approx(expected[0])]
    assert _values(recs, "abs_rel_static") == [pytest.approx(expected[1], abs=1e-12)]
    assert _values(recs, "si_log_rmse_moving") == [pytest.approx(0.0, abs=1e-12)]
