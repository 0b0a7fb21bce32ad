"""JSON report models: round trips of stage outputs, one-line errors at read and write time."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.dag import Dag, Input, Output, StageSpec
from pipeline.runner import Runner, RunOptions
from pipeline.runs import RunPaths
from schemas.errors import ReportSchemaError, SchemaError
from schemas.reports.base import Report, report_json, validate_report
from schemas.reports.georef import GeorefReport
from schemas.reports.yield_summary import YieldSummary
from stages.georef import GeorefConfig, georef
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import HarvestConfig
from tests.worlds.boom import BoomConfig, BoomSummary, make_runner
from tests.worlds.georef import drive, georef_tables
from tests.worlds.yieldmap import make_world, write_truth


def _round_trip(model, doc):
    """The document as the store writes it, read back and written again: unchanged."""
    text = json.dumps(report_json(validate_report(model, doc, "written")), sort_keys=True)
    again = validate_report(model, json.loads(text), "read")
    assert json.dumps(report_json(again), sort_keys=True) == text
    return again


def test_georef_report_round_trips_with_typed_origin():
    stamps, xyz, R = drive()
    gnss, poses, index = georef_tables(stamps, xyz, R, xyz)
    out = georef(gnss, poses, index, config=GeorefConfig())
    rep = _round_trip(GeorefReport, out["georef"])
    assert rep == out["georef"]
    # without a configured origin the first used fix is the origin; every fix has a pose at its stamp
    assert rep.origin.latitude_deg == gnss["latitude_deg"][0].as_py()
    assert rep.alignment is not None and rep.alignment.pairs == len(stamps)


def test_yield_summary_with_harvest_and_evaluation_round_trips(tmp_path):
    w = make_world(rows=3, trees_per_row=4, seed=61, box_sigma_px=1.0, position_sigma_m=0.01, displace=True)
    csv = tmp_path / "harvest.csv"
    csv.write_text("row,apples,kg\nrow 1,80,\nrow 3,70,\n")
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, harvest=csv,
                  truth=write_truth(w, tmp_path / "truth", 746.0), config=YieldConfig(harvest=HarvestConfig(path="h")))
    s = _round_trip(YieldSummary, y["yield_summary"])
    assert s.harvest is not None and s.evaluation is not None
    assert s.count == y["apples"].num_rows
    # mass is additive: the apples' masses sum to the summary's nominal total
    assert s.mass_kg.nominal == pytest.approx(float(np.sum(y["apples"].column("mass_g").to_numpy())) / 1000.0,
                                              rel=1e-12)


def test_malformed_georef_names_the_field():
    good = {"origin": {"latitude_deg": -28.5, "longitude_deg": -50.9, "altitude_m": 960.0}, "crs_epsg": 32722,
            "fixes": {"total": 0, "used": 0, "rejected": {}}, "align": "none", "rotation": "yaw",
            "priors": {"source": "aligned", "poses": 0, "with_prior": 0}, "frames_with_pose": 0}
    no_lat = json.loads(json.dumps(good))
    del no_lat["origin"]["latitude_deg"]
    with pytest.raises(ReportSchemaError, match=r"^g.json: GeorefReport field origin.latitude_deg = missing"):
        validate_report(GeorefReport, no_lat, "g.json")
    for text in ("UTM22S", "32722"):  # a number written as a string is not coerced
        with pytest.raises(ReportSchemaError, match=rf"field crs_epsg = '{text}': Input should be a valid integer"):
            validate_report(GeorefReport, {**good, "crs_epsg": text}, "g.json")
    with pytest.raises(ReportSchemaError, match=r"field extra = 1: Extra inputs are not permitted"):
        validate_report(GeorefReport, {**good, "extra": 1}, "g.json")


class ReadGeoref(Report):
    latitude_deg: float


def read_georef(georef: GeorefReport, *, config: BoomConfig):
    """Receives the typed georef report."""
    return {"summary": ReadGeoref(latitude_deg=georef.origin.latitude_deg)}


def test_a_malformed_georef_on_disk_fails_at_read_time_in_one_line(husky_project):
    p = husky_project
    make_runner(p, None).run(RunOptions(only=("ingest", "georef")))
    base = make_runner(p, None)
    dag = Dag([*base.dag.specs.values(), StageSpec(
        "reader", "tests.test_reports:read_georef", "boom", inputs=(Input("georef.georef", "georef"),),
        outputs=(Output("summary", "json", ReadGeoref),))])
    runner = Runner(RunPaths(p.root, "husky"), base.cfg, dag)
    runner.run(RunOptions(only=("reader",)))
    f = runner.store.stage_dir("georef") / "georef.json"
    doc = json.loads(f.read_text())
    read = json.loads(runner.store.stage_dir("reader").joinpath("summary.json").read_text())
    assert read["latitude_deg"] == doc["origin"]["latitude_deg"]
    del doc["origin"]["latitude_deg"]
    f.write_text(json.dumps(doc))
    with pytest.raises(ReportSchemaError) as exc:
        runner.run(RunOptions(only=("reader",), force=True))
    msg = str(exc.value)
    assert "\n" not in msg and str(f) in msg and "origin.latitude_deg = missing" in msg


def leaky(imu, *, config: BoomConfig):
    return {"summary": {"chunks": 1, "surprise": 2}}


def test_a_report_with_an_extra_key_fails_at_write_time_and_writes_nothing(husky_project):
    p = husky_project
    make_runner(p, None).run(RunOptions(only=("ingest",)))
    base = make_runner(p, None)
    dag = Dag([*base.dag.specs.values(), StageSpec(
        "leaky", "tests.test_reports:leaky", "boom", inputs=(Input("ingest.imu", "imu"),),
        outputs=(Output("summary", "json", BoomSummary),))])
    runner = Runner(RunPaths(p.root, "husky"), base.cfg, dag)
    with pytest.raises(SchemaError, match=r"leaky/summary.json: BoomSummary field surprise = 2"):
        runner.run(RunOptions(only=("leaky",)))
    assert not runner.store.stage_dir("leaky").exists()
    assert not list((p.root / "data" / "artifacts" / "husky" / ".staging").iterdir())
