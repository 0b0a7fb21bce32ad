"""The declaration of every stage of the pipeline: the DAG as data."""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.config import RunConfig
from pipeline.dag import Dag, Input, Output, StageSpec
from pipeline.errors import ConfigError, InputNotFoundError
from pipeline.runs import RunPaths, expand_project
from schemas import branches as br
from schemas import georef as gs
from schemas import landmarks as ls
from schemas import perception as ps
from schemas import placerec as prs
from schemas import semantic as sem
from schemas import sensors as ss
from schemas import yieldmap as ys
from stages.ingest.paths import check_bag_path, check_folder_path, check_regular_file


def _synthetic(cfg: RunConfig) -> bool:
    return cfg.ingest.source.kind == "synthetic"


def _has_camera(cfg: RunConfig) -> bool:
    """Camera stages run when the recording has images (a bag without an image topic stops at georef)."""
    src = cfg.ingest.source
    return src.kind != "bag" or bool(src.topics.image)


def _resolve(paths: RunPaths, p: str) -> Path:
    """A raw-input path: absolute, ``${PROJECT}/...`` (the project root), or relative to data/raw/<RUN>/."""
    q = Path(expand_project(p, paths.root)).expanduser()
    return q.resolve() if q.is_absolute() else paths.raw / q


def ingest_sources(cfg: RunConfig, paths: RunPaths) -> dict[str, list[Path]]:
    """The raw files a recorded run reads; raises a message saying where to put them when absent."""
    src = cfg.ingest.source
    if src.kind == "synthetic":
        return {}
    files = [_resolve(paths, p) for p in src.paths] if src.kind == "bag" else [_resolve(paths, src.root)]
    missing = [f for f in files if not f.exists()]
    if missing:
        what = "bag" if src.kind == "bag" else "folder"
        raise InputNotFoundError(
            f"run {paths.run!r}: {what} not found: {', '.join(paths.rel(m) for m in missing)}. Put the recording "
            f"there (or change ingest.source in {paths.rel(paths.config)}); `make yield-map` without RUN runs the "
            "built-in demo on the synthetic twin")
    check = check_bag_path if src.kind == "bag" else check_folder_path
    return {"sources": [check(f) for f in files]}


def _optional_file(paths: RunPaths, value: str | None, key: str) -> list[Path]:
    if not value:
        return []
    f = _resolve(paths, value)
    if not f.exists():
        raise InputNotFoundError(f"run {paths.run!r}: {key} {paths.rel(f)} not found (set in {paths.rel(paths.config)})")
    return [check_regular_file(f, key)]


def detect_model(cfg: RunConfig, paths: RunPaths) -> dict[str, list[Path]]:
    """The ONNX model of the onnx backend (the project's trained model when ``detect.onnx.model_path`` is unset),
    fingerprinted like a raw input."""
    d = cfg.detect
    if d.backend != "onnx":
        return {}
    return {"model": _optional_file(paths, str(d.onnx.model_file), "detect.onnx.model_path")}


def semantic_sources(cfg: RunConfig, paths: RunPaths) -> dict[str, list[Path]]:
    """The optional extrinsic file of the semantic stage, fingerprinted like a raw input."""
    return {"extrinsic_file": _optional_file(paths, cfg.semantic.extrinsic_file, "semantic.extrinsic_file")}


def yield_sources(cfg: RunConfig, paths: RunPaths) -> dict[str, list[Path]]:
    """Optional user files of the yield stage: a row/tree layout and a harvest CSV."""
    y = cfg.yieldmap
    return {"layout": _optional_file(paths, y.rows.layout, "yieldmap.rows.layout"),
            "harvest": _optional_file(paths, y.harvest.path, "yieldmap.harvest.path")}


def placerec_inputs(cfg: RunConfig, paths: RunPaths) -> dict[str, list[Path]]:
    """A learned descriptor's weights file, and the reference run's descriptors table and FAISS index when
    ``placerec.reference_run`` is set (both fingerprinted like raw inputs)."""
    p = cfg.placerec
    out: dict[str, list[Path]] = {}
    if p.descriptor != "scan_context":
        from stages.placerec.learned import weights_path

        w = weights_path(p)
        w = w if w.is_absolute() else _resolve(paths, str(w))
        if not w.is_file():
            raise InputNotFoundError(f"run {paths.run!r}: placerec.descriptor {p.descriptor!r} needs weights; "
                                     f"{paths.rel(w)} not found (placerec.weights in {paths.rel(paths.config)}; "
                                     "`orchard train-placerec` writes them)")
        out["weights"] = [w]
    ref = p.reference_run
    if not ref:
        return out
    where = f"placerec.reference_run in {paths.rel(paths.config)}"
    if ref == paths.run:
        raise ConfigError(f"run {paths.run!r}: {where} names the run itself; name an earlier run of the block")
    return {**out, "reference": placerec_files(paths, ref, where)}


def placerec_files(paths: RunPaths, ref: str, where: str) -> list[Path]:
    """Run ``ref``'s placerec descriptors table and FAISS index (one-line errors when it has none)."""
    rp = RunPaths(paths.root, ref)
    if not rp.config.is_file():
        raise InputNotFoundError(f"run {paths.run!r}: reference run {ref!r} does not exist (no {paths.rel(rp.config)}; "
                                 f"{where})")
    stage = rp.artifacts / "placerec"
    try:
        outputs = json.loads((stage / "manifest.json").read_text())["outputs"]
        files = [stage / outputs["descriptors"]["file"], stage / outputs["index"]["file"]]
    except (OSError, ValueError, KeyError):
        raise InputNotFoundError(f"run {paths.run!r}: reference run {ref!r} has no place-recognition index "
                                 f"({paths.rel(stage)} is missing or incomplete); run `orchard run {ref}` first "
                                 f"({where})") from None
    missing = [f for f in files if not f.is_file()]
    if missing:
        raise InputNotFoundError(f"run {paths.run!r}: reference run {ref!r} has no place-recognition index "
                                 f"({paths.rel(missing[0])} not found); run `orchard run {ref}` ({where})")
    return files


STAGES = [
    StageSpec(
        name="simulate", func="stages.simulate:simulate", workdir=True, enabled=_synthetic,
        outputs=(Output("bag", "file"), Output("truth", "file")),
    ),
    StageSpec(
        name="ingest", func="stages.ingest:ingest",
        inputs=(Input("simulate.bag", "sources", when=_synthetic),),
        external=ingest_sources,
        outputs=(
            Output("frames", "table", ss.FRAMES), Output("frame_index", "table", ss.FRAME_INDEX),
            Output("camera", "table", ss.CAMERA), Output("gnss", "table", ss.GNSS),
            Output("poses_fused", "table", ss.POSES), Output("raw_vio", "table", ss.POSES),
            Output("imu", "table", ss.IMU), Output("lidar", "table", ss.LIDAR),
            Output("transforms", "table", ss.TRANSFORMS), Output("sensor_frames", "table", ss.SENSOR_FRAMES),
            Output("ingest_report", "json", "schemas.reports.ingest:IngestReport"),
        ),
    ),
    StageSpec(
        name="georef", func="stages.georef:georef",
        inputs=(Input("ingest.gnss", "gnss"), Input("ingest.poses_fused", "poses_fused"),
                Input("ingest.frame_index", "frame_index")),
        outputs=(Output("gnss_enu", "table", gs.GNSS_ENU), Output("poses_enu", "table", gs.POSES_ENU),
                 Output("frame_poses", "table", gs.FRAME_POSES), Output("georef", "json", "schemas.reports.georef:GeorefReport")),
    ),
    StageSpec(
        name="placerec", func="stages.placerec:placerec", workdir=True, external=placerec_inputs,
        inputs=(Input("ingest.lidar", "lidar", lazy=True), Input("georef.poses_enu", "poses_enu")),
        outputs=(Output("descriptors", "table", prs.DESCRIPTORS), Output("index", "file"),
                 Output("candidates", "table", prs.CANDIDATES),
                 Output("placerec_report", "json", "schemas.reports.placerec:PlacerecReport")),
    ),
    StageSpec(
        name="detect", enabled=_has_camera, func="stages.detect:detect", parallel=True, external=detect_model,
        inputs=(Input("ingest.frames", "frames", lazy=True), Input("ingest.camera", "camera")),
        outputs=(Output("detections", "table", ps.DETECTIONS), Output("detect_report", "json", "schemas.reports.detect:DetectReport")),
    ),
    StageSpec(
        name="track", enabled=_has_camera, func="stages.track:track", parallel=True,
        inputs=(Input("ingest.frames", "frames", lazy=True), Input("detect.detections", "detections"),
                Input("georef.frame_poses", "frame_poses"), Input("ingest.camera", "camera")),
        outputs=(Output("tracks", "table", ps.TRACKS), Output("track_report", "json", "schemas.reports.track:TrackReport")),
    ),
    StageSpec(
        name="triangulate", enabled=_has_camera, func="stages.triangulate:triangulate", parallel=True,
        inputs=(Input("track.tracks", "tracks"), Input("georef.frame_poses", "frame_poses"),
                Input("ingest.camera", "camera")),
        outputs=(Output("landmarks_init", "table", ls.LANDMARKS_INIT),
                 Output("observations_init", "table", ls.OBSERVATIONS), Output("triangulate_report", "json", "schemas.reports.triangulate:TriangulateReport")),
    ),
    StageSpec(
        name="refine", enabled=_has_camera, func="stages.refine:refine",
        inputs=(Input("georef.frame_poses", "frame_poses"), Input("ingest.camera", "camera"),
                Input("triangulate.landmarks_init", "landmarks_init"),
                Input("triangulate.observations_init", "observations"), Input("georef.georef", "georef"),
                Input("simulate.truth", "truth", optional=True), Input("ingest.imu", "imu"),
                Input("ingest.lidar", "lidar", lazy=True), Input("ingest.transforms", "transforms"),
                Input("ingest.sensor_frames", "sensor_frames"), Input("track.tracks", "tracks")),
        outputs=(Output("poses_refined", "table", ls.POSES_REFINED),
                 Output("landmarks_refined", "table", ls.LANDMARKS_REFINED),
                 Output("observations_refined", "table", ls.OBSERVATIONS), Output("refine_report", "json", "schemas.reports.refine:RefineReport")),
    ),
    StageSpec(
        name="semantic", enabled=_has_camera, func="stages.semantic:semantic", parallel=True, workdir=True,
        external=semantic_sources,
        inputs=(Input("ingest.lidar", "lidar", lazy=True), Input("refine.poses_refined", "poses_refined"),
                Input("detect.detections", "detections"), Input("ingest.frames", "frames", lazy=True),
                Input("ingest.camera", "camera"), Input("ingest.transforms", "transforms"),
                Input("ingest.sensor_frames", "sensor_frames")),
        outputs=(Output("semantic_points", "table", sem.SEMANTIC_POINTS),
                 Output("fruit_clusters", "table", sem.FRUIT_CLUSTERS), Output("canopy", "table", sem.CANOPY),
                 Output("occupancy", "table", sem.OCCUPANCY),
                 Output("semantic_report", "json", "schemas.reports.semantic:SemanticReport"),
                 Output("semantic_map_ply", "file", publish=True)),
    ),
    StageSpec(
        name="branches", enabled=_has_camera, func="stages.branches:branches", workdir=True,
        inputs=(Input("semantic.semantic_points", "semantic_points", lazy=True),
                Input("refine.poses_refined", "poses_refined")),
        outputs=(Output("branch_capsules", "table", br.CAPSULES),
                 Output("branches_report", "json", "schemas.reports.branches:BranchesReport"),
                 Output("capsules_ply", "file", publish=True)),
    ),
    StageSpec(
        name="yieldmap", enabled=_has_camera, func="stages.yieldmap:yield_map", external=yield_sources,
        inputs=(Input("refine.landmarks_refined", "landmarks_refined"),
                Input("refine.observations_refined", "observations"), Input("refine.poses_refined", "poses_refined"),
                Input("ingest.camera", "camera"), Input("georef.georef", "georef"),
                Input("simulate.truth", "truth", optional=True),
                Input("semantic.fruit_clusters", "fruit_clusters", optional=True),
                Input("track.tracks", "tracks", optional=True)),
        outputs=(Output("apples", "table", ys.APPLES), Output("grid", "table", ys.GRID),
                 Output("rows", "table", ys.ROWS), Output("trees", "table", ys.TREES),
                 Output("size_grades", "table", ys.SIZE_GRADES),
                 Output("yield_summary", "json", "schemas.reports.yield_summary:YieldSummary")),
    ),
    StageSpec(
        name="export", enabled=_has_camera, func="stages.export:export", workdir=True, extras=("run_name",),
        inputs=(Input("yieldmap.apples", "apples"), Input("yieldmap.grid", "grid"), Input("yieldmap.rows", "rows"),
                Input("yieldmap.trees", "trees"), Input("refine.poses_refined", "poses_refined"),
                Input("georef.frame_poses", "frame_poses"), Input("track.tracks", "tracks"),
                Input("georef.georef", "georef"), Input("yieldmap.yield_summary", "yield_summary"),
                Input("ingest.camera", "camera"), Input("yieldmap.size_grades", "size_grades"),
                Input("semantic.fruit_clusters", "fruit_clusters"), Input("semantic.canopy", "canopy"),
                Input("semantic.occupancy", "occupancy"),
                Input("branches.branch_capsules", "branch_capsules", optional=True),
                Input("branches.branches_report", "branches_report", optional=True)),
        outputs=tuple(Output(n, "file", publish=True) for n in (
            "gpkg", "kml", "kmz", "geotiff", "ply", "summary_csv", "mot", "seqinfo", "tum_fused", "tum_refined",
            "trees_csv", "map_pdf", "map_png", "occupancy_geotiff")),
    ),
    StageSpec(
        name="report", enabled=_has_camera, func="stages.report:report", workdir=True, extras=("provenance",),
        inputs=(Input("yieldmap.yield_summary", "yield_summary"), Input("yieldmap.apples", "apples"),
                Input("yieldmap.grid", "grid"), Input("yieldmap.rows", "rows"),
                Input("refine.poses_refined", "poses_refined"), Input("georef.frame_poses", "frame_poses"),
                Input("triangulate.observations_init", "observations"),
                Input("refine.observations_refined", "observations_refined"),
                Input("triangulate.landmarks_init", "landmarks_init"),
                Input("refine.landmarks_refined", "landmarks_refined"), Input("ingest.camera", "camera"),
                Input("refine.refine_report", "refine_report"), Input("yieldmap.trees", "trees"),
                Input("yieldmap.size_grades", "size_grades"),
                Input("export.map_png", "map_png"),
                Input("semantic.semantic_points", "semantic_points", optional=True),
                Input("simulate.truth", "truth", optional=True),
                Input("branches.branches_report", "branches_report", optional=True),
                Input("branches.branch_capsules", "branch_capsules", optional=True)),
        outputs=(Output("report", "file", publish=True),),
    ),
]

DAG = Dag(STAGES)
