"""Stage export: the yield tables -> GeoPackage, KML, GeoTIFF, PLY, summary CSV and MOT deliverables."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas.reports.branches import BranchesReport
from schemas.reports.georef import GeorefReport
from schemas.reports.yield_summary import YieldSummary
from stages.common.frames import RunFrames
from stages.export.base import ExportBundle
from stages.export.config import ExportConfig

log = logging.getLogger(__name__)

DEFAULT_MARGIN_M = 0.06
"""the hazards style's margin when no branches report says it [m] (paper 000: 60 mm)"""


def _centres(poses: pa.Table) -> np.ndarray:
    if poses.num_rows == 0:
        return np.zeros((0, 3))
    p = poses.sort_by("frame_id")
    return np.stack([p.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], axis=1)


def export(apples: pa.Table, grid: pa.Table, rows: pa.Table, trees: pa.Table, poses_refined: pa.Table,
           frame_poses: pa.Table, tracks: pa.Table, georef: GeorefReport, yield_summary: YieldSummary,
           camera: pa.Table | None = None, size_grades: pa.Table | None = None,
           fruit_clusters: pa.Table | None = None, canopy: pa.Table | None = None, occupancy: pa.Table | None = None,
           branch_capsules: pa.Table | None = None, branches_report: BranchesReport | None = None,
           *, config: ExportConfig, workdir: Path, run_name: str = "") -> dict[str, Path]:
    """Write every deliverable into ``workdir``.

    Inputs: the yield stage's ``apples``, ``grid``, ``rows``, ``trees`` and
    ``yield_summary``; ``poses_refined`` and ``frame_poses`` (the refined and
    the fused trajectory, ENU); ``tracks`` (for the MOT file); ``georef``
    (origin and projected CRS); ``camera`` (image size for ``seqinfo.ini``); the optional ``size_grades``
    (written into the GeoPackage as the attribute table ``size_grades``); the optional ``branch_capsules``
    and ``branches_report`` (the branches stage's: the capsules below its hazard threshold become the GeoPackage
    layer ``hazards``, :mod:`stages.export.hazards_layer`). Returns output name -> file:
    ``gpkg`` yield_map.gpkg, ``kml`` yield_map.kml, ``geotiff`` mass.tif,
    ``ply`` landmarks.ply, ``summary_csv`` summary.csv, ``mot`` tracks_mot.txt, ``trees_csv``
    trees.csv, ``seqinfo``
    seqinfo.ini, ``kmz`` yield_map.kmz, ``tum_fused``/``tum_refined`` trajectory_*.tum, and the map sheet
    ``map_pdf`` yield_map.pdf and ``map_png`` yield_map.png, drawn from the finished GeoPackage
    (:mod:`stages.export.map_layout`; ``run_name`` goes into its title).
    """
    from stages.export.map_layout import render_map
    from stages.export.registry import EXPORTERS

    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    bundle = ExportBundle(apples, grid, rows, trees, _centres(frame_poses), _centres(poses_refined), tracks,
                          yield_summary, RunFrames.from_origin(georef.origin, georef.crs_epsg), config,
                          frame_poses, poses_refined, camera, run_name, size_grades)
    files = {name: exporter.write(bundle, workdir / exporter.filename) for name, exporter in EXPORTERS.items()}
    files.update(render_map(bundle, files["gpkg"], workdir, run_name))
    if occupancy is not None:  # the semantic map's layers (stages/export/semantic_layers.py)
        from stages.export.semantic_layers import append_layers, write_occupancy_tif

        append_layers(files["gpkg"], bundle.frames, fruit_clusters, canopy, occupancy, config.gpkg_version)
        files["occupancy_geotiff"] = write_occupancy_tif(workdir / "occupancy.tif", bundle.frames, occupancy)
    if branch_capsules is not None:
        from stages.export.hazards_layer import append_hazards

        margin = branches_report.margin_m if branches_report is not None else DEFAULT_MARGIN_M
        append_hazards(files["gpkg"], bundle.frames, branch_capsules, margin)
    return files


__all__ = ["ExportConfig", "export"]
