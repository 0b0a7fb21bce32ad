"""The declaration of every stage of the pipeline: the DAG as data."""

from __future__ import annotations

from pathlib import Path

from pipeline.config import RunConfig
from pipeline.dag import Dag, Input, Output, StageSpec
from pipeline.errors import InputNotFoundError
from pipeline.runs import RunPaths
from schemas import georef as gs
from schemas import sensors as ss
from stages.georef import georef
from stages.ingest import ingest


def _synthetic(cfg: RunConfig) -> bool:
    return cfg.ingest.source.kind == "synthetic"


def _recorded(cfg: RunConfig) -> bool:
    return not _synthetic(cfg)


def _resolve(paths: RunPaths, p: str) -> Path:
    """A raw-input path: absolute, ``${PROJECT}/...`` (the project root), or relative to data/raw/<RUN>/."""
    q = Path(p.replace("${PROJECT}", str(paths.root))).expanduser()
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
    return {"sources": files}


STAGES = [
    StageSpec(
        name="ingest", func=ingest, config="ingest",
        external=ingest_sources,
        outputs=(
            Output("frames", "table", ss.FRAMES), Output("frame_index", "table", ss.FRAME_INDEX),
            Output("camera", "table", ss.CAMERA), Output("gnss", "table", ss.GNSS),
            Output("poses_fused", "table", ss.POSES), Output("raw_vio", "table", ss.POSES),
            Output("imu", "table", ss.IMU), Output("lidar", "table", ss.LIDAR),
            Output("ingest_report", "json"),
        ),
    ),
    StageSpec(
        name="georef", func=georef, config="georef",
        inputs=(Input("ingest.gnss", "gnss"), Input("ingest.poses_fused", "poses_fused"),
                Input("ingest.frame_index", "frame_index")),
        outputs=(Output("gnss_enu", "table", gs.GNSS_ENU), Output("poses_enu", "table", gs.POSES_ENU),
                 Output("frame_poses", "table", gs.FRAME_POSES), Output("georef", "json")),
    ),
]

DAG = Dag(STAGES)
