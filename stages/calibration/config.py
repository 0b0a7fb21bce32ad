"""Parameters of the extrinsic calibration: what counts as a board, a hole and a usable view."""

from __future__ import annotations

from pydantic import Field

from stages.config import StageConfig


class CalibrationConfig(StageConfig):
    """Thresholds of marker detection, plane and circle fitting and view acceptance (not a DAG stage's section)."""

    min_markers: int = Field(2, ge=1)
    """markers a view's image must show for its PnP pose (one marker's four corners leave the pose weak) [count]"""
    plane_distance_m: float = Field(0.04, gt=0)
    """RANSAC inlier distance of the board plane: about 3 sigma of a spinning LiDAR's range noise [m]"""
    plane_iterations: int = Field(500, ge=10)
    """RANSAC iterations per plane [count]"""
    max_planes: int = Field(6, ge=1)
    """planes peeled off the scan (ground, walls, board...) before giving up on finding the board [count]"""
    segment_gap_m: float = Field(0.3, gt=0)
    """returns of one plane segment are joined across gaps up to this: wider than the LiDAR's line spacing at the
    board, narrower than the board's distance to the wall behind it [m]"""
    board_size_tolerance: float = Field(0.25, gt=0, lt=1)
    """a plane segment is the board when its extents match the board's width and height within this fraction [-]"""
    through_margin_m: float = Field(0.15, gt=0)
    """a return at least this far behind the board plane passed through a hole (or beside the board) [m]"""
    circle_tolerance_m: float = Field(0.025, gt=0)
    """RANSAC inlier band around a hole's circle: the edge samples scatter by half a firing step [m]"""
    circle_iterations: int = Field(400, ge=10)
    """RANSAC draws per hole [count]"""
    min_edge_samples: int = Field(4, ge=3)
    """edge samples a hole needs for its circle [count]"""
    min_holes: int = Field(3, ge=3)
    """holes a view needs in its scan: three identify the board's in-plane pose [count]"""
    max_layout_rms_m: float = Field(0.03, gt=0)
    """a view's fitted hole centres must match the board's hole layout (2D rigid fit) within this RMS [m]"""
    seed: int = Field(0, ge=0)
    """seed of the RANSAC draws (the result is reproducible)"""
