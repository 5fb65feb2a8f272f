"""Suite presets as plain data: every row's scale protocol fits what the suite scores."""
from __future__ import annotations

from dataclasses import replace

import pytest

from sfmbench.suites import SUITES, MethodSpec, ScaleProtocol
from sfmbench.suites.spec import TASK_SCALES


def test_presets_rows_take_scale_protocols_of_their_task():
    for suite in SUITES.values():
        assert all(m.scale in TASK_SCALES[suite.task] for m in suite.methods), suite.name


@pytest.mark.parametrize("suite, scale", [("kitti_depth", ScaleProtocol.SIM3), ("kitti_depth", ScaleProtocol.GT_PAIR_NORM),
                                          ("tum_pose", ScaleProtocol.MEDIAN), ("moseg_iou", ScaleProtocol.METRIC)])
def test_a_row_with_another_tasks_scale_protocol_is_refused(suite, scale):
    # before, a depth row asking for Sim(3) alignment was scored unscaled without a word
    with pytest.raises(ValueError, match=rf"suite '{suite}' .*not my_model \({scale.value}\)"):
        replace(SUITES[suite], methods=(*SUITES[suite].methods, MethodSpec("my_model", scale=scale)))
