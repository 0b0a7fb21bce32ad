"""Stage report: one self-contained HTML page (figures embedded as PNG data URIs) with the run's yield."""

from __future__ import annotations

import html
import logging
from importlib import resources
from pathlib import Path
from string import Template

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from schemas.reports.branches import BranchesReport
from schemas.reports.refine import RefineReport
from schemas.reports.yield_summary import YieldSummary
from schemas.types import Intrinsics
from stages.report import branches_section, figures, page, semantic_section
from stages.report import yield_tables as yt
from stages.report.config import ReportConfig
from stages.report.residuals import reprojection

log = logging.getLogger(__name__)


def _xyz(t: pa.Table, sort: str | None = None) -> np.ndarray:
    if t.num_rows == 0:
        return np.zeros((0, 3))
    if sort:
        t = t.sort_by(sort)
    return np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], axis=1)


def _first_stamp(poses: pa.Table) -> int | None:
    return int(pc.min(poses.column("stamp_ns")).as_py()) if poses.num_rows else None


def _map_section(map_png: Path | None) -> str:
    if map_png is None:
        return ""
    uri, renderer = figures.map_sheet(map_png)
    return ('<section><h2>Map</h2><figure><img alt="yield map sheet" style="max-width:100%" src="' + uri + '">'
            '<figcaption class="note">The printable map (yield_map.pdf / .png): grid cells, rows and trees by mass, '
            'grey where there is no fruit. Drawn by: ' + html.escape(renderer) + '.</figcaption></figure></section>')


def report(yield_summary: YieldSummary, apples: pa.Table, grid: pa.Table, rows: pa.Table, poses_refined: pa.Table,
           frame_poses: pa.Table, observations: pa.Table, observations_refined: pa.Table, landmarks_init: pa.Table,
           landmarks_refined: pa.Table,
           camera: pa.Table, refine_report: RefineReport | None = None, trees: pa.Table | None = None,
           size_grades: pa.Table | None = None, map_png: Path | None = None,
           semantic_points: pa.Table | None = None, truth: Path | None = None,
           branches_report: BranchesReport | None = None, branch_capsules: pa.Table | None = None, *,
           provenance: dict,
           config: ReportConfig, workdir: Path) -> dict[str, Path]:
    """Write ``report.html`` into ``workdir``.

    Inputs: the yield stage's ``yield_summary``, ``apples``, ``grid``, ``rows``, ``trees``, ``size_grades``;
    ``frame_poses`` (fused) with ``landmarks_init`` (accepted DLT points) for the
    residuals before refinement, ``poses_refined`` with ``landmarks_refined`` for
    after; ``observations`` (triangulation's image measurements) and ``observations_refined``
    (the same, merged landmarks relabelled by refine's association), ``camera`` (intrinsics); the
    optional ``refine_report``; ``map_png``, the export stage's printable map sheet (embedded with the name
    of what drew it: QGIS's print layout or the matplotlib fallback); ``provenance`` from the engine (run,
    version, config, every stage's manifest summary); the optional ``branches_report`` and ``branch_capsules``
    (the branch obstacles' section: :mod:`stages.report.branches_section`).
    """
    intr = Intrinsics.from_camera_table(camera)
    accepted = landmarks_init.filter(pc.equal(landmarks_init.column("status"), "accepted"))
    before = reprojection(observations, accepted, frame_poses, intr)
    after = reprojection(observations_refined, landmarks_refined, poses_refined, intr)
    s = yield_summary
    run = provenance.get("run", "")
    dpi = config.dpi
    harvest_given = s.harvest is not None
    values = {
        "title": html.escape(f"{config.title}: {run}" if run else config.title),
        "subtitle": f"orchard {provenance.get('orchard_version', '')} &middot; EPSG:{s.crs_epsg} &middot; origin "
                    f"{s.origin.latitude_deg:.6f}, {s.origin.longitude_deg:.6f}",
        "cards": page.cards(s),
        "table3": page.table3(s),
        "method": s.mass_kg.method,
        "rows_table": page.rows_section(rows, config.worst_rows),
        "harvest": page.harvest_section(s),
        "evaluation": page.evaluation_section(s, yt.evaluation_section(s), refine_report),
        "grades": yt.grades_section(s, size_grades) if size_grades is not None else "",
        "trees_table": (yt.trees_section(trees, config.worst_rows) if trees is not None else "") + yt.zones_section(s),
        "fig_trajectory": figures.trajectory(_xyz(frame_poses, "frame_id"), _xyz(poses_refined, "frame_id"),
                                             _xyz(apples), dpi, config.max_points),
        "fig_reprojection": figures.reprojection_histograms(before.px, after.px, config.histogram_max_px, dpi),
        "fig_grid": figures.mass_grid(grid, dpi),
        "fig_rows": figures.mass_per_row(rows, dpi),
        "fig_radius": figures.radius_histogram(apples.column("radius_mm").to_numpy(), dpi),
        "harvest_caption": " and the harvest (diamonds)" if harvest_given else "",
        "semantic": semantic_section.section(semantic_points, s, truth, dpi, config.max_points),
        "branches": branches_section.section(branches_report, branch_capsules, _xyz(poses_refined, "stamp_ns"),
                                             _first_stamp(poses_refined), dpi),
        "diagnostics": page.diagnostics_section(s, before.stats(), after.stats(), refine_report),
        "map_section": _map_section(map_png),
        "provenance": page.provenance_section(provenance),
    }
    template = Template(resources.files("stages.report").joinpath("templates/report.html").read_text("utf-8"))
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    out = workdir / "report.html"
    out.write_text(template.substitute(values), encoding="utf-8")
    log.info("report: wrote %s (%.0f kB); reprojection median %.2f -> %.2f px", out.name, out.stat().st_size / 1e3,
             before.stats().get("median_px", float("nan")), after.stats().get("median_px", float("nan")))
    return {"report": out}


__all__ = ["ReportConfig", "report"]
