"""The printable map ``yield_map.pdf`` / ``yield_map.png``: QGIS's print layout when QGIS is installed, else matplotlib.

With QGIS (the system's ``python3-qgis``, found by running ``/usr/bin/python3 -c "import qgis.core"``),
:mod:`stages.export.qgis_script` runs in its own process: it stores a QGIS project with the layer order,
the styles of ``layer_styles`` and an A4 print layout (title, legend, scale bar, north arrow, run date,
totals) in the GeoPackage's ``qgis_projects`` table, and exports that layout. Without QGIS, the same
sheet is drawn by :mod:`stages.export.map_figure` and the GeoPackage holds no project. Either way the
PNG carries a text chunk ``Renderer`` naming what drew it, which the report quotes.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import tempfile
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from schemas.errors import StageError
from stages.export.base import ExportBundle
from stages.export.gpkg import CROP_LOAD, ZONES

log = logging.getLogger(__name__)

SYSTEM_PYTHON = "/usr/bin/python3"
PROJECT_NAME = "yield_map"
LAYOUT_NAME = "Yield map"
RENDERER_KEY = "Renderer"
"""PNG text key naming what drew the map (QGIS print layout or the matplotlib fallback)"""
PDF_NAME, PNG_NAME = "yield_map.pdf", "yield_map.png"
QGIS_TIMEOUT_S = 300
"""a headless QGIS start and A4 export take ~10 s; longer means it hangs"""


@dataclass(frozen=True)
class MapLayer:
    """A layer of the map: GeoPackage ``table``, legend ``title``, drawn on the layout or only listed."""

    table: str
    title: str
    visible: bool


def map_layers(b: ExportBundle) -> list[MapLayer]:
    """The project's layers, top first: trees and rows (labelled), trajectory, grid; the rest listed, unticked."""
    out = [MapLayer("trees", "Trees: mass [kg]", True), MapLayer("rows", "Rows: mass [kg]", True)]
    if "fruit_per_tcsa_cm2" in b.trees.column_names:
        out.append(MapLayer(CROP_LOAD, "Crop load [fruit/cm² TCSA]", False))
    out.append(MapLayer("apples", "Apples: mass [g]", False))
    out.append(MapLayer("trajectory_refined", "Camera path (refined)", True))
    out.append(MapLayer("trajectory_fused", "Camera path (GNSS-VIO)", False))
    if "zone" in b.grid.column_names:
        out.append(MapLayer(ZONES, "Yield zones", False))
    out.append(MapLayer("grid", f"Grid {b.summary.grid.size_m:g} m: mass [kg per cell]", True))
    return out


def totals_text(b: ExportBundle) -> str:
    """The totals box of the sheet: apples, mass with interval, rows, trees, the fruitless trees."""
    s = b.summary
    m = s.mass_kg
    lo, hi = m.interval
    trees_mass = b.trees.column("mass_kg").to_numpy()
    lines = [f"Apples: {s.count}", f"Mass: {m.nominal:.1f} kg",
             f"{100 * m.level:.0f}% interval: {lo:.1f} - {hi:.1f} kg" if lo is not None and hi is not None else "",
             f"Rows: {s.rows.count} ({s.rows.source})",
             f"Trees: {s.trees.count}, {int((trees_mass <= 0).sum())} without fruit",
             f"Grid: {s.grid.size_m:g} m cells, EPSG:{s.crs_epsg}"]
    return "\n".join(x for x in lines if x)


def sheet_texts(b: ExportBundle, run: str) -> dict[str, str]:
    """Title, subtitle (run and date, UTC) and totals of the sheet."""
    date = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return {"title": "Orchard yield map" + (f": {run}" if run else ""),
            "subtitle": f"Run date {date} · apples detected and sized from one traversal · orchard pipeline",
            "totals": totals_text(b)}


def qgis_available() -> bool:
    """Whether the system Python imports QGIS's bindings (``python3-qgis``)."""
    if os.environ.get("ORCHARD_NO_QGIS") == "1" or not Path(SYSTEM_PYTHON).exists():
        return False
    try:
        r = subprocess.run([SYSTEM_PYTHON, "-c", "import qgis.core"], check=False, capture_output=True, timeout=60,
                           env=_qgis_env(Path(tempfile.gettempdir())))
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def _qgis_env(tmp: Path) -> dict[str, str]:
    return {**os.environ, "QT_QPA_PLATFORM": "offscreen", "XDG_RUNTIME_DIR": str(tmp), "HOME": str(tmp)}


def render_qgis(b: ExportBundle, gpkg: Path, workdir: Path, run: str, dpi: int) -> dict:
    """Store the project in ``gpkg`` and export its layout with QGIS; the script's result (version, layers)."""
    script = Path(__file__).with_name("qgis_script.py")
    with tempfile.TemporaryDirectory(prefix="orchard-qgis-") as tmp:
        tmp = Path(tmp)
        spec = {"gpkg": str(gpkg), "epsg": b.frames.crs_epsg, "project_name": PROJECT_NAME,
                "layout_name": LAYOUT_NAME, "layers": [vars(x) for x in map_layers(b)], "dpi": dpi,
                "pdf": str(workdir / PDF_NAME), "png": str(workdir / PNG_NAME), "result": str(tmp / "result.json"),
                **sheet_texts(b, run)}
        (tmp / "spec.json").write_text(json.dumps(spec))
        try:
            r = subprocess.run([SYSTEM_PYTHON, str(script), str(tmp / "spec.json")], check=False, capture_output=True,
                               text=True, timeout=QGIS_TIMEOUT_S, env=_qgis_env(tmp))
        except subprocess.TimeoutExpired:
            raise StageError(f"export {gpkg}: QGIS did not render the layout within {QGIS_TIMEOUT_S} s") from None
        if r.returncode != 0 or not (tmp / "result.json").exists():
            tail = (r.stderr or "").strip().splitlines()[-1:] or ["no output"]
            raise StageError(f"export {gpkg}: QGIS layout render failed (exit {r.returncode}): {tail[0][:200]}")
        result = json.loads((tmp / "result.json").read_text())
    if result["errors"] or not result.get("project_written") or not all(result.get("layout", {}).get(k)
                                                                         for k in ("pdf", "png")):
        raise StageError(f"export {gpkg}: QGIS wrote no complete map: {result}")
    return result


def tag_png(path: Path, renderer: str) -> None:
    """Add the ``Renderer`` text chunk to the PNG (rewritten losslessly through Pillow)."""
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    with Image.open(path) as im:
        im.load()
        info = PngInfo()
        for k, v in (im.text or {}).items():
            if k != RENDERER_KEY:
                info.add_text(k, v)
        info.add_text(RENDERER_KEY, renderer)
        tmp = path.with_name(f".{path.name}.tmp")
        im.save(tmp, "PNG", pnginfo=info)
    os.replace(tmp, path)


def png_renderer(path: Path) -> str:
    """The ``Renderer`` text chunk of a map PNG ('' when absent)."""
    from PIL import Image

    with Image.open(path) as im:
        return (im.text or {}).get(RENDERER_KEY, "")


def render_map(b: ExportBundle, gpkg: Path, workdir: Path, run: str = "") -> dict[str, Path]:
    """Write ``yield_map.pdf`` and ``yield_map.png`` into ``workdir`` (QGIS when available, else matplotlib)."""
    cfg = b.config
    workdir = Path(workdir)
    pdf, png = workdir / PDF_NAME, workdir / PNG_NAME
    renderer = ""
    if cfg.map_renderer != "matplotlib" and qgis_available():
        try:
            res = render_qgis(b, gpkg, workdir, run, cfg.map_dpi)
            renderer = (f"QGIS {res['qgis_version']} print layout '{LAYOUT_NAME}' (project '{PROJECT_NAME}' in "
                        f"{gpkg.name})")
        except StageError as exc:
            if cfg.map_renderer == "qgis":
                raise
            # auto: the map still comes out, and the sheet and the report say why QGIS did not draw it
            log.warning("%s; drawing the matplotlib sheet instead", exc)
            renderer = f"matplotlib fallback (QGIS failed: {str(exc)[:160]}; no project stored in the GeoPackage)"
    elif cfg.map_renderer == "qgis":
        raise StageError("export: export.map_renderer is 'qgis' but QGIS's Python bindings are not importable by "
                         f"{SYSTEM_PYTHON} (install Debian python3-qgis)")
    if not renderer.startswith("QGIS"):
        from stages.export.map_figure import draw_sheet

        draw_sheet(b, sheet_texts(b, run), pdf, png, cfg.map_dpi)
        renderer = renderer or ("matplotlib fallback (QGIS not installed or export.map_renderer 'matplotlib'; no "
                                "project stored in the GeoPackage)")
    tag_png(png, renderer)
    log.info("export: map drawn by %s", renderer)
    return {"map_pdf": pdf, "map_png": png}
