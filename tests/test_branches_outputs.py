"""The branch obstacles' deliverables (issue 15 "Outputs"): the ``hazards`` layer of the GeoPackage with its
style, the capsules PLY mesh and the report's closest-approach section, on a small synthetic yield world with
capsules of known clearance."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from schemas.branches import CAPSULES
from schemas.reports.branches import BranchesReport
from stages.branches import BranchesConfig
from stages.branches.capsules import Capsules
from stages.branches.ply import (
    MIN_DRAWN_RADIUS_M,
    SIDES,
    prism_mesh,
    write_capsules_ply,
)
from stages.branches.stage import _report, capsule_table
from stages.common.frames import RunFrames
from stages.export import ExportConfig, export
from stages.export.hazards_layer import clearance_classes
from stages.report.branches_section import section
from stages.yieldmap import YieldConfig, yield_map
from tests.worlds.yieldmap import make_world

CLEARANCE_M = np.array([0.40, -0.11, 0.02, -0.045, -0.01, 1.2, -0.07])
"""clearance of the seven capsules [m]: four below the default hazard threshold 0, one in each class of the
style (d <= -m, -m < d <= -m/2, -m/2 < d) with m = 60 mm, and three above it"""
THRESHOLD_M = BranchesConfig().vehicle.hazard_clearance_m
MARGIN_M = BranchesConfig().vehicle.margin_m


def _capsules() -> tuple[Capsules, pa.Table]:
    rng = np.random.default_rng(15)
    C = len(CLEARANCE_M)
    start = rng.uniform([-5, -5, 0.5], [5, 5, 2.5], (C, 3))
    end = start + rng.normal(0, 0.2, (C, 3))
    radius = np.array([0.004, 0.012, 0.02, 0.03, 0.045, 0.008, 0.015])
    caps = Capsules(start, end, radius, np.full(C, 6), np.full(C, 60), np.full(C, 0.7), np.full(C, 0.01))
    stamp = 1_000_000_000 * (10 + np.arange(C))
    return caps, capsule_table(caps, CLEARANCE_M, stamp, CLEARANCE_M < THRESHOLD_M)


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    w = make_world(rows=2, trees_per_row=3, seed=15, box_sigma_px=1.0, position_sigma_m=0.01)
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    caps, table = _capsules()
    cfg = BranchesConfig()
    hazard = CLEARANCE_M < THRESHOLD_M
    rep = BranchesReport.model_validate(_report(cfg, caps, CLEARANCE_M, table.column("stamp_ns").to_numpy(),
                                                hazard, None))
    files = export(y["apples"], y["grid"], y["rows"], y["trees"], w.poses_refined, w.frame_poses, w.tracks, w.georef,
                   y["yield_summary"], branch_capsules=table, branches_report=rep,
                   config=ExportConfig(map_renderer="matplotlib"), workdir=tmp_path_factory.mktemp("out"))
    return files, table, rep, w


def test_the_hazards_layer_holds_the_capsules_below_the_threshold_as_projected_lines(out):
    import pyogrio

    files, table, _, w = out
    info = pyogrio.read_info(files["gpkg"], layer="hazards")
    want = CLEARANCE_M < THRESHOLD_M
    assert info["crs"] == f"EPSG:{w.georef.crs_epsg}" and info["features"] == int(want.sum())
    assert info["geometry_type"] == "LineString"
    assert list(info["fields"]) == [c.name for c in CAPSULES.columns if c.name != "hazard"]
    df = pyogrio.read_dataframe(files["gpkg"], layer="hazards")
    # closest first; each line is its capsule's start and end through the run's ENU -> projected transform
    np.testing.assert_array_equal(df["clearance_m"].to_numpy(), np.sort(CLEARANCE_M[want]))
    frames = RunFrames.from_origin(w.georef.origin, w.georef.crs_epsg)
    ids = df["capsule_id"].to_numpy()
    for e, k in (("start", 0), ("end", -1)):
        enu = np.stack([table.column(f"{e}_{ax}_m").to_numpy()[ids] for ax in "xyz"], 1)
        got = np.array([np.asarray(g.coords)[k] for g in df.geometry])
        np.testing.assert_allclose(got, frames.enu_to_projected(enu), atol=1e-6)  # WKB doubles: exact to nm


def test_the_hazards_style_is_graduated_by_clearance_with_every_hazard_in_a_class(out):
    files = out[0]
    con = sqlite3.connect(files["gpkg"])
    try:
        qml, sld = con.execute("SELECT styleQML, styleSLD FROM layer_styles WHERE f_table_name = 'hazards' "
                               "AND useAsDefault").fetchone()
    finally:
        con.close()
    root = ET.fromstring(qml.split("\n", 1)[1])
    r = root.find("renderer-v2")
    assert r.get("type") == "graduatedSymbol" and r.get("attr") == "clearance_m"
    ranges = [(float(x.get("lower")), float(x.get("upper"))) for x in r.iter("range")]
    d = np.sort(CLEARANCE_M[CLEARANCE_M < THRESHOLD_M])
    # one class per margin band the hazards reach: (min, -m], (-m, -m/2], (-m/2, max]
    assert len(ranges) == 3 and ranges[0][0] == d[0] and ranges[-1][1] == d[-1]
    assert [hi for _, hi in ranges[:-1]] == [-MARGIN_M, -MARGIN_M / 2]
    assert {a.get("field"): a.get("name") for a in root.iter("alias")}["clearance_m"] == "clearance_m [m]"
    ET.fromstring(sld)
    # darker for deeper: the red ramp's first class (deepest) has the least luminance
    lum = [sum(int(v) for v in s.find(".//Option[@name='line_color']").get("value").split(",")[:3])
           for s in r.find("symbols")]
    assert lum == sorted(lum)


def test_clearance_classes_drop_the_margin_edges_outside_the_data():
    c = clearance_classes(np.array([-0.02, -0.01]), 0.06)
    assert c.n == 1 and list(c.edges) == [-0.02, -0.01]
    assert clearance_classes(np.zeros(0), 0.06).n == 1


QGIS_CHECK = r"""
import json, sys
from qgis.core import QgsApplication, QgsVectorLayer
app = QgsApplication([], False); app.initQgis()
lyr = QgsVectorLayer(sys.argv[1] + "|layername=hazards", "hazards", "ogr")
r = lyr.renderer()
print(json.dumps({"valid": lyr.isValid(), "features": lyr.featureCount(), "renderer": r.type(),
                  "attr": r.classAttribute(), "ranges": len(r.ranges()), "crs": lyr.crs().authid()}), flush=True)
del r, lyr
app.exitQgis()
"""


@pytest.mark.clients
def test_qgis_opens_the_hazards_layer_with_its_graduated_style(out, tmp_path):
    py = "/usr/bin/python3"
    has = Path(py).exists() and subprocess.run([py, "-c", "import qgis.core"], capture_output=True,
                                                check=False).returncode == 0
    if not has:
        if os.environ.get("ORCHARD_REQUIRE_CLIENTS") == "1":
            pytest.fail("QGIS Python bindings are required (ORCHARD_REQUIRE_CLIENTS=1) but absent")
        pytest.skip("QGIS Python bindings are not installed")
    files, _, _, w = out
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen", "XDG_RUNTIME_DIR": str(tmp_path)}
    r = subprocess.run([py, "-c", QGIS_CHECK, str(files["gpkg"])], capture_output=True, text=True, timeout=300,
                       env=env, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got == {"valid": True, "features": int((CLEARANCE_M < THRESHOLD_M).sum()), "renderer": "graduatedSymbol",
                   "attr": "clearance_m", "ranges": 3, "crs": f"EPSG:{w.georef.crs_epsg}"}


@pytest.mark.clients
def test_gdal_validate_gpkg_accepts_the_geopackage_with_the_hazards_layer(out):
    py = "/usr/bin/python3"
    has = Path(py).exists() and subprocess.run([py, "-c", "import osgeo_utils.samples.validate_gpkg"],
                                                capture_output=True, check=False).returncode == 0
    if not has:
        if os.environ.get("ORCHARD_REQUIRE_CLIENTS") == "1":
            pytest.fail("GDAL's validate_gpkg is required (ORCHARD_REQUIRE_CLIENTS=1) but absent")
        pytest.skip("GDAL's validate_gpkg (Debian python3-gdal) is not installed")
    r = subprocess.run([py, "-m", "osgeo_utils.samples.validate_gpkg", str(out[0]["gpkg"])], capture_output=True,
                       text=True, timeout=120, check=False)
    assert r.returncode == 0 and r.stdout.strip() == "" and r.stderr.strip() == "", r.stdout + r.stderr


def test_the_capsules_ply_is_a_closed_outward_prism_per_capsule(tmp_path):
    import open3d as o3d

    caps, _ = _capsules()
    path = write_capsules_ply(tmp_path / "capsules.ply", caps.start, caps.end, caps.radius, CLEARANCE_M)
    mesh = o3d.io.read_triangle_mesh(str(path))
    C = len(CLEARANCE_M)
    assert len(mesh.vertices) == 2 * SIDES * C and len(mesh.triangles) == (4 * SIDES - 4) * C
    v = np.asarray(mesh.vertices).reshape(C, 2 * SIDES, 3)
    # every vertex lies at the drawn radius from its capsule's axis
    u = (caps.end - caps.start) / caps.length[:, None]
    q = v - caps.start[:, None]
    orth = np.linalg.norm(q - (q @ u[:, :, None]) * u[:, None], axis=2)
    np.testing.assert_allclose(orth, np.maximum(caps.radius, MIN_DRAWN_RADIUS_M)[:, None].repeat(2 * SIDES, 1),
                               rtol=1e-9)
    # outward faces: the divergence-theorem volume of each prism is + (1/2) n r^2 sin(2 pi / n) L
    verts, faces = prism_mesh(caps.start, caps.end, caps.radius)
    a, b, c = (verts[faces[:, k]] for k in range(3))
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).reshape(C, -1).sum(1) / 6
    r = np.maximum(caps.radius, MIN_DRAWN_RADIUS_M)
    np.testing.assert_allclose(vol, 0.5 * SIDES * r ** 2 * np.sin(2 * np.pi / SIDES) * caps.length, rtol=1e-9)
    colours = np.asarray(mesh.vertex_colors).reshape(C, 2 * SIDES, 3)[:, 0]
    red = colours[:, 0] > 0.8
    assert (red & (colours[:, 1] < 0.2)).tolist() == (CLEARANCE_M < 0).tolist()


def test_the_report_section_lists_the_closest_approaches_in_order(out):
    _, table, rep, _ = out
    drive = np.c_[np.linspace(0, 10, 20), np.zeros(20), np.full(20, 1.5)]
    html = section(rep, table, drive, 10 * 1_000_000_000, dpi=50)
    rows = html.split("<table>", 1)[1].split("</table>", 1)[0].split("<tr>")[2:]
    order = np.argsort(CLEARANCE_M, kind="stable")
    assert len(rows) == len(CLEARANCE_M)  # fewer capsules than the listed ten
    for rank, (row, i) in enumerate(zip(rows, order), 1):
        cells = [c.split(">", 1)[1] for c in row.split("</td>")[:-1]]
        # time on the drive: capsule i's stamp is 10 + i s, the drive starts at 10 s
        assert cells[:5] == [str(rank), str(i), f"{1000 * CLEARANCE_M[i]:.0f}", f"{2000 * table['radius_m'][i].as_py():.0f}",
                             f"{float(i):.1f}"]
    assert "data:image/png;base64," in html and f"{int((CLEARANCE_M < 0).sum())} of them hazards" in html
    assert section(None, None, drive, None, 50) == ""
