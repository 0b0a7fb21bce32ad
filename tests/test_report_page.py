"""The HTML report: self-contained, every section present, numbers from the run, residuals computed exactly."""

from __future__ import annotations

import base64
import html.parser
import re

import numpy as np
import pytest

from schemas.reports.base import report_json
from schemas.reports.refine import RefineReport
from schemas.types import Intrinsics
from stages.report import ReportConfig, report
from stages.report.markup import esc
from stages.report.residuals import reprojection
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import HarvestConfig
from tests.worlds.yieldmap import make_world, write_truth


class _Collect(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.srcs, self.links, self.h2 = [], [], []
        self._in_h2 = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag in ("img", "script") and "src" in a:
            self.srcs.append(a["src"])
        if tag == "link":
            self.links.append(a.get("href"))
        self._in_h2 = tag == "h2"

    def handle_data(self, data):
        if self._in_h2:
            self.h2.append(data)
            self._in_h2 = False


PROVENANCE = {"run": "tiny_twin", "orchard_version": "0.1.0", "config": {"yield": {"grid": {"size_m": 1.0}}},
              "stages": {"refine": {"build": "b" * 32, "code_version": "sha256:" + "c" * 64,
                                    "params_hash": "sha256:" + "d" * 64, "started_at": "2025-03-14T18:00:00+00:00",
                                    "wall_s": 12.5, "inputs": {"tracks": "sha256:" + "e" * 64}, "external": {}}}}


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    w = make_world(rows=3, trees_per_row=4, seed=61, box_sigma_px=1.0, position_sigma_m=0.01, displace=True)
    csv = tmp / "harvest.csv"
    csv.write_text("row,apples,kg\nrow 1,80,\nrow 3,70,\n")
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, harvest=csv,
                  truth=write_truth(w, tmp / "truth", 746.0), config=YieldConfig(harvest=HarvestConfig(path="h")))
    out = report(y["yield_summary"], y["apples"], y["grid"], y["rows"], w.poses_refined, w.frame_poses,
                 w.observations, w.observations, w.landmarks_init, w.landmarks_refined, w.camera,
                 RefineReport.model_validate({
                     "solver": "isam2-batch", "status": "refined",
                     "problem": {"frames": 0, "landmarks": 0, "observations": 0},
                     "dropped": {k: 0 for k in ("frames_non_finite_pose", "frames_without_prior",
                                                "observations_frame_without_pose", "observations_non_finite",
                                                "observations_outlier", "observations_unknown_landmark")}
                     | {"frames_non_finite_pose_ids": []}}), y["trees"], y["size_grades"],
                 provenance=PROVENANCE, config=ReportConfig(), workdir=tmp / "work")["report"]
    return out.read_text(), y, w


def test_page_is_self_contained_with_decodable_figures(page):
    text, _, _ = page
    p = _Collect()
    p.feed(text)
    assert p.links == [] and len(p.srcs) == 5
    for src in p.srcs:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert not re.search(r'(src|href)="https?://', text)
    assert p.h2[:5] == ["Yield", "Per row", "Size grades", "Per tree", "Against the synthetic twin's ground truth"]
    assert "Diagnostics" in p.h2 and "Provenance" in p.h2


def test_page_states_the_runs_numbers(page):
    text, y, _ = page
    s = report_json(y["yield_summary"])
    assert f"{s['count']:,}" in text
    assert f"{s['mass_kg']['nominal']:,.1f} kg" in text
    lo, hi = s["mass_kg"]["interval"]
    assert f"{lo:,.1f} &ndash; {hi:,.1f} kg" in text
    assert "paper Table A1" in text and "leave-one-row-out" in text
    assert "tiny_twin" in text and "c" * 12 in text and "isam2-batch" in text


def test_page_shows_grades_trees_and_zones_in_field_numbers(page):
    text, y, _ = page
    s = y["yield_summary"]
    for g in s.grades:
        assert f"<td class=l>{esc(g.grade)}</td><td>{esc(g.count)}</td>" in text
    assert "Apples per grade and row" in text and "Yield zones" in text
    t = y["trees"].sort_by([("row_id", "ascending"), ("tree_id", "ascending")]).slice(0, 1).to_pylist()[0]
    assert f"<td class=l>{t['row_id']}</td><td class=l>{t['tree_id'] % 10000}</td><td class=l>{t['name']}</td>" in text
    # the Per row table leads with the field number, in order
    first = y["rows"].sort_by("row_id").slice(0, 1).to_pylist()[0]
    assert f"<td class=l>{first['row_id']}</td><td class=l>{first['name']}</td>" in text


def test_reprojection_residuals_are_exact_for_exact_observations():
    w = make_world(rows=1, trees_per_row=3, seed=62)
    intr = Intrinsics.from_camera_table(w.camera)
    r = reprojection(w.observations, w.landmarks_refined, w.poses_refined, intr)
    # u, v are float32 (~1e-4 px at 1000 px); the landmarks are the true apples
    assert r.skipped == 0 and len(r.px) == w.observations.num_rows
    assert r.px.max() < 1e-3
    # the fused poses are shifted by up to ~0.25 m: residuals grow by f * shift / depth, tens of px
    before = reprojection(w.observations, w.landmarks_refined, w.frame_poses, intr)
    assert np.median(before.px) > 10 * np.median(r.px) + 5
    st = before.stats()
    assert st["n"] == len(before.px) and 0 <= st["share_over_10px"] <= st["share_over_5px"] <= 1
