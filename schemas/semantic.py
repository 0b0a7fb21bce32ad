"""Schemas of the semantic stage: the labelled LiDAR map, fruit clusters, canopy metrics, occupancy cells."""

from __future__ import annotations

from enum import IntEnum

import pyarrow as pa

from schemas.table import Column, TableSchema, enu_xyz


class MapClass(IntEnum):
    """Class of a map point (and of a mask pixel, where GROUND reads as background: sky, far, unknown)."""

    GROUND = 0
    WOOD = 1
    LEAF = 2
    FRUIT = 3


UNLABELLED = -1
"""class of a non-ground map point that no camera evidence or refinement labelled"""

FUSED = (MapClass.WOOD, MapClass.LEAF, MapClass.FRUIT)
"""the classes the camera evidence is fused for (ground comes from the Cloth Simulation Filter)"""

ABLATION_STEPS = ("projection", "depth_check", "box_3d", "grid", "smoothing")
"""the fusion's steps in the order the ablation adds them; ``class_<step>`` columns hold each stage's labels"""

SEMANTIC_POINTS = TableSchema(
    "semantic_points",
    "The labelled LiDAR map: one row per voxel of the map (ENU), its class after every step of the fusion, its"
    " fused log-odds per class and its number of camera observations.",
    (
        *enu_xyz("voxel mean"),
        Column("class_id", pa.int8(), "MapClass: 0 ground, 1 wood, 2 leaf, 3 fruit; -1 unlabelled (final labels)"),
        Column("logodds_wood", pa.float32(), "summed log-odds of wood (Eq. 11)"),
        Column("logodds_leaf", pa.float32(), "summed log-odds of leaf (Eq. 11)"),
        Column("logodds_fruit", pa.float32(), "summed log-odds of fruit (Eq. 11)"),
        Column("n_observations", pa.int32(), "frames in which the point projected into the image and was visible"),
        Column("n_raw", pa.int32(), "raw LiDAR returns averaged into this voxel"),
        Column("scan_id", pa.int32(), "scan of one raw return of the voxel (its representative)"),
        Column("point_index", pa.int32(), "index of that return within its scan message"),
        *(Column(f"class_{s}", pa.int8(), f"class with the ablation's steps up to '{s}' (-1 unlabelled; all -1 when"
                 " semantic.ablation is off)") for s in ABLATION_STEPS[:-1]),
    ),
)

FRUIT_CLUSTERS = TableSchema(
    "fruit_clusters",
    "Fruit clusters: DBSCAN on the map's fruit points, kept when their radius lies in the configured range.",
    (
        Column("cluster_id", pa.int64(), "cluster number, 0-based"),
        *enu_xyz("cluster centroid"),
        Column("extent_x_m", pa.float64(), "extent along east", unit="m", frame="enu"),
        Column("extent_y_m", pa.float64(), "extent along north", unit="m", frame="enu"),
        Column("extent_z_m", pa.float64(), "extent along up", unit="m", frame="enu"),
        Column("radius_m", pa.float64(), "half the largest extent", unit="m"),
        Column("n_points", pa.int32(), "map points in the cluster"),
        Column("tree_id", pa.int64(), "nearest LiDAR tree (canopy.tree_id); -1 when the map has no trunks"),
        Column("row_id", pa.int32(), "LiDAR row of that tree (canopy.row_id); -1 when none"),
    ),
)

CANOPY = TableSchema(
    "canopy",
    "Per-tree canopy metrics from the labelled map (non-ground points within the tree's share of the row).",
    (
        Column("tree_id", pa.int64(), "tree found in the LiDAR map (a trunk), 0-based"),
        Column("row_id", pa.int32(), "LiDAR row of the tree, 0-based across the rows' order"),
        *enu_xyz("tree base (trunk position at ground level)"),
        Column("height_m", pa.float64(), "top of the canopy above the local ground (99th percentile)", unit="m"),
        Column("width_m", pa.float64(), "canopy width across the row (2nd to 98th percentile)", unit="m"),
        Column("length_m", pa.float64(), "canopy extent along the row (2nd to 98th percentile)", unit="m"),
        Column("volume_m3", pa.float64(), "occupied voxel volume of wood, leaf and fruit points", unit="m^3"),
        Column("leaf_points", pa.int64(), "leaf map points of the tree"),
        Column("leaf_density_per_m3", pa.float64(), "leaf points per cubic metre of canopy volume", unit="1/m^3"),
        Column("fruit_clusters", pa.int32(), "LiDAR fruit clusters assigned to the tree"),
    ),
)

OCCUPANCY = TableSchema(
    "occupancy",
    "The 2D occupancy grid: one row per occupied cell (ENU), obstacles between the configured heights above the"
    " local ground.",
    (
        Column("ix", pa.int32(), "column index from the grid origin (east)"),
        Column("iy", pa.int32(), "row index from the grid origin (north)"),
        Column("x_m", pa.float64(), "cell centre east", unit="m", frame="enu"),
        Column("y_m", pa.float64(), "cell centre north", unit="m", frame="enu"),
        Column("cell_m", pa.float64(), "cell side", unit="m"),
        Column("n_points", pa.int32(), "obstacle points in the cell"),
        Column("max_height_m", pa.float64(), "highest obstacle point above the local ground", unit="m"),
    ),
)
