"""The ``semantic_report.json`` report: the LiDAR map, ground removal, the fusion's coverage, clusters, trees."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.reports.base import Report, Section


class MapSection(Section):
    """The LiDAR map build."""

    scans: int = Field(description="scans with a pose at their stamp")
    scans_without_pose: int
    raw_points: int = Field(description="returns within the map's range")
    voxels: int = Field(description="map points after the voxel grid")
    outliers_removed: int
    voxel_m: float


class GroundSection(Section):
    """Ground removal by the Cloth Simulation Filter, beside the single-plane baseline."""

    csf_ground_points: int
    csf_share: float = Field(description="share of map points CSF calls ground")
    plane_ground_points: int
    plane_share: float
    agreement_iou: float = Field(description="IoU of the CSF and plane ground sets")
    csf_plane_residual_m: float = Field(description="RMS distance of CSF ground points to their best plane [m]")


class FusionSection(Section):
    """Camera evidence fused into the non-ground map points."""

    extrinsic_source: Literal["tf_static", "config", "file"]
    T_camera_lidar: list[list[float]]
    segmenter: str
    frames: int = Field(description="frames fused (with a refined pose and a decodable image)")
    tasks: int
    points: int = Field(description="non-ground map points")
    observed_points: int = Field(description="points seen (visible) in at least one frame")
    labelled_by_camera: int = Field(description="points with any camera evidence")
    class_counts: dict[str, int] = Field(description="final labels of the map: ground, wood, leaf, fruit, unlabelled")


class SemanticReport(Report):
    """``semantic_report.json``."""

    skipped: str | None = Field(default=None, description="why no map was built (a run without LiDAR scans); "
                                "null when it was")
    map: MapSection | None
    ground: GroundSection | None
    fusion: FusionSection | None
    fruit_clusters: int
    trees: int
    rows: int
    occupied_cells: int
    occupancy_cell_m: float
