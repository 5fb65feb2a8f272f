"""Short cells and numbered notes under the table (sfmbench.report.table), on hand-made records."""
from __future__ import annotations

import csv
import io

import pytest

from sfmbench.report import records as R
from sfmbench.report.records import Record
from sfmbench.report.table import NOTE_COLUMNS, Table, build_table

SUITE, DATASET = "kitti_depth", "kitti_stereo_2015"
LONG = ("stereo pairs, known baseline, no masks; default profile: 600 training steps, "
        "depth flip-averaged at test time")
FLOOR = "floor: uses training depth, no image"


def _row(method, supervision="none", scale="metric", status="ok", note="", si=0.25, variant="", **facts):
    out = [Record(SUITE, "", method, variant, "", "", R.STATUS, status),
           Record(SUITE, "", method, variant, "", "", R.SCALE, scale),
           Record(SUITE, "", method, variant, "", "", R.SUPERVISION, supervision),
           Record(SUITE, DATASET, method, variant, "000000", "000000_10", "si_log_rmse", si)]
    if note:
        out.append(Record(SUITE, "", method, variant, "", "", R.NOTE, note))
    out += [Record(SUITE, "", method, variant, "", "", metric, value) for metric, value in facts.items()]
    return out


def _table():
    # preset order: sfmnet_stereo, ..., opencv_sgbm, opencv_vo, colmap, const_depth, layout_prior
    recs = (_row("sfmnet_stereo", "stereo", note=LONG, si=0.5, variant="stereo")
            + _row("opencv_sgbm", note="sees | the right image", **{R.TEST_INPUTS: "stereo"})
            + _row("colmap", scale="median-scaled", status="partial", **{
                R.FRAMES_FAILED: "1", R.FRAMES_EXPECTED: "4", R.ERROR: "kitti_stereo_2015/000001: no points"})
            + _row("const_depth", "depth", note=FLOOR) + _row("layout_prior", "depth", note=FLOOR)
            + _row("opencv_vo", status="failed", **{R.ERROR: "PluginError: model 'opencv_vo' broke"}))
    return build_table(SUITE, recs)


def test_a_long_note_is_one_numbered_note_under_the_table_and_the_cell_is_short():
    md = _table().to_markdown()
    lines = md.splitlines()
    cells = {ln.split(" | ")[0][2:]: ln.split(" | ") for ln in lines if ln.startswith("| ")}
    assert cells["sfmnet_stereo:stereo"][1:3] == ["stereo [1]", "metric"]
    assert cells["opencv_sgbm"][1] == "none [2]"
    assert cells["opencv_vo"][1] == "none" and cells["opencv_vo"][-1] == "failed [3] |"
    assert cells["colmap"][1] == "none" and cells["colmap"][-1] == "partial: 1 of 4 frames failed [4] |"
    # identical notes share one number
    assert cells["const_depth"][1] == cells["layout_prior"][1] == "depth [5]"
    assert md.count(LONG) == 1 and md.count(FLOOR) == 1
    start = lines.index(next(ln for ln in lines if ln.startswith("1. ")))
    assert lines[start - 1] == "" and lines[start - 2].startswith("| ")   # right under the table
    assert lines[start:start + 6] == [
        f"1. {LONG}",
        "2. test-time inputs: stereo; sees | the right image",   # no cell: no '|' escape
        "3. PluginError: model 'opencv_vo' broke",
        "4. first failure: kitti_stereo_2015/000001: no points",
        f"5. {FLOOR}",
        ""]
    assert not any(ln.startswith("6. ") for ln in lines)


def test_the_csv_keeps_the_short_cells_and_holds_each_note_in_its_own_column():
    table = _table()
    rows = list(csv.reader(io.StringIO(table.to_csv())))
    header = rows[0]
    assert header == [*table.columns, "note", "status detail"]
    by = {r[0]: dict(zip(header, r)) for r in rows[1:]}
    assert (by["sfmnet_stereo:stereo"]["supervision"], by["sfmnet_stereo:stereo"]["note"]) == ("stereo", LONG)
    assert by["sfmnet_stereo:stereo"]["KITTI 2015 SI log RMSE"] == "0.500"
    assert by["layout_prior"]["note"] == FLOOR and by["layout_prior"]["status detail"] == ""
    assert (by["opencv_vo"]["status"], by["opencv_vo"]["status detail"]) == ("failed", "PluginError: model 'opencv_vo' broke")
    assert by["colmap"]["status"] == "partial: 1 of 4 frames failed"
    assert not any("[" in r[1] or "[" in r[header.index("status")] for r in rows[1:])   # no marks in the CSV


def test_numbering_is_in_reading_order_and_the_table_checks_its_notes():
    t = Table("s", [], ["method", "supervision", "x", "status"], [["a", "none", "1", "failed"], ["b", "depth", "2", "ok"]],
              [], [{"status": "why", "supervision": "what"}, {"supervision": "why"}])
    rows, notes = t.numbered()
    assert rows == [["a", "none [1]", "1", "failed [2]"], ["b", "depth [2]", "2", "ok"]]
    assert notes == ["what", "why"]
    assert Table("s", [], ["method"], [["a"]], []).numbered() == ([["a"]], [])   # no notes at all
    with pytest.raises(ValueError, match="notes on columns"):
        Table("s", [], ["method", "x"], [["a", "1"]], [], [{"x": "a note on a figure"}])
    with pytest.raises(ValueError, match="1 note entries for 2 rows"):
        Table("s", [], ["method"], [["a"], ["b"]], [], [{}])
    with pytest.raises(ValueError, match="every row needs 2 cells"):
        Table("s", [], ["method", "x"], [["a"]], [])
    assert set(NOTE_COLUMNS) == {"supervision", "status"}
