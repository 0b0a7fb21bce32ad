"""Each deliverable read back with an independent reader: totals, coordinates, escaping, styles."""

from __future__ import annotations

import csv
import sqlite3
import xml.etree.ElementTree as ET

import numpy as np
import pyarrow as pa
import pytest

from schemas.reports.base import report_json
from stages.common.frames import RunFrames
from stages.export import ExportConfig, export
from stages.export.kml import KML_NS
from stages.yieldmap import YieldConfig, yield_map
from tests.worlds.yieldmap import make_world


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    w = make_world(rows=3, trees_per_row=4, seed=51, box_sigma_px=1.0, position_sigma_m=0.01, displace=True)
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    # a row label that needs escaping in XML
    rows = y["rows"]
    names = rows.column("name").to_pylist()
    names[0] = 'Fila <2> & "Fuji"'
    rows = rows.set_column(rows.schema.get_field_index("name"), "name", pa.array(names))
    files = export(y["apples"], y["grid"], rows, y["trees"], w.poses_refined, w.frame_poses, w.tracks, w.georef,
                   y["yield_summary"], config=ExportConfig(), workdir=tmp_path_factory.mktemp("out"))
    return files, {**y, "rows": rows}, w


def test_geopackage_layers_carry_every_apple_and_the_totals(out):
    import pyogrio

    files, y, w = out
    info = pyogrio.read_info(files["gpkg"], layer="apples")
    assert info["crs"] == f"EPSG:{w.georef.crs_epsg}" and info["features"] == y["apples"].num_rows
    grid = pyogrio.read_dataframe(files["gpkg"], layer="grid")
    assert grid["mass_kg"].sum() == pytest.approx(report_json(y["yield_summary"])["mass_kg"]["nominal"], rel=1e-12)
    # every polygon is the cell of its row: area = size^2 and the west edge where the table says
    assert np.allclose(grid.geometry.area, grid["size_m"] ** 2)
    assert np.allclose(grid.geometry.bounds["minx"], grid["easting_min_m"])
    apples = pyogrio.read_dataframe(files["gpkg"], layer="apples")
    np.testing.assert_allclose(apples.geometry.x, y["apples"].column("easting_m").to_numpy())
    con = sqlite3.connect(files["gpkg"])
    try:
        assert con.execute("PRAGMA application_id").fetchone()[0] == 0x47504B47  # 'GPKG'
        assert con.execute("PRAGMA user_version").fetchone()[0] == 10300
        styles = dict(con.execute("SELECT f_table_name, styleQML FROM layer_styles WHERE useAsDefault").fetchall())
    finally:
        con.close()
    assert set(styles) == {"apples", "grid", "rows", "trees", "trajectory_fused", "trajectory_refined", "yield_zones",
                           "crop_load"}
    for qml in styles.values():
        ET.fromstring(qml.split("\n", 1)[1])  # well-formed after the DOCTYPE line
    assert 'attr="mass_kg"' in styles["grid"] and "radius_mm" in styles["apples"]


def test_kml_is_escaped_wgs84_and_matches_the_tables(out):
    files, y, w = out
    root = ET.parse(files["kml"]).getroot()
    assert root.tag == f"{{{KML_NS}}}kml"
    ns = {"k": KML_NS}
    folders = {f.find("k:name", ns).text: f for f in root.iter(f"{{{KML_NS}}}Folder")}
    rows = folders["rows"].findall("k:Placemark", ns)
    assert rows[0].find("k:name", ns).text == 'Fila <2> & "Fuji"'
    raw = files["kml"].read_text()
    assert "Fila &lt;2&gt; &amp; \"Fuji\"" in raw
    apples = folders["apples"].findall("k:Placemark", ns)
    assert len(apples) == y["apples"].num_rows
    lon, lat, h = map(float, apples[0].find("k:Point/k:coordinates", ns).text.split(","))
    f = RunFrames.from_origin(w.georef.origin, w.georef.crs_epsg)
    enu = f.wgs84_to_enu([lat], [lon], [h])[0]
    a0 = y["apples"].slice(0, 1).to_pylist()[0]
    # 8 decimals of a degree are ~1 mm
    np.testing.assert_allclose(enu, [a0["x_m"], a0["y_m"], a0["z_m"]], atol=2e-3)
    assert "Apples: " in root.find("k:Document/k:description", ns).text


def test_geotiff_ply_csv_and_mot_read_back(out):
    import open3d as o3d
    import rasterio

    files, y, w = out
    total = report_json(y["yield_summary"])["mass_kg"]["nominal"]
    with rasterio.open(files["geotiff"]) as ds:
        assert ds.read(1, masked=True).astype(float).sum() == pytest.approx(total, rel=1e-6)
    pc = o3d.io.read_point_cloud(str(files["ply"]))
    xyz = np.asarray(pc.points)
    a = y["apples"]
    np.testing.assert_allclose(xyz, np.stack([a.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1))
    with open(files["summary_csv"]) as fh:
        lines = list(csv.DictReader(fh))
    row_kg = sum(float(r["mass_kg"]) for r in lines if r["scope"] in ("row", "unassigned"))
    total_line = [r for r in lines if r["scope"] == "total"][0]
    assert row_kg == pytest.approx(float(total_line["mass_kg"]), rel=1e-5)
    assert int(total_line["count"]) == a.num_rows
    mot = np.loadtxt(files["mot"], delimiter=",")
    assert len(mot) == w.tracks.num_rows
    assert mot[:, 0].min() == w.tracks.column("frame_id").to_numpy().min() + 1


def test_a_run_without_apples_still_exports_every_file(tmp_path):
    import pyogrio

    from schemas import landmarks as ls

    w = make_world(rows=1, trees_per_row=3, seed=52)
    y = yield_map(ls.LANDMARKS_REFINED.empty(), w.observations, w.poses_refined, w.camera, w.georef,
                  config=YieldConfig())
    files = export(y["apples"], y["grid"], y["rows"], y["trees"], w.poses_refined, w.frame_poses, w.tracks,
                   w.georef, y["yield_summary"], config=ExportConfig(), workdir=tmp_path)
    assert all(p.exists() for p in files.values())
    assert pyogrio.read_info(files["gpkg"], layer="apples")["features"] == 0
    assert pyogrio.read_info(files["gpkg"], layer="grid")["features"] == y["grid"].num_rows > 0
