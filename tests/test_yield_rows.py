"""Rows and trees: inferred from the landmarks, or read from a layout file (GeoJSON lines, GeoPackage points)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from schemas.errors import InputDataError
from stages.common.frames import RunFrames
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import RowsConfig
from stages.yieldmap.rows import infer_rows
from tests.worlds.yieldmap import make_world


def _xy(w):
    lm = w.landmarks_refined
    return np.stack([lm.column(c).to_numpy() for c in ("x_m", "y_m")], 1)


def _run(w, layout=None, **rows):
    return yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, layout=layout,
                     config=YieldConfig(rows=RowsConfig(**rows)))


@pytest.mark.parametrize("azimuth", [12.0, 95.0, 141.0])
def test_inferred_rows_recover_direction_spacing_and_membership(azimuth):
    w = make_world(rows=4, trees_per_row=10, azimuth_deg=azimuth, seed=21)
    rows = infer_rows(_xy(w), expected_spacing_m=3.5, step_deg=0.5, bin_m=0.05, sigma_m=0.3, min_row_apples=10)
    assert rows.n == 4
    # parallel-line fit: across-row sd ~0.17 m over an along-row spread ~2.9 m with ~480 apples gives an
    # angular sd of ~0.17 / (2.9 sqrt(480)) rad ~ 0.15 deg; 1 deg is > 6 sd
    err = abs((rows.info["azimuth_deg"] - azimuth + 90.0) % 180.0 - 90.0)
    assert err < 1.0
    # each row offset is a mean over ~120 apples with across sd ~0.17 m: a gap has sd ~0.022 m; 0.1 m is 4.5 sd
    assert rows.info["spacing_m"] == pytest.approx(3.5, abs=0.1)
    y = _run(w)
    row_id = y["apples"].column("row_id").to_numpy()
    # the same partition as the truth (numbering may run the other way)
    pairs = set(zip(row_id.tolist(), w.true_row.tolist()))
    assert len(pairs) == 4


def test_rows_are_numbered_west_to_east_and_gaps_keep_their_numbers():
    w = make_world(rows=5, trees_per_row=6, azimuth_deg=5.0, seed=22)
    keep = w.true_row != 3  # the middle row carries no fruit
    lm = w.landmarks_refined.filter(keep)
    y = yield_map(lm, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    rows = y["rows"]
    # the fruitless middle row keeps its number and is listed with zero fruit, halfway between its neighbours
    assert rows.column("row_id").to_pylist() == [1, 2, 3, 4, 5]
    assert rows.column("count").to_pylist()[2] == 0
    x0 = rows.column("x0_m").to_numpy()
    assert (np.diff(x0) > 0).all()
    mid = np.array([rows.column("x0_m")[2].as_py(), rows.column("y0_m")[2].as_py()])
    ends = np.stack([rows.column("x0_m").to_numpy(), rows.column("y0_m").to_numpy()], 1)
    # its line sits on the lattice: across-row distance to rows 2 and 4 equal (a row offset has sd ~2 cm)
    nrm = np.array([math.cos(math.radians(5.0)), -math.sin(math.radians(5.0))])
    assert abs(abs((mid - ends[1]) @ nrm) - abs((ends[3] - mid) @ nrm)) < 0.1
    # and no trees: without fruit or a layout its trunks are unknown
    assert 3 not in set(y["trees"].column("row_id").to_pylist())
    without = yield_map(lm, w.observations, w.poses_refined, w.camera, w.georef,
                        config=YieldConfig(rows=RowsConfig(gap_rows=False)))
    assert without["rows"].column("row_id").to_pylist() == [1, 2, 4, 5]
    first = _run(w, first_row_id=2, reverse_numbering=True)["rows"].column("row_id").to_pylist()
    assert first == [2, 3, 4, 5, 6]


def test_inferred_trees_sit_at_the_planted_positions():
    w = make_world(rows=2, trees_per_row=10, apples_per_tree=20, seed=23, cluster_sd_m=0.12)
    y = _run(w)
    t = y["trees"]
    xy = np.stack([t.column("x_m").to_numpy(), t.column("y_m").to_numpy()], 1)
    th = math.radians(w.azimuth_deg)
    d = np.array([math.sin(th), math.cos(th)])
    truth = np.concatenate([w.row_starts[r] + np.arange(10)[:, None] * 1.0 * d for r in range(2)])
    dist = np.min(np.linalg.norm(xy[:, None] - truth[None], axis=-1), axis=1)
    # the phase comes from ~200 apples per row spread 0.12 m around trunks: its sd is ~0.12 / sqrt(200) ~ 1 cm
    used = t.column("count").to_numpy() > 0
    assert np.median(dist[used]) < 0.05
    # every apple went to the tree of its own trunk (apples hang within +-0.36 m = 3 sd of it, < half the spacing)
    assert np.mean(y["apples"].column("tree_id").to_numpy() == w.true_tree) > 0.98


def _lonlat(frames: RunFrames, xy: np.ndarray) -> np.ndarray:
    g = frames.enu_to_wgs84(np.column_stack([xy, np.zeros(len(xy))]))
    return g[:, [1, 0]]


def test_layout_row_lines_from_geojson_assign_apples(tmp_path):
    w = make_world(rows=3, trees_per_row=6, seed=24)
    f = RunFrames.from_origin(w.georef.origin, w.georef.crs_epsg)
    feats = []
    for r, (s, e) in enumerate(zip(w.row_starts, w.row_ends)):
        feats.append({"type": "Feature", "properties": {"row": str(2 * r + 2)},
                      "geometry": {"type": "LineString", "coordinates": _lonlat(f, np.array([s, e])).tolist()}})
    path = tmp_path / "rows.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    y = _run(w, layout=path)
    rows = y["rows"]
    assert rows.column("source").to_pylist() == ["layout"] * 3
    assert rows.column("row_id").to_pylist() == [2, 4, 6]
    np.testing.assert_array_equal(y["apples"].column("row_id").to_numpy(), 2 * w.true_row)
    assert rows.column("length_m").to_numpy() == pytest.approx(np.full(3, 5.0), abs=1e-3)


def test_layout_tree_points_from_a_geopackage_in_utm(tmp_path):
    import geopandas as gpd
    import shapely

    w = make_world(rows=2, trees_per_row=5, seed=25)
    f = RunFrames.from_origin(w.georef.origin, w.georef.crs_epsg)
    th = math.radians(w.azimuth_deg)
    d = np.array([math.sin(th), math.cos(th)])
    pts, row, tree = [], [], []
    for r in range(2):
        for t in range(5):
            pts.append(w.row_starts[r] + t * d)
            row.append(f"R{r + 1}")
            tree.append(f"T{r + 1}.{t + 1}")
    en = f.enu_to_projected(np.column_stack([np.array(pts), np.zeros(len(pts))]))
    df = gpd.GeoDataFrame({"row": row, "tree": tree}, geometry=shapely.points(en), crs=f"EPSG:{f.crs_epsg}")
    path = tmp_path / "trees.gpkg"
    df.to_file(path, layer="trees", driver="GPKG")
    y = _run(w, layout=path)
    assert y["rows"].column("name").to_pylist() == ["R1", "R2"]
    t = y["trees"]
    assert sorted(t.column("name").to_pylist()) == sorted(tree)
    names = dict(zip(t.column("tree_id").to_pylist(), t.column("name").to_pylist()))
    got = [names[i] for i in y["apples"].column("tree_id").to_pylist()]
    want = [f"T{r}.{(k % 10000)}" for r, k in zip(w.true_row, w.true_tree)]
    assert np.mean(np.array(got) == np.array(want)) > 0.98


def test_layout_without_crs_is_an_error_naming_the_file(tmp_path):
    import geopandas as gpd
    import shapely

    path = tmp_path / "nocrs.gpkg"
    with pytest.warns(UserWarning, match="crs"):
        gpd.GeoDataFrame({"row": ["1"]}, geometry=[shapely.linestrings([[0, 0], [1, 1]])], crs=None).to_file(
            path, driver="GPKG")
    w = make_world(rows=1, trees_per_row=3, seed=26)
    with pytest.raises(InputDataError, match="nocrs.gpkg.*no CRS"):
        _run(w, layout=path)


def test_tree_points_without_rows_and_too_few_to_infer_them_are_an_error(tmp_path):
    path = tmp_path / "one.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [-50.88, -28.51]}}]}))
    w = make_world(rows=1, trees_per_row=3, seed=26)
    with pytest.raises(InputDataError, match="one.geojson"):
        _run(w, layout=path)
