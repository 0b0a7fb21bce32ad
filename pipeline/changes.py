"""``orchard changes A B``: two runs of one block compared apple by apple (stages.changes), with its outputs.

Reads each run's finished artifacts (yieldmap apples, georef origin, refined poses, camera), moves date B into
date A's ENU frame through WGS84, runs :func:`stages.changes.apple_changes`, and writes to ``reports/B/``:
``apple_changes.parquet``, ``apple_changes.gpkg`` (one point layer in date A's projected CRS, styled by
status in QGIS) and ``apple_changes.json``. When both runs are twins, the JSON gains a truth section (landmarks
labelled with their true apple by box identity, as the yield stage's identity table; evaluation only).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from pipeline.errors import InputNotFoundError
from pipeline.runs import RunPaths
from schemas.changes import APPLE_CHANGES, STATUSES
from schemas.reports.changes import (
    AlignmentSection,
    ChangesReport,
    CountsSection,
    GrowthSection,
    TruthSection,
)
from schemas.table import read_table

log = logging.getLogger(__name__)

STATUS_COLOURS = (("matched", "matched (same apple on both dates)", (26, 152, 80, 255)),
                  ("gone", "not found on the later date where its drive looked", (215, 48, 39, 255)),
                  ("new", "new on the later date", (44, 123, 182, 255)),
                  ("unseen_on_b", "not seen on the later date", (180, 180, 180, 255)),
                  ("unseen_on_a", "not seen on the first date", (120, 120, 120, 255)))
"""the GeoPackage layer's categories: green, red, blue and greys"""
GPKG_VERSION = "1.3"
"""GeoPackage version written, as the export stage's default (GDAL's own 1.4 is not read by older clients)"""


@dataclass(frozen=True)
class RunArtifacts:
    """The artifacts of one finished run that the comparison reads."""

    name: str
    apples: pa.Table
    observations: pa.Table
    poses: pa.Table
    camera: pa.Table
    origin: tuple[float, float, float]
    crs_epsg: int
    truth: Path | None


def _output(paths: RunPaths, stage: str, name: str) -> Path:
    f = paths.artifacts / stage / "manifest.json"
    try:
        entry = json.loads(f.read_text())["outputs"][name]
    except (OSError, ValueError, KeyError):
        raise InputNotFoundError(f"run {paths.run!r}: no {stage}.{name} ({paths.rel(f)} is missing or incomplete); "
                                 f"run `orchard run {paths.run} --until yieldmap` first") from None
    p = paths.artifacts / stage / entry["file"]
    if not p.exists():
        raise InputNotFoundError(f"run {paths.run!r}: {paths.rel(p)} not found; run `orchard run {paths.run}`")
    return p


def load_run(root: Path, run: str) -> RunArtifacts:
    """One run's apples, observations, refined poses, camera, georef origin and (twins) truth folder."""
    from schemas import landmarks as ls
    from schemas import sensors as ss
    from schemas import yieldmap as ys
    from schemas.reports.base import validate_report
    from schemas.reports.georef import GeorefReport

    paths = RunPaths(root, run)
    if not paths.config.is_file():
        raise InputNotFoundError(f"run {run!r} does not exist (no {paths.rel(paths.config)})")
    geo_file = _output(paths, "georef", "georef")
    geo = validate_report(GeorefReport, json.loads(geo_file.read_text()), str(geo_file))
    truth = None
    if (paths.artifacts / "simulate" / "manifest.json").is_file():
        truth = _output(paths, "simulate", "truth")
    return RunArtifacts(
        run, read_table(str(_output(paths, "yieldmap", "apples")), ys.APPLES),
        read_table(str(_output(paths, "refine", "observations_refined")), ls.OBSERVATIONS),
        read_table(str(_output(paths, "refine", "poses_refined")), ls.POSES_REFINED),
        read_table(str(_output(paths, "ingest", "camera")), ss.CAMERA),
        geo.origin.as_tuple(), geo.crs_epsg, truth)


def date_map(run: RunArtifacts, to_origin: tuple[float, float, float]):
    """A run's apples and drive as a :class:`stages.changes.DateMap` in the ENU frame at ``to_origin``.

    Points move exactly through WGS84 (:func:`stages.common.frames.reframe`); the camera rotations are kept:
    two ENU frames whose origins lie d apart differ by a rotation of about d / 6371 km (1.6e-5 rad at 100 m)."""
    from schemas.types import Intrinsics
    from stages.changes import DateMap
    from stages.common.frames import reframe
    from stages.common.poses import Poses

    col = lambda n: run.apples.column(n).to_numpy(zero_copy_only=False)
    xyz = reframe(np.c_[col("x_m"), col("y_m"), col("z_m")], run.origin, to_origin)
    poses = Poses.from_table(run.poses)
    centre = reframe(poses.centre, run.origin, to_origin) if len(poses.centre) else poses.centre
    nullable = lambda n: run.apples.column(n).fill_null(-1).to_numpy().astype(np.int64)
    return DateMap(col("apple_id").astype(np.int64), xyz, col("radius_mm"), col("radius_sd_mm"), nullable("row_id"),
                   nullable("tree_id"), poses.R_wc, centre, Intrinsics.from_camera_table(run.camera))


@dataclass(frozen=True)
class Comparison:
    """Run B against run A: the ``apple_changes`` table, its report, and run A's projected CRS (the layer's)."""

    table: pa.Table
    report: ChangesReport
    crs_epsg: int


def compare(root: Path, run_a: str, run_b: str, config) -> Comparison:
    """The ``apple_changes`` table and report of run B against run A."""
    from stages.changes import apple_changes
    from stages.common.frames import RunFrames

    A, B = load_run(root, run_a), load_run(root, run_b)
    frames = RunFrames(A.origin, A.crs_epsg)
    ch = apple_changes(date_map(A, A.origin), date_map(B, A.origin), frames, config)
    t = ch.table
    status = np.asarray(t.column("status").to_pylist(), object)
    growth = t.column("growth_mm").to_numpy()[status == "matched"]
    sd = t.column("growth_sd_mm").to_numpy()[status == "matched"]
    dist = t.column("distance_m").to_numpy()[status == "matched"]
    al = ch.alignment
    report = ChangesReport(
        run_a=run_a, run_b=run_b,
        alignment=AlignmentSection(yaw_deg=float(np.degrees(al.yaw_rad)), translation_m=[float(v) for v in
                                   al.translation_m], pairs=al.pairs,
                                   local_offset_median_m=float(np.median(np.linalg.norm(al.local_offset_m, axis=1)))
                                   if len(al.local_offset_m) else 0.0,
                                   matched_distance_median_m=float(np.median(dist)) if len(dist) else None),
        counts=CountsSection(**{s: int((status == s).sum()) for s in STATUSES}),
        growth=GrowthSection(block_median_mm=ch.matches.block_growth_mm,
                             median_mm=float(np.median(growth)) if len(growth) else None,
                             mean_sd_mm=float(np.mean(sd)) if len(sd) else None),
        truth=truth_section(A, B, t) if A.truth is not None and B.truth is not None else None)
    return Comparison(t, report, A.crs_epsg)


def true_apples(run: RunArtifacts) -> tuple[np.ndarray, dict[int, float]]:
    """Each landmark's true apple id (-1: on no apple) by box identity, and each true apple's radius [mm]
    (evaluation only: the twin's truth)."""
    from stages.common.frames import RunFrames
    from stages.common.poses import Poses
    from stages.yieldmap import identity
    from stages.yieldmap.evaluate import read_truth_in_run_frame

    t = read_truth_in_run_frame(run.truth, RunFrames(run.origin, run.crs_epsg), 1)
    boxes = identity.read_visible_boxes(run.truth, t.apple_id)
    poses = Poses.from_table(run.poses)
    cam = dict(zip(poses.frame_id.tolist(), poses.centre))
    ids = run.apples.column("apple_id").to_numpy()
    lab = identity.label_landmarks(boxes, run.observations, ids, cam, t.row, t.lines, 0.1)
    true_id = np.where(lab.apple >= 0, t.apple_id[np.maximum(lab.apple, 0)], -1)
    return true_id.astype(np.int64), dict(zip(t.apple_id.tolist(), t.radius_mm.tolist()))


def truth_section(A: RunArtifacts, B: RunArtifacts, table: pa.Table) -> TruthSection:
    """Re-identification precision and recall and the growth error against the twins' apple ids."""
    true_a, radius_a = true_apples(A)
    true_b, radius_b = true_apples(B)
    by_a = dict(zip(A.apples.column("apple_id").to_numpy().tolist(), true_a.tolist()))
    by_b = dict(zip(B.apples.column("apple_id").to_numpy().tolist(), true_b.tolist()))
    status = np.asarray(table.column("status").to_pylist(), object)
    ida, idb = table.column("apple_id_a").to_numpy(), table.column("apple_id_b").to_numpy()
    m = status == "matched"
    ta = np.array([by_a[int(i)] for i in ida[m]], np.int64)
    tb = np.array([by_b[int(i)] for i in idb[m]], np.int64)
    correct = (ta == tb) & (ta >= 0)
    both = set(true_a[true_a >= 0].tolist()) & set(true_b[true_b >= 0].tolist())
    found = set(ta[correct].tolist())
    err = table.column("growth_mm").to_numpy()[m][correct] - np.array(
        [radius_b[i] - radius_a[i] for i in ta[correct].tolist()])
    true_growth = np.array([radius_b[i] - radius_a[i] for i in ta[correct].tolist()])
    gone = ida[status == "gone"]
    gone_true = np.array([by_a[int(i)] for i in gone], np.int64)
    dropped = (gone_true >= 0) & ~np.isin(gone_true, list(radius_b))
    return TruthSection(
        apples_on_both=len(both), correct_pairs=int(correct.sum()), matched_pairs=int(m.sum()),
        precision=float(correct.mean()) if m.any() else None,
        recall=len(found & both) / len(both) if both else None,
        growth_mae_mm=float(np.mean(np.abs(err))) if len(err) else None,
        growth_bias_mm=float(np.mean(err)) if len(err) else None,
        true_growth_median_mm=float(np.median(true_growth)) if len(true_growth) else None,
        gone_true_share=float(dropped.mean()) if len(gone) else None)


def write_outputs(root: Path, run_b: str, comparison: Comparison) -> list[Path]:
    """``reports/B/apple_changes.{parquet,gpkg,json}``, each written whole to a temporary name, then renamed."""
    import pyarrow.parquet as pq

    from schemas.reports.base import report_json

    out = RunPaths(root, run_b).reports
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "apple_changes.parquet", out / "apple_changes.gpkg", out / "apple_changes.json"]
    tmp = [f.with_name(f".tmp-{f.name}") for f in files]
    for f in tmp:
        f.unlink(missing_ok=True)
    pq.write_table(comparison.table, tmp[0])
    _write_gpkg(tmp[1], comparison.table, comparison.crs_epsg)
    tmp[2].write_text(json.dumps(report_json(comparison.report), indent=2) + "\n")
    for t, f in zip(tmp, files, strict=True):
        t.replace(f)
    return files


def _write_gpkg(path: Path, table: pa.Table, crs_epsg: int) -> None:
    """One point layer ``apple_changes`` (easting/northing) with its default QGIS style by ``status``."""
    import pyogrio
    import shapely

    from stages.export.styles import categorized_qml, categorized_sld, layer_style_rows

    geom = pa.array(shapely.to_wkb(shapely.points(table.column("easting_m").to_numpy(),
                                                   table.column("northing_m").to_numpy())), pa.binary())
    layer = table.append_column(pa.field("geom", pa.binary(), metadata={b"ARROW:extension:name": b"geoarrow.wkb"}),
                                geom)
    pyogrio.write_arrow(layer, path, layer="apple_changes", driver="GPKG", geometry_name="geom",
                        geometry_type="Point", crs=f"EPSG:{crs_epsg}", layer_options={"FID": "fid"},
                        dataset_options={"VERSION": GPKG_VERSION})
    cats = list(STATUS_COLOURS)
    rows = layer_style_rows([("apple_changes", categorized_qml("status", cats, "marker", size_mm=2.0),
                              categorized_sld("apple_changes", "status", cats, "marker", 2.0),
                              "apples by status between the two dates")])
    pyogrio.write_arrow(pa.Table.from_pylist(rows), path, layer="layer_styles", driver="GPKG", append=True)


__all__ = ["APPLE_CHANGES", "Comparison", "compare", "load_run", "write_outputs"]
