"""Ground truth of the synthetic orchard twin: table schemas and the layout of the truth folder.

The simulator (``sim``) writes a ROS bag and, beside it, a truth folder. Every
table in that folder has a schema here, so a stage or a benchmark can load the
truth through ``schemas`` alone::

    from schemas.ground_truth import read_truth, read_scene
    apples = read_truth(folder, "apples")       # validated pa.Table
    scene = read_scene(folder)                  # dict, see SCENE_DOC

Frames and conventions: positions are local ENU metres at the scene's geodetic
origin (``scene.json`` ``origin``); poses are sensor-to-world ``T_w_sensor`` with
quaternions ``(qx, qy, qz, qw)``; the camera frame is optical (x right, y down,
z forward). Pixel coordinates are continuous with the centre of pixel
``(col, row)`` at ``(col, row)`` (OpenCV convention, the same as projecting
with ``K``); a box ``x1..x2`` spans the outer edges of its extreme pixels. The
MOTChallenge files use these same 0-based coordinates (not MOT's 1-based ones)
so they compare directly with the pipeline's boxes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import pyarrow as pa

from schemas.errors import InputNotFoundError, SchemaError
from schemas.sensors import STAMP, _QUAT
from schemas.table import Column, TableSchema, enu_xyz, read_table


class SceneClass(IntEnum):
    """Semantic class of a scene surface (LiDAR labels, renderer)."""

    GROUND = 0
    TRUNK = 1
    BRANCH = 2
    LEAF = 3
    FRUIT = 4


APPLE_ID = Column("apple_id", pa.int64(), "apple identity, 0-based; MOTChallenge id = apple_id + 1")
ROW_ID = Column("row_id", pa.int32(), "row number, 1-based across the block (odd: near-empty rows, even: fruit rows)")
TREE_ID = Column("tree_id", pa.int64(), "tree identity, 0-based across the block")
FRAME_ID = Column("frame_id", pa.int64(), "0-based index of the image in stamp order (frames.frame_id)")

APPLES = TableSchema(
    "gt_apples",
    "Every apple of the block (visible or not) with its size, mass and how often it was seen.",
    (
        APPLE_ID, ROW_ID, TREE_ID,
        Column("cluster_id", pa.int64(), "fruit cluster (apples hanging from one spur) the apple belongs to"),
        *enu_xyz("apple centre"),
        Column("radius_mm", pa.float64(), "sphere radius (millimetres, like the map's apples)", unit="mm"),
        Column("mass_kg", pa.float64(), "mass = density * 4/3 pi r^3", unit="kg"),
        Column("density_kg_m3", pa.float64(), "flesh density of this apple", unit="kg/m^3"),
        Column("depth_in_canopy_m", pa.float64(),
               "signed distance of the centre from its row's centre plane, + towards higher row numbers", unit="m"),
        Column("n_frames_visible", pa.int32(), "frames in which the apple is labelled (its box is in the MOT truth)"),
        Column("n_frames_any_pixel", pa.int32(), "frames in which at least one pixel of the apple is rendered"),
        Column("max_visibility", pa.float32(), "largest visible fraction over all frames (0 when never in view)"),
        Column("visible_ever", pa.bool_(), "labelled in at least one frame (n_frames_visible > 0)"),
    ),
)

TREES = TableSchema(
    "gt_trees",
    "Every tree: trunk base position, fruit load and whether it bears fruit.",
    (
        TREE_ID, ROW_ID,
        Column("index_in_row", pa.int32(), "0-based position along the row, in the row's direction"),
        *enu_xyz("trunk base (on the ground)"),
        Column("height_m", pa.float64(), "top of the leader above the trunk base", unit="m"),
        Column("load_factor", pa.float64(), "expected apples of this tree relative to the row's mean load"),
        Column("fruitless", pa.bool_(), "the tree bears no fruit (a gap in the row)"),
        Column("n_apples", pa.int32(), "apples on this tree"),
        Column("mass_kg", pa.float64(), "total apple mass on this tree", unit="kg"),
    ),
)

ROWS = TableSchema(
    "gt_rows",
    "Every row of the block with its centre line, canopy envelope and totals.",
    (
        ROW_ID,
        Column("cultivar", pa.string(), "cultivar of the row (Fuji fruit rows, harvested Gala pollinator rows)"),
        Column("fruit_row", pa.bool_(), "the row carries the crop (is scanned on both sides)"),
        *enu_xyz("centre line start (first tree base)", "start_"),
        *enu_xyz("centre line end (last tree base)", "end_"),
        Column("azimuth_deg", pa.float64(), "bearing of the row direction, clockwise from north", unit="deg"),
        Column("thickness_m", pa.float64(), "canopy thickness across the row at mid height", unit="m"),
        Column("canopy_bottom_m", pa.float64(), "lowest canopy height above ground", unit="m"),
        Column("canopy_top_m", pa.float64(), "canopy top above ground", unit="m"),
        Column("leaf_density_factor", pa.float64(), "leaves per tree relative to the preset's nominal count"),
        Column("n_trees", pa.int32(), "trees in the row"),
        Column("n_apples", pa.int32(), "apples in the row"),
        Column("mass_kg", pa.float64(), "total apple mass of the row", unit="kg"),
    ),
)

BRANCHES = TableSchema(
    "gt_branches",
    "Woody structure as tapered cylinders (trunk/leader segments, scaffolds, fruiting laterals).",
    (
        Column("branch_id", pa.int64(), "cylinder identity, 0-based; the LiDAR object id of trunk/branch points"),
        TREE_ID,
        Column("kind", pa.string(), "'trunk' (leader segment), 'scaffold' or 'lateral'"),
        *enu_xyz("axis start", "start_"),
        *enu_xyz("axis end", "end_"),
        Column("radius_start_m", pa.float64(), "radius at the start", unit="m"),
        Column("radius_end_m", pa.float64(), "radius at the end", unit="m"),
    ),
)

_ENU_POSE = (*enu_xyz("sensor origin"), *_QUAT)

CAMERA_POSES = TableSchema(
    "gt_camera_poses",
    "True camera-to-ENU pose (optical frame) of every image, at the image's exposure stamp.",
    (FRAME_ID, STAMP, *_ENU_POSE),
)

HIDDEN_LISTING_RANGE_M = 4.0
"""apples in view with no visible pixel are listed in the boxes table only within this camera distance [m]"""

_BOX_DOC = "box of the visible pixels"
BOXES = TableSchema(
    "gt_boxes",
    "Apples whose projected sphere overlaps an image, per frame (every apple with a rendered pixel, and hidden"
    f" ones within {HIDDEN_LISTING_RANGE_M:g} m of the camera): visible-part box, full (amodal) box, projected"
    " centre and z-buffer visibility; 'labelled' rows are the MOTChallenge truth.",
    (
        FRAME_ID, APPLE_ID,
        Column("x1_px", pa.float32(), f"{_BOX_DOC}: left edge (null when no pixel is visible)", unit="px",
               frame="image", nullable=True),
        Column("y1_px", pa.float32(), f"{_BOX_DOC}: top edge", unit="px", frame="image", nullable=True),
        Column("x2_px", pa.float32(), f"{_BOX_DOC}: right edge", unit="px", frame="image", nullable=True),
        Column("y2_px", pa.float32(), f"{_BOX_DOC}: bottom edge", unit="px", frame="image", nullable=True),
        Column("full_x1_px", pa.float32(), "box of the whole projected sphere (ignoring occlusion, unclipped): left",
               unit="px", frame="image"),
        Column("full_y1_px", pa.float32(), "whole projected sphere box: top", unit="px", frame="image"),
        Column("full_x2_px", pa.float32(), "whole projected sphere box: right", unit="px", frame="image"),
        Column("full_y2_px", pa.float32(), "whole projected sphere box: bottom", unit="px", frame="image"),
        Column("u_px", pa.float32(), "projection of the true centre, x", unit="px", frame="image"),
        Column("v_px", pa.float32(), "projection of the true centre, y", unit="px", frame="image"),
        Column("depth_m", pa.float32(), "centre depth along the optical axis", unit="m", frame="camera"),
        Column("visible_px", pa.int32(), "rendered pixels of this apple (z-buffer winner)", unit="px"),
        Column("total_px", pa.int32(), "pixels the unoccluded sphere covers, counted also outside the image",
               unit="px"),
        Column("visibility", pa.float32(), "visible_px / total_px (occlusion and image-border truncation)"),
        Column("labelled", pa.bool_(), "meets the annotation rule (scene.json truth.rule): in the MOT truth"),
    ),
)

LIDAR_SCANS = TableSchema(
    "gt_lidar_scans",
    "True LiDAR-to-ENU pose of every scan at its stamp (points are motion-compensated to that stamp).",
    (Column("scan_id", pa.int32(), "scan index in stamp order (lidar.scan_id)"), STAMP, *_ENU_POSE,
     Column("n_points", pa.int32(), "points in the scan's PointCloud2")),
)

LIDAR_LABELS = TableSchema(
    "gt_lidar_labels",
    "Class and object of every LiDAR point, in message order.",
    (
        Column("scan_id", pa.int32(), "scan index in stamp order"),
        Column("point_index", pa.int32(), "index of the point within its PointCloud2 message"),
        Column("class_id", pa.int8(), "SceneClass: 0 ground, 1 trunk, 2 branch, 3 leaf, 4 fruit"),
        Column("object_id", pa.int64(), "apple_id (fruit), branch_id (trunk/branch), tree_id (leaf), -1 (ground)"),
    ),
)

GNSS_TRUTH = TableSchema(
    "gt_gnss",
    "Every GNSS fix written to the bag with the true antenna position and the simulated error episode.",
    (
        STAMP,
        *enu_xyz("true antenna position", "true_"),
        Column("error_e_m", pa.float64(), "fix minus truth, east", unit="m", frame="enu"),
        Column("error_n_m", pa.float64(), "fix minus truth, north", unit="m", frame="enu"),
        Column("error_u_m", pa.float64(), "fix minus truth, up", unit="m", frame="enu"),
        Column("status", pa.int8(), "NavSatStatus.status written (2 RTK, lower when degraded)"),
        Column("episode", pa.string(), "'rtk' or 'degraded' (multipath bias under canopy)"),
    ),
)


@dataclass(frozen=True)
class TruthFile:
    """One file of the truth folder."""

    filename: str
    """path relative to the truth folder"""
    doc: str
    schema: TableSchema | None = None
    """Arrow schema for Parquet files (None for JSON / text files)"""


TRUTH_FILES: dict[str, TruthFile] = {
    "scene": TruthFile("scene.json", "geodetic origin, intrinsics, extrinsics, lever arm, every simulation "
                                     "parameter, seed and preset (see SCENE_DOC)"),
    "summary": TruthFile("summary.json", "derived statistics: message counts; fused_pose_error and vio_pose_error "
                                         "(dt [m], dR [deg] against the true poses); reprojection of the true "
                                         "centres through the fused poses and of DLT points triangulated through "
                                         "them [px]; visibility (share never labelled, labelled-frame counts)"),
    "apples": TruthFile("apples.parquet", APPLES.doc, APPLES),
    "trees": TruthFile("trees.parquet", TREES.doc, TREES),
    "rows": TruthFile("rows.parquet", ROWS.doc, ROWS),
    "branches": TruthFile("branches.parquet", BRANCHES.doc, BRANCHES),
    "camera_poses": TruthFile("camera_poses.parquet", CAMERA_POSES.doc, CAMERA_POSES),
    "boxes": TruthFile("boxes.parquet", BOXES.doc, BOXES),
    "lidar_scans": TruthFile("lidar_scans.parquet", LIDAR_SCANS.doc, LIDAR_SCANS),
    "lidar_labels": TruthFile("lidar_labels.parquet", LIDAR_LABELS.doc, LIDAR_LABELS),
    "gnss": TruthFile("gnss.parquet", GNSS_TRUTH.doc, GNSS_TRUTH),
    "harvest": TruthFile("harvest.csv", "per-row harvest as a farmer reports it: columns row, cultivar, trees, "
                                        "apples, kg"),
    "mot_gt": TruthFile("mot/gt/gt.txt", "MOTChallenge truth: frame (frame_id + 1), id (apple_id + 1), bb_left, "
                                         "bb_top, bb_width, bb_height, conf=1, class=1, visibility"),
    "mot_seqinfo": TruthFile("mot/seqinfo.ini", "MOTChallenge sequence info: name, imDir, frameRate, seqLength, "
                                                "imWidth, imHeight, imExt"),
}
"""Every file of a truth folder, by name."""

HARVEST_COLUMNS = ("row", "cultivar", "trees", "apples", "kg")
"""Header of ``harvest.csv`` (row number as in ``rows.row_id``; kg to 0.1 kg)."""

SCENE_DOC = """Keys of scene.json:
- preset, seed, bag_format, bag (file name of the bag inside the output folder)
- origin: {latitude_deg, longitude_deg, altitude_m} geodetic origin of the ENU frame (WGS84, ellipsoidal height)
- start_stamp_ns, end_stamp_ns: first and last sample stamps
- camera: {frame_id, width_px, height_px, fx_px, fy_px, cx_px, cy_px, fps, exposure_s, frames}
- topics: role -> topic name written to the bag; frame_ids: header frame_id of each sensor / world frame
- extrinsics: 4x4 row-major matrices T_vehicle_camera, T_vehicle_lidar, T_vehicle_imu, T_camera_lidar, T_camera_imu
  (T_a_b maps points of frame b into frame a; vehicle: x forward, y left, z up, on the ground)
- lever_arm_m: GNSS antenna position in the camera optical frame (antenna = C + R_wc @ lever_arm)
- vio_odom_to_enu: 4x4 T_enu_odom of the raw VIO topic's odom frame
- sun: {azimuth_deg, elevation_deg} at the start, clockwise from north
- truth: {rule, min_visibility, min_visible_px, min_box_side_px} the annotation rule of the MOT truth
- params: every simulation parameter (SimParams.model_dump()), the noise models included
"""


def truth_path(folder: str | Path, name: str) -> Path:
    """Path of truth file ``name`` (a key of :data:`TRUTH_FILES`) inside ``folder``."""
    try:
        return Path(folder) / TRUTH_FILES[name].filename
    except KeyError:
        raise SchemaError(f"unknown truth file {name!r}; known: {', '.join(TRUTH_FILES)}") from None


def read_truth(folder: str | Path, name: str) -> pa.Table:
    """Read and validate a Parquet truth table (``apples``, ``boxes``...) from a truth folder."""
    entry = TRUTH_FILES.get(name)
    if entry is None or entry.schema is None:
        tables = [k for k, v in TRUTH_FILES.items() if v.schema is not None]
        raise SchemaError(f"{name!r} is not a truth table; tables: {', '.join(tables)}")
    path = truth_path(folder, name)
    if not path.is_file():
        raise InputNotFoundError(f"truth table {name!r} not found: {path}")
    return read_table(str(path), entry.schema)


def read_scene(folder: str | Path) -> dict:
    """The scene description ``scene.json`` of a truth folder (keys in :data:`SCENE_DOC`)."""
    path = truth_path(folder, "scene")
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputNotFoundError(f"truth scene file not found: {path}") from None
    except (OSError, ValueError) as exc:
        raise SchemaError(f"{path}: unreadable scene JSON: {exc}") from None
