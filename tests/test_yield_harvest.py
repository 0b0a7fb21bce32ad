"""Harvest comparison (paper Table A1) and the harvest-calibrated estimate with leave-one-row-out error."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.reports.base import report_json
from schemas.errors import InputDataError
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import HarvestConfig
from stages.yieldmap.harvest import calibrate, table_a1
from tests.worlds.yieldmap import make_world


def test_table_a1_reproduces_the_papers_arithmetic():
    # the paper's Table A1: per-row % error is |P - GT| / GT; the total compares the sums
    gt = np.array([2721.0, 2535.0, 2564.0, 2165.0])
    pred = np.array([2634.0, 2899.0, 2707.0, 1499.0])
    t = table_a1(["Row 2", "Row 4", "Row 6", "Row 8"], gt, pred)
    assert [r["abs_error"] for r in t["rows"]] == [87.0, 364.0, 143.0, 666.0]
    assert t["rows"][0]["pct_error"] == pytest.approx(100 * 87 / 2721)
    assert t["total"] == {"gt": 9985.0, "predicted": 9739.0, "abs_error": 246.0, "pct_error": 100 * 246 / 9985}


def test_calibration_recovers_a_known_undercount_and_its_leave_one_out_error():
    # the map sees 80 % of every row exactly: the scale is 1 / 0.8 and every left-out row is predicted exactly
    truth = np.array([100.0, 200.0, 150.0, 120.0])
    pred = 0.8 * truth
    c = calibrate(np.array([0, 1]), truth[:2], pred[:2], pred, ["1", "2", "3", "4"])
    assert c["scale"] == pytest.approx(1.25)
    assert c["block_calibrated"] == pytest.approx(truth.sum())
    assert c["loo_rmse"] == pytest.approx(0.0, abs=1e-9)
    # a row seen at 60 %: fitted on the other row alone the estimate misses by the ratio of the rates
    pred2 = pred.copy()
    pred2[1] = 0.6 * truth[1]
    c2 = calibrate(np.array([0, 1]), truth[:2], pred2[:2], pred2, ["1", "2", "3", "4"])
    loo = {r["row"]: r for r in c2["loo"]}
    assert loo["1"]["estimate"] == pytest.approx(pred2[0] * truth[1] / pred2[1])
    assert loo["2"]["estimate"] == pytest.approx(pred2[1] * truth[0] / pred2[0])


def test_stage_compares_a_harvest_csv_by_row_label(tmp_path):
    w = make_world(rows=3, trees_per_row=5, seed=31)
    y0 = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    counts = y0["rows"].column("count").to_numpy()
    kg = y0["rows"].column("mass_kg").to_numpy()
    csv = tmp_path / "harvest.csv"
    # row 1 harvested at 1.1x the prediction, row 3 at 1.3x; row 2 not harvested
    csv.write_text(f"row,apples,kg\nrow 1,{round(1.1 * counts[0])},{1.1 * kg[0]:.4f}\n3,{round(1.3 * counts[2])},\n")
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, harvest=[csv],
                  config=YieldConfig(harvest=HarvestConfig(path="harvest.csv")))
    h = report_json(y["yield_summary"])["harvest"]
    gt = np.array([round(1.1 * counts[0]), round(1.3 * counts[2])], float)
    scale = gt.sum() / (counts[0] + counts[2])
    assert h["count"]["calibration"]["scale"] == pytest.approx(scale)
    assert h["count"]["table_a1"]["total"]["gt"] == gt.sum()
    rows = y["rows"]
    assert rows.column("harvest_count").to_pylist() == [gt[0], None, gt[1]]
    np.testing.assert_allclose(rows.column("calibrated_count").to_numpy(), scale * counts)
    assert h["mass_kg"]["calibration"]["scale"] == pytest.approx(1.1, rel=1e-4)
    assert h["count"]["calibration"]["block_calibrated"] == pytest.approx(gt.sum() + scale * counts[1])


def test_bad_harvest_files_name_the_file_line_and_column(tmp_path):
    w = make_world(rows=1, trees_per_row=3, seed=32)
    args = (w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef)
    cfg = YieldConfig(harvest=HarvestConfig(path="h.csv"))
    bad = tmp_path / "h.csv"
    bad.write_text("row,apples\n1,many\n")
    with pytest.raises(InputDataError, match=r"h.csv, line 2: column 'apples' value 'many'"):
        yield_map(*args, harvest=bad, config=cfg)
    bad.write_text("fila,apples\n1,3\n")
    with pytest.raises(InputDataError, match="no column 'row'"):
        yield_map(*args, harvest=bad, config=cfg)
    bad.write_text("row,apples\n1,1\n1,2\n")
    with pytest.raises(InputDataError, match="appears twice"):
        yield_map(*args, harvest=bad, config=cfg)


def test_a_harvested_row_the_map_has_no_line_for_predicts_zero(tmp_path):
    w = make_world(rows=1, trees_per_row=3, seed=32)
    csv = tmp_path / "h.csv"
    csv.write_text("row,apples\n1,50\n7,4\n")
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, harvest=csv,
                  config=YieldConfig(harvest=HarvestConfig(path="h.csv")))
    h = report_json(y["yield_summary"])["harvest"]
    assert h["unmatched"] == ["7"]
    rows = {r["unit"]: r for r in h["count"]["table_a1"]["rows"]}
    assert rows["7"]["predicted"] == 0.0 and rows["7"]["abs_error"] == 4.0
    n = y["rows"].column("count").to_numpy()[0]
    assert h["count"]["calibration"]["scale"] == pytest.approx(54 / n)
