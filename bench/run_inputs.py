"""The refine stage's LiDAR inputs from a finished run's ingest artifacts, for the benches that refine again."""

from __future__ import annotations

from pathlib import Path


def refine_lidar_inputs(art: Path) -> dict:
    """``lidar`` (lazy), ``transforms`` and ``sensor_frames`` of the run folder ``art``: the keyword arguments
    with which ``stages.refine.refine`` levels the camera-IMU rotation by the LiDAR's ground, as a run does."""
    import pyarrow.parquet as pq

    from schemas.sensors import LIDAR
    from schemas.table import TableRef

    ingest = Path(art) / "ingest"
    return {"lidar": TableRef(str(ingest / "lidar.parquet"), LIDAR),
            "transforms": pq.read_table(ingest / "transforms.parquet"),
            "sensor_frames": pq.read_table(ingest / "sensor_frames.parquet")}
