"""The twin's planting plan (``orchard sim-layout``) read back as a layout: every tree with the truth's ids."""

from __future__ import annotations

import csv
import json

import numpy as np
import pyarrow.parquet as pq

from schemas import ground_truth as gt
from stages.common.frames import RunFrames
from stages.yieldmap.layout import read_layout
from stages.yieldmap.layout_csv import CsvColumns
from sim.planting import TRUNK_HEIGHT_M, write_planting_plan

ORIGIN = (-28.51, -50.88, 960.0)


def _truth(folder, rows: int, trees_per_row: int):
    """A truth folder with ``rows`` x ``trees_per_row`` trees 1 m apart, rows 3.5 m apart, and one tapered trunk
    cylinder per tree (radius 40 -> 30 mm over its first 0.8 m)."""
    folder.mkdir()
    (folder / "scene.json").write_text(json.dumps({"origin": dict(zip(("latitude_deg", "longitude_deg",
                                                                       "altitude_m"), ORIGIN))}))
    r, j = np.meshgrid(np.arange(1, rows + 1), np.arange(trees_per_row), indexing="ij")
    r, j = r.ravel(), j.ravel()
    n = len(r)
    x, y = -(r - 1) * 3.5, j * 1.0
    pq.write_table(gt.TREES.table({
        "tree_id": np.arange(n), "row_id": r.astype(np.int32), "index_in_row": j.astype(np.int32), "x_m": x,
        "y_m": y, "z_m": np.zeros(n), "height_m": np.full(n, 3.0), "load_factor": np.ones(n),
        "fruitless": np.zeros(n, bool), "n_apples": np.zeros(n, np.int32), "mass_kg": np.zeros(n)}),
        folder / "trees.parquet")
    pq.write_table(gt.BRANCHES.table({
        "branch_id": np.arange(n), "tree_id": np.arange(n), "kind": ["trunk"] * n, "start_x_m": x, "start_y_m": y,
        "start_z_m": np.zeros(n), "end_x_m": x, "end_y_m": y, "end_z_m": np.full(n, 0.8),
        "radius_start_m": np.full(n, 0.040), "radius_end_m": np.full(n, 0.030)}), folder / "branches.parquet")
    return np.column_stack([x, y]), r, j


def test_the_twins_plan_gives_all_its_trees_with_the_truths_row_and_tree_ids(tmp_path):
    xy, r, j = _truth(tmp_path / "truth", rows=9, trees_per_row=10)
    path = write_planting_plan(tmp_path / "truth", tmp_path / "layout.csv")
    with open(path) as fh:
        assert next(csv.reader(fh)) == ["row", "tree", "x", "y", "trunk_diameter_mm"]
    frames = RunFrames(ORIGIN, 32722)
    rows, trees = read_layout(path, frames, layer=None, row_field="row", tree_field="tree", expected_spacing_m=3.5,
                              csv=CsvColumns())
    assert rows.n == 9 and trees.n == 90
    assert sorted(trees.tree_id.tolist()) == sorted((r * 10000 + j + 1).tolist())
    order = np.argsort(r * 10000 + j + 1)
    # 9 decimals of a degree are ~0.1 mm
    np.testing.assert_allclose(trees.xy, xy[order], atol=1e-3)
    # the trunk at 0.30 m of a cylinder tapering 80 -> 60 mm over 0.8 m: 80 - 20 * 0.3 / 0.8 = 72.5 mm
    assert TRUNK_HEIGHT_M == 0.30
    np.testing.assert_allclose(trees.trunk_diameter_mm, 72.5, atol=0.05)
    # row lines run from tree 1 to the last tree
    np.testing.assert_allclose(rows.lines[0][0], xy[0], atol=1e-3)
    np.testing.assert_allclose(rows.lines[0][-1], xy[9], atol=1e-3)


def test_the_cli_writes_the_plan(tmp_path):
    from pipeline.cli import main

    _truth(tmp_path / "truth", rows=2, trees_per_row=3)
    assert main(["sim-layout", str(tmp_path / "truth"), "--out", str(tmp_path / "plan.csv")]) == 0
    with open(tmp_path / "plan.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 6


def test_the_truth_comparison_counts_trees_with_the_truths_ids_and_grades_by_true_diameter(tmp_path):
    from stages.yieldmap import YieldConfig, yield_map
    from stages.yieldmap.size import reference_density
    from tests.worlds.yieldmap import make_world, write_truth

    w = make_world(rows=2, trees_per_row=5, seed=91)
    truth = write_truth(w, tmp_path / "truth", reference_density(0.080, 0.200))
    th = np.radians(w.azimuth_deg)
    trunks = w.row_starts[:, None, :] + np.arange(5)[None, :, None] * np.array([np.sin(th), np.cos(th)])
    trunks = trunks.reshape(-1, 2)
    r, j = np.repeat([1, 2], 5), np.tile(np.arange(5), 2)
    pq.write_table(gt.TREES.table({
        "tree_id": np.arange(10), "row_id": r.astype(np.int32), "index_in_row": j.astype(np.int32),
        "x_m": trunks[:, 0], "y_m": trunks[:, 1], "z_m": np.zeros(10), "height_m": np.full(10, 3.0),
        "load_factor": np.ones(10), "fruitless": np.zeros(10, bool), "n_apples": np.zeros(10, np.int32),
        "mass_kg": np.zeros(10)}), truth / "trees.parquet")
    cfg = YieldConfig.model_validate({"grades": {"edges_mm": [78.0, 82.0]}})
    e = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, truth=truth,
                  config=cfg)["yield_summary"].evaluation
    t = e.trees
    # inferred trees of an exact world sit within ~1 cm of the trunks, numbered like the truth (south-west)
    assert (t.map_trees, t.matched, t.matched_same_id, t.phantom, t.missing_fruit_row) == (10, 10, 10, 0, 0)
    assert t.fruit_row_within_tolerance == 10 and t.offset_max_m < 0.05
    # the landmarks are the apples seen >= 5 times with exact boxes: the same apples per grade, save those whose
    # float32 box rounding moves them across an edge (true diameters within 0.01 mm of one)
    d = 2.0 * w.info["all_radius"][w.info["seen"] >= 5] * 1000.0
    near = int(sum(np.sum(np.abs(d - edge) < 0.01) for edge in (78.0, 82.0)))
    assert sum(abs(g.predicted - g.truth_visible) for g in e.grades) <= near
    assert [g.grade for g in e.grades] == ["<78", "78-82", ">82"]


def test_the_twins_row_plan_places_its_trees_evenly_between_the_first_and_last(tmp_path):
    xy, r, j = _truth(tmp_path / "truth", rows=3, trees_per_row=4)
    path = write_planting_plan(tmp_path / "truth", tmp_path / "rows.csv", form="rows")
    rows, trees = read_layout(path, RunFrames(ORIGIN, 32722), layer=None, row_field="row", tree_field="tree",
                              expected_spacing_m=3.5, csv=CsvColumns())
    assert trees.n == 12 and sorted(trees.tree_id.tolist()) == sorted((r * 10000 + j + 1).tolist())
    # the twin's trees here are exactly 1 m apart, so even placement between the ends is exact (to ~0.1 mm)
    np.testing.assert_allclose(trees.xy, xy[np.argsort(r * 10000 + j + 1)], atol=1e-3)
