"""The map's colour classes include zero, its styles say so, and the matplotlib sheet stands in without QGIS."""

from __future__ import annotations

import sqlite3
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from stages.export import ExportConfig, export
from stages.export.colors import ZERO_RGBA, quantile_classes
from stages.export.map_layout import png_renderer
from stages.export.styles import graduated_qml, graduated_sld
from stages.yieldmap import YieldConfig, yield_map
from tests.worlds.yieldmap import make_world


def test_zero_class_holds_exactly_the_zeros_and_every_positive_value_is_classed():
    rng = np.random.default_rng(3)
    v = np.concatenate([np.zeros(7), rng.gamma(2.0, 1.5, 200)])
    cls = quantile_classes(v, 5, "YlOrRd", zero=True)
    k = cls.index(v)
    assert cls.n == 6 and (k[v == 0] == 0).all() and (k[v > 0] >= 1).all()
    # quantile classes of the positive values: each coloured class holds ~1/5 of them (ties at the edges aside)
    counts = np.bincount(k[v > 0], minlength=6)[1:]
    assert counts.sum() == 200 and counts.min() >= 200 / 5 - 2
    assert tuple(cls.rgba[0]) == tuple(ZERO_RGBA) and cls.labels("kg")[0] == "0 kg (none)"
    # a value is in the class whose [lower, upper] holds it, as QGIS takes the first range holding it
    for val, i in zip(v, k):
        assert cls.edges[i] <= val <= cls.edges[i + 1]
        assert not any(cls.edges[j] <= val <= cls.edges[j + 1] for j in range(i))


def test_the_qml_and_sld_draw_zero_with_the_grey_class():
    cls = quantile_classes(np.array([0.0, 0.0, 1.0, 2.0, 3.0]), 3, "YlOrRd", zero=True)
    root = ET.fromstring(graduated_qml("mass_kg", cls, "fill", label_unit="kg").split("\n", 1)[1])
    ranges = root.findall("renderer-v2/ranges/range")
    assert (float(ranges[0].get("lower")), float(ranges[0].get("upper"))) == (0.0, 0.0)
    assert float(ranges[1].get("lower")) == 0.0 and float(ranges[-1].get("upper")) == 3.0
    sld = ET.fromstring(graduated_sld("grid", "mass_kg", cls, "fill").split("?>", 1)[1])
    ogc = "{http://www.opengis.net/ogc}"
    # the first coloured rule excludes zero (SLD draws every matching rule, so 0 would be painted twice)
    assert sld.find(f".//{ogc}And/{ogc}PropertyIsGreaterThan") is not None


@pytest.fixture(scope="module")
def matplotlib_export(tmp_path_factory):
    w = make_world(rows=2, trees_per_row=3, seed=21)
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    files = export(y["apples"], y["grid"], y["rows"], y["trees"], w.poses_refined, w.frame_poses, w.tracks, w.georef,
                   y["yield_summary"], w.camera, config=ExportConfig(map_renderer="matplotlib"),
                   workdir=tmp_path_factory.mktemp("mpl"), run_name="mpl")
    return files, y


def test_the_matplotlib_sheet_says_so_and_the_geopackage_then_holds_no_project(matplotlib_export):
    files, _ = matplotlib_export
    assert png_renderer(files["map_png"]).startswith("matplotlib fallback")
    assert files["map_pdf"].read_bytes()[:5] == b"%PDF-"
    con = sqlite3.connect(files["gpkg"])
    try:
        assert not con.execute("SELECT 1 FROM sqlite_master WHERE name = 'qgis_projects'").fetchall()
    finally:
        con.close()


def test_the_report_embeds_the_map_sheet_and_names_its_renderer(matplotlib_export):
    from stages.report.stage import _map_section

    files, _ = matplotlib_export
    html = _map_section(files["map_png"])
    assert '<img alt="yield map sheet"' in html and "data:image/png;base64," in html
    assert "Drawn by: matplotlib fallback" in html
    assert _map_section(None) == ""


def test_zone_and_crop_load_layers_are_written_and_styled_when_the_yield_tables_carry_them(tmp_path):
    import pyarrow as pa
    import pyogrio

    from stages.export.map_layout import map_layers

    w = make_world(rows=2, trees_per_row=3, seed=21)
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    grid, trees = y["grid"], y["trees"]
    kg = grid.column("mass_kg").to_numpy()
    zone = np.where(kg <= 0, None, np.where(kg < np.median(kg[kg > 0]), "low", "high"))
    load = trees.column("count").to_numpy() / 12.0  # a trunk of 12 cm^2 TCSA for every tree

    def put(t, name, values):  # replace the yield stage's column, or add it where the stage has none
        arr = pa.array(values)
        return (t.set_column(t.column_names.index(name), name, arr) if name in t.column_names
                else t.append_column(name, arr))

    grid = put(grid, "zone", pa.array(zone.tolist(), pa.string()))
    trees = put(trees, "tcsa_cm2", np.full(trees.num_rows, 12.0))
    trees = put(trees, "fruit_per_tcsa_cm2", load)
    files = export(y["apples"], grid, y["rows"], trees, w.poses_refined, w.frame_poses, w.tracks, w.georef,
                   y["yield_summary"], w.camera, config=ExportConfig(map_renderer="matplotlib"), workdir=tmp_path)
    zones = pyogrio.read_dataframe(files["gpkg"], layer="yield_zones")
    assert len(zones) == grid.num_rows and zones["zone"].isna().sum() == int((kg <= 0).sum())
    crop = pyogrio.read_dataframe(files["gpkg"], layer="crop_load")
    np.testing.assert_allclose(crop["fruit_per_tcsa_cm2"], load)
    con = sqlite3.connect(files["gpkg"])
    try:
        styles = dict(con.execute("SELECT f_table_name, styleQML FROM layer_styles WHERE useAsDefault").fetchall())
    finally:
        con.close()
    assert 'type="categorizedSymbol"' in styles["yield_zones"] and 'attr="zone"' in styles["yield_zones"]
    assert 'attr="fruit_per_tcsa_cm2"' in styles["crop_load"] and 'lower="0"' in styles["crop_load"]
    b = type("B", (), {"trees": trees, "grid": grid, "summary": y["yield_summary"]})
    layers = {m.table: m.visible for m in map_layers(b)}
    assert layers["yield_zones"] is False and layers["crop_load"] is False and layers["grid"] is True


@pytest.mark.parametrize("mode", ["auto", "qgis"])
def test_a_failing_qgis_falls_back_in_auto_mode_and_fails_in_qgis_mode(tmp_path, monkeypatch, mode):
    from schemas.errors import StageError
    from stages.export import map_layout

    def broken(*args, **kwargs):
        raise StageError("export x.gpkg: QGIS layout render failed (exit 1): boom")

    monkeypatch.setattr(map_layout, "qgis_available", lambda: True)
    monkeypatch.setattr(map_layout, "render_qgis", broken)
    w = make_world(rows=1, trees_per_row=3, seed=23)
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    args = (y["apples"], y["grid"], y["rows"], y["trees"], w.poses_refined, w.frame_poses, w.tracks, w.georef,
            y["yield_summary"], w.camera)
    if mode == "qgis":
        with pytest.raises(StageError, match="QGIS layout render failed"):
            export(*args, config=ExportConfig(map_renderer="qgis"), workdir=tmp_path)
        return
    files = export(*args, config=ExportConfig(), workdir=tmp_path)
    assert png_renderer(files["map_png"]).startswith("matplotlib fallback (QGIS failed: export x.gpkg")


def test_a_size_grade_table_goes_into_the_geopackage_as_an_attribute_table(tmp_path):
    import pyarrow as pa
    import pyogrio

    w = make_world(rows=1, trees_per_row=3, seed=23)
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    grades = pa.table({"scope": ["block", "block", "row"], "row_id": pa.array([None, None, 1], pa.int32()),
                       "grade": ["<65", ">=65", "<65"], "lo_mm": [None, 65.0, None], "hi_mm": [65.0, None, 65.0],
                       "count": pa.array([3, 4, 3], pa.int64()), "mass_kg": [0.3, 0.6, 0.3]})
    files = export(y["apples"], y["grid"], y["rows"], y["trees"], w.poses_refined, w.frame_poses, w.tracks, w.georef,
                   y["yield_summary"], w.camera, grades, config=ExportConfig(map_renderer="matplotlib"),
                   workdir=tmp_path)
    back = pyogrio.read_dataframe(files["gpkg"], layer="size_grades", read_geometry=False)
    assert back["count"].tolist() == [3, 4, 3] and back["grade"].tolist() == ["<65", ">=65", "<65"]
