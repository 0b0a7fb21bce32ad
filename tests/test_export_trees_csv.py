"""``trees.csv`` for field crews: every tree in field order, its totals, grade counts and crop load."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from stages.export.base import ExportBundle
from stages.export.config import ExportConfig
from stages.export.trees_csv import TreesCsvExporter
from stages.common.frames import RunFrames
from stages.yieldmap import YieldConfig, yield_map
from tests.worlds.yieldmap import make_world


def test_trees_csv_lists_every_tree_with_grades_that_add_up_to_its_count(tmp_path):
    w = make_world(rows=2, trees_per_row=6, seed=81)
    keep = w.true_tree != 10004  # a fruitless tree inside row 1
    lm = w.landmarks_refined.filter(keep)
    # grade edges around the world's 80 mm mean diameter, so apples land in several grades
    cfg = YieldConfig.model_validate({"grades": {"edges_mm": [76.0, 80.0, 84.0]}})
    y = yield_map(lm, w.observations, w.poses_refined, w.camera, w.georef, config=cfg)
    frames = RunFrames.from_origin(w.georef.origin, w.georef.crs_epsg)
    bundle = ExportBundle(y["apples"], y["grid"], y["rows"], y["trees"], np.zeros((0, 3)), np.zeros((0, 3)),
                          w.tracks, y["yield_summary"], frames, ExportConfig())
    path = TreesCsvExporter().write(bundle, tmp_path / "trees.csv")
    with open(path) as fh:
        lines = list(csv.DictReader(fh))
    assert len(lines) == y["trees"].num_rows == 12
    grades = [c for c in lines[0] if c.startswith("grade_")]
    assert grades == ["grade_<76", "grade_76-80", "grade_80-84", "grade_>84"]
    for r in lines:
        assert sum(int(r[g]) for g in grades) == int(r["count"])
    # field order: by row, then tree number
    keys = [(int(r["row"]), int(r["tree"])) for r in lines]
    assert keys == sorted(keys) and keys[0] == (1, 1)
    empty = [r for r in lines if (r["row"], r["tree"]) == ("1", "4")][0]
    assert empty["count"] == "0" and empty["diameter_mean_mm"] == "" and float(empty["mass_kg"]) == 0.0
    total = sum(float(r["mass_kg"]) for r in lines)
    assert total == pytest.approx(y["trees"].column("mass_kg").to_numpy().sum(), rel=1e-5)
    # WGS84 to 9 decimals (half a 1e-9 deg rounding step ~ 0.06 mm)
    assert float(lines[0]["latitude_deg"]) == pytest.approx(y["trees"].column("latitude_deg")[0].as_py(), abs=6e-10)
    assert lines[0]["fruit_per_tcsa_cm2"] == ""  # no trunk diameters without a layout


def test_layout_labels_cannot_become_spreadsheet_formulas_or_control_characters():
    # the one CSV sanitiser that trees.csv writes its labels through
    from stages.export.sanitise import csv_text as safe_text

    assert safe_text('=HYPERLINK("http://x")') == "'=HYPERLINK(\"http://x\")"
    assert [safe_text(v) for v in ("+1", "-2", "@a", "T\x1b[31m1\x01", "3-4")] == ["'+1", "'-2", "'@a", "T[31m1",
                                                                                   "3-4"]
