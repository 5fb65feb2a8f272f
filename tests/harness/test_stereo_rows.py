"""A row's test-time grant (``MethodSpec.inputs``) and the D1 column of ``kitti_depth``.

A hand-made rectified pair shifted by a known disparity, with the KITTI loaders' fields
(``depth`` from the disparity, the raw disparity in ``Frame.meta["disparity"]``, the baseline),
runs through the runner with the real ``opencv_sgbm`` model.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sfmbench.data.kitti_flow import disparity_to_depth
from sfmbench.report import records as R
from sfmbench.report.records import Record
from sfmbench.report.table import build_table
from sfmbench.runner import run_suite
from sfmbench.runner.scoring import score_depth
from sfmbench.suites import PROFILES, SUITES, MethodSpec, ScaleProtocol
from sfmbench.types import Frame, Intrinsics, Prediction, Sequence, Supervision

SMOKE = PROFILES["smoke"]
H, W = 48, 160
SHIFT_PX = 6
FX, BASELINE_M = 80.0, 0.5
STEREO = frozenset({"stereo"})


def stereo_pair_sequence(name: str, seed: int) -> Sequence:
    rng = np.random.default_rng(seed)
    wide = rng.integers(0, 256, (H, W + SHIFT_PX, 3), dtype=np.uint8)
    left, right = np.ascontiguousarray(wide[:, :W]), np.ascontiguousarray(wide[:, SHIFT_PX:])
    disp = np.full((H, W), float(SHIFT_PX), np.float32)
    disp[:, :SHIFT_PX] = 0.0                             # no match in the right image: no ground truth
    depth = disparity_to_depth(disp, FX, BASELINE_M)
    frames = [Frame(image=left, name=f"{name}_10", depth=depth, meta={"disparity": disp}),
              Frame(image=left, name=f"{name}_11")]
    rights = [Frame(image=right, name=f"{name}_10"), Frame(image=right, name=f"{name}_11")]
    return Sequence(name, Intrinsics(FX, FX, W / 2, H / 2, W, H), frames, dataset="kitti_stereo_2015",
                    right_frames=rights, baseline_m=BASELINE_M)


def data():
    train = Sequence("drive", Intrinsics(FX, FX, W / 2, H / 2, W, H),
                     [Frame(image=np.zeros((H, W, 3), np.uint8), name="0")], dataset="kitti_raw")
    return {"kitti_raw": [train],
            "kitti_stereo_2012": [replace(stereo_pair_sequence(f"{k:06d}", k), dataset="kitti_stereo_2012")
                                  for k in range(2)],
            "kitti_stereo_2015": [stereo_pair_sequence(f"{k:06d}", 10 + k) for k in range(2)]}


def suite_with(*rows: MethodSpec):
    return replace(SUITES["kitti_depth"], methods=rows)


def _run(suite, out):
    return run_suite(suite, SMOKE, out=out, datasets=data(), progress=False, log=lambda m: None)


def test_the_preset_grants_the_right_image_to_opencv_sgbm_only():
    rows = {m.label: m for m in SUITES["kitti_depth"].methods}
    assert rows["opencv_sgbm"].inputs == STEREO and rows["opencv_sgbm"].scale is ScaleProtocol.METRIC
    assert "right image at test time" in rows["opencv_sgbm"].note
    assert all(not m.inputs for label, m in rows.items() if label != "opencv_sgbm")
    with pytest.raises(ValueError, match="unknown test-time inputs"):
        MethodSpec("x", inputs=frozenset({"right"}))


def test_a_granted_row_sees_the_right_image_and_the_grant_is_in_the_cache_key(tmp_path):
    granted = MethodSpec("opencv_sgbm", supervision=frozenset({Supervision.NONE}), inputs=STEREO)
    first = _run(suite_with(granted), tmp_path)
    assert first.rows[0].status == "ok", first.rows[0].error
    # the same row without the grant: a new cache entry (not the granted one's predictions),
    # and the method, now without the right image, fails with its message
    second = _run(suite_with(replace(granted, inputs=frozenset())), tmp_path)
    row = second.rows[0]
    assert not any(e.cached for e in row.entries)
    assert row.status == "failed" and "inputs={'stereo'}" in row.error
    # granted again: served from the cache
    third = _run(suite_with(granted), tmp_path)
    assert all(e.cached for e in third.rows[0].entries)
    records = first.records
    facts = [r for r in records if r.metric == R.TEST_INPUTS]
    assert [r.value for r in facts] == ["stereo"]
    # the shift is recovered: D1 near 0 on the ground-truth pixels
    d1 = [r.value for r in records if r.metric == "d1_all"]
    assert len(d1) == 4 and max(d1) < 1.0


def test_d1_records_only_for_metric_rows_with_ground_truth_disparity():
    seq = stereo_pair_sequence("000000", 0)
    gt_depth = seq.frames[0].depth
    pred = np.where(gt_depth > 0, FX * BASELINE_M / (SHIFT_PX + 4.0), 0.0)   # 4 px off: every pixel bad
    preds = [Prediction(depth=pred), Prediction(depth=pred)]
    suite = SUITES["kitti_depth"]
    metric = score_depth(suite, MethodSpec("m", scale=ScaleProtocol.METRIC), "kitti_stereo_2015", seq, preds)
    by = {r.metric: r.value for r in metric}
    n_gt = H * (W - SHIFT_PX)
    assert by["d1_gt_px"] == n_gt and by["d1_bad_px"] == n_gt and by["d1_all"] == pytest.approx(100.0)
    assert by["d1_density"] == pytest.approx(1.0)
    median = score_depth(suite, MethodSpec("m", scale=ScaleProtocol.MEDIAN), "kitti_stereo_2015", seq, preds)
    assert not any(r.metric.startswith("d1") for r in median)
    no_baseline = score_depth(suite, MethodSpec("m"), "kitti_stereo_2015", replace(seq, baseline_m=None), preds)
    assert not any(r.metric.startswith("d1") for r in no_baseline)
    # a frame without a depth prediction is an empty map for D1: compared as the devkit's -1 px
    empty = score_depth(suite, MethodSpec("m"), "kitti_stereo_2015", seq, [Prediction(), Prediction()])
    assert {r.metric: r.value for r in empty}["d1_bad_px"] == n_gt      # |6 + 1| > 3 px everywhere


def _records(method, variant, scale, frames):
    s, ds = "kitti_depth", "kitti_stereo_2015"
    out = [Record(s, "", method, variant, "", "", R.STATUS, "ok"),
           Record(s, "", method, variant, "", "", R.SCALE, scale),
           Record(s, "", method, variant, "", "", R.SUPERVISION, "none")]
    for i, (bad, n) in enumerate(frames):
        f = f"{i:06d}_10"
        out += [Record(s, ds, method, variant, f"{i:06d}", f, "si_log_rmse", 0.1),
                Record(s, ds, method, variant, f"{i:06d}", f, "d1_all", 100.0 * bad / n),
                Record(s, ds, method, variant, f"{i:06d}", f, "d1_bad_px", bad),
                Record(s, ds, method, variant, f"{i:06d}", f, "d1_gt_px", n)]
    return out


def test_table_pools_d1_counts_and_names_the_grant():
    recs = _records("opencv_sgbm", "", "metric", [(1, 10), (9, 30)])     # 10 % and 30 %: pooled 25 %
    recs.append(Record("kitti_depth", "", "opencv_sgbm", "", "", "", R.TEST_INPUTS, "stereo"))
    recs += _records("opencv_vo", "", "median-scaled", [])
    recs.append(Record("kitti_depth", "kitti_stereo_2015", "opencv_vo", "", "000000", "000000_10", "si_log_rmse", 0.2))
    table = build_table("kitti_depth", recs)
    col = table.columns.index("KITTI 2015 D1-all (%)")
    rows = {r[0]: r for r in table.rows}
    assert rows["opencv_sgbm"][col] == "25.000"
    assert rows["opencv_vo"][col] == "–"
    i_sgbm = [r[0] for r in table.rows].index("opencv_sgbm")
    assert rows["opencv_sgbm"][1] == "none" and table.notes[i_sgbm]["supervision"] == "test-time inputs: stereo"
    assert "| opencv_sgbm | none [1] |" in table.to_markdown()
    legend = table.footer[0]
    assert "D1-all" in legend and "not counted as bad" in legend and "median-scaled rows" in legend
    # without D1 records the column and its legend are left out
    plain = build_table("kitti_depth", _records("opencv_vo", "", "median-scaled", [])
                        + [Record("kitti_depth", "kitti_stereo_2015", "opencv_vo", "", "000000", "000000_10",
                                  "si_log_rmse", 0.2)])
    assert not any("D1" in c for c in plain.columns) and "D1-all" not in plain.footer[0]
