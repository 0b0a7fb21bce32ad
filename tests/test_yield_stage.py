"""The yield stage end to end on small worlds: outputs, evaluation against truth, degenerate inputs."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest

from schemas.errors import ReportSchemaError
from schemas.reports.base import report_json, validate_report
from schemas.reports.georef import GeorefReport
from schemas import landmarks as ls
from schemas.errors import InputDataError, StageError
from schemas.yieldmap import APPLES, GRID, ROWS, TREES
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import SizeConfig
from stages.yieldmap.size import reference_density
from tests.worlds.yieldmap import make_world, write_truth


def _args(w, landmarks=None, observations=None):
    return (w.landmarks_refined if landmarks is None else landmarks,
            w.observations if observations is None else observations, w.poses_refined, w.camera, w.georef)


def test_outputs_follow_their_schemas_and_the_summary_is_json():
    w = make_world(rows=2, trees_per_row=4, seed=41, box_sigma_px=1.0, position_sigma_m=0.01)
    # every view counts for size here (the world's boxes are never cut by the border), so no radius is imputed
    y = yield_map(*_args(w), config=YieldConfig(size=SizeConfig(border_px=None)))
    for name, schema in (("apples", APPLES), ("grid", GRID), ("rows", ROWS), ("trees", TREES)):
        schema.validate(y[name], where=name)
    assert y["apples"].num_rows == w.landmarks_refined.num_rows
    s = json.loads(json.dumps(report_json(y["yield_summary"])))
    assert s["count"] == y["apples"].num_rows and s["count_imputed"] == 0
    lo, hi = s["mass_kg"]["interval"]
    assert lo < s["mass_kg"]["nominal"] < hi


def test_exact_world_matches_its_truth(tmp_path):
    w = make_world(rows=4, trees_per_row=5, seed=42)
    rho = reference_density(0.080, 0.200)
    truth = write_truth(w, tmp_path / "truth", rho)
    y = yield_map(*_args(w), truth=truth, config=YieldConfig())
    e = report_json(y["yield_summary"])["evaluation"]
    # the landmarks are exactly the apples seen >= 5 times, with exact boxes: no count error, mass to float32
    assert e["visible"]["count_error_pct"] == 0.0
    assert e["visible"]["mass_error_pct"] == pytest.approx(0.0, abs=1e-4)
    assert e["visible"]["truth_mass_in_interval"]
    assert e["all_apples"]["truth_count"] == len(w.info["all_xyz"])
    assert e["matched"]["pairs"] == y["apples"].num_rows
    assert e["matched"]["position_error_median_m"] == pytest.approx(0.0, abs=1e-6)
    assert sum(r["predicted"] for r in e["rows"]) == y["apples"].num_rows
    cal = e["calibrated_half_rows"]["count"]
    assert cal["harvested_rows"] == ["1", "3"] and cal["scale"] > 1.0


def test_no_landmarks_give_empty_tables_and_zero_totals():
    w = make_world(rows=1, trees_per_row=3, seed=43)
    y = yield_map(*_args(w, landmarks=ls.LANDMARKS_REFINED.empty()), config=YieldConfig())
    assert y["apples"].num_rows == 0 and y["rows"].num_rows == 0
    assert y["grid"].num_rows > 0 and y["grid"].column("count").to_numpy().sum() == 0
    assert report_json(y["yield_summary"])["mass_kg"]["nominal"] == 0.0


def test_landmarks_without_usable_views_are_an_error():
    w = make_world(rows=1, trees_per_row=3, seed=44)
    with pytest.raises(StageError, match="usable size view"):
        yield_map(*_args(w, observations=ls.OBSERVATIONS.empty()), config=YieldConfig())


def test_an_apple_without_views_gets_the_median_radius():
    w = make_world(rows=1, trees_per_row=4, seed=45)
    first = w.landmarks_refined.column("track_id")[0].as_py()
    obs = w.observations.filter(pa.compute.not_equal(w.observations.column("track_id"), first))
    y = yield_map(*_args(w, observations=obs), config=YieldConfig())
    a = y["apples"]
    assert a.column("radius_source").to_pylist().count("imputed") == 1
    r = a.column("radius_mm").to_numpy()
    assert r[0] == pytest.approx(np.median(r[1:]))
    assert report_json(y["yield_summary"])["count"] == w.landmarks_refined.num_rows


def test_bad_inputs_name_the_field():
    w = make_world(rows=1, trees_per_row=3, seed=46)
    with pytest.raises(ReportSchemaError, match=r"georef.json: GeorefReport field crs_epsg = missing"):
        validate_report(GeorefReport, {"origin": report_json(w.georef)["origin"]}, where="georef.json")
    lm = w.landmarks_refined
    bad = lm.set_column(1, "x_m", pa.array(np.where(np.arange(lm.num_rows) == 0, np.nan, lm.column("x_m"))))
    with pytest.raises(InputDataError, match="non-finite"):
        yield_map(*_args(w, landmarks=bad), config=YieldConfig())
    with pytest.raises(InputDataError, match="resolves to 2 files"):
        yield_map(*_args(w), layout=["a.gpkg", "b.gpkg"], config=YieldConfig())


def test_implausible_sizes_keep_their_count_and_take_the_imputed_radius():
    import pyarrow.compute as pc

    w = make_world(rows=1, trees_per_row=3, seed=43)
    obs = w.observations
    victim = obs.column("track_id")[0].as_py()
    big = pc.equal(obs.column("track_id"), victim)
    # the victim's boxes are 4x too large: its radius would be ~160 mm, outside the 20-60 mm of real fruit
    scaled = {c: pc.if_else(big, pc.multiply(obs.column(c), 4.0), obs.column(c)) for c in ("w_px", "h_px")}
    obs = obs.set_column(obs.schema.get_field_index("w_px"), "w_px", scaled["w_px"])
    obs = obs.set_column(obs.schema.get_field_index("h_px"), "h_px", scaled["h_px"])
    y = yield_map(*_args(w, observations=obs), config=YieldConfig(size=SizeConfig(border_px=None)))
    a = y["apples"].to_pandas().set_index("apple_id")
    assert a.loc[victim, "radius_source"] == "implausible"
    measured = a[a.radius_source == "measured"]
    assert a.loc[victim, "radius_mm"] == pytest.approx(np.median(measured.radius_mm), rel=1e-9)
    assert report_json(y["yield_summary"])["count"] == w.landmarks_refined.num_rows
    assert report_json(y["yield_summary"])["count_implausible_size"] == 1


def test_with_tracks_only_detected_boxes_size_and_the_score_response_is_undone():
    w = make_world(rows=2, trees_per_row=3, seed=47)
    truth_r = w.true_radius_m
    obs = w.observations
    n = obs.num_rows
    # every third observation's box is a propagated one, 1.5 times too big; the others are detected with a score
    # whose box response is known: box = silhouette * exp(0.8 (score - 1))
    rng = np.random.default_rng(3)
    propagated = np.arange(n) % 3 == 0
    score = rng.uniform(0.6, 1.0, n)
    gain = np.where(propagated, 1.5, np.exp(0.8 * (score - 1.0)))
    boxes = {c: obs.column(c).to_numpy() * gain for c in ("w_px", "h_px")}
    obs2 = obs.set_column(obs.schema.get_field_index("w_px"), "w_px", pa.array(boxes["w_px"], pa.float32()))
    obs2 = obs2.set_column(obs2.schema.get_field_index("h_px"), "h_px", pa.array(boxes["h_px"], pa.float32()))
    t = w.tracks
    tracks = t.set_column(t.schema.get_field_index("source"), "source",
                          pa.array(np.where(propagated, "propagated", "detected")))
    tracks = tracks.set_column(tracks.schema.get_field_index("score"), "score",
                               pa.array(np.where(propagated, np.nan, score), pa.float32(), mask=propagated))
    cfg = YieldConfig(size=SizeConfig(border_px=None, touch_gap_px=None, top_views=100))
    y = yield_map(*_args(w, observations=obs2), tracks=tracks, config=cfg)
    r = y["apples"].column("radius_mm").to_numpy() / 1000.0
    s = report_json(y["yield_summary"])["size"]
    # the slope is measured within apples on the log radius, whose derivative in the log box is 1 - O(r^2 / z^2)
    # (silhouette_extent's z^2 - r^2 terms; r / z <= 0.05 here, so within 0.25 %): 0.8 to 2e-3
    assert s["score_slope"] == pytest.approx(0.8, abs=2e-3)
    # the boxes are exact up to the known gain, which is undone up to the slope's error times (score - 1) <= 0.4:
    # every radius to 1e-3
    np.testing.assert_allclose(r, truth_r, rtol=1e-3)
    # without the tracks the propagated and the low-score boxes size the apples, and no radius is right
    y0 = yield_map(*_args(w, observations=obs2), config=cfg)
    r0 = y0["apples"].column("radius_mm").to_numpy() / 1000.0
    assert np.all(np.abs(r0 / truth_r - 1.0) > 1e-3)
