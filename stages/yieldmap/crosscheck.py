"""The LiDAR cross-check: fruit clusters of the semantic map beside the camera landmark count, per row and tree.

Clusters are placed like apples: the nearest row line within ``max_row_distance_m``, then the tree of that row
(:func:`stages.yieldmap.trees.assign_trees`). The two counts are independent views of the same fruit; their
difference is a diagnostic (occlusion, a sparse LiDAR, split or merged clusters), never averaged into the yield.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from stages.yieldmap.polyline import project
from stages.yieldmap.rows import RowSet, TreeSet
from stages.yieldmap.trees import assign_trees


def crosscheck(clusters: pa.Table, rows: RowSet, trees: TreeSet, row_count: np.ndarray, tree_count: np.ndarray,
               max_row_distance_m: float | None, max_tree_distance_m: float | None) -> dict:
    """The ``lidar_crosscheck`` section of the yield summary: totals, and per row and per tree the camera
    landmark count beside the LiDAR cluster count."""
    xy = np.stack([clusters.column(c).to_numpy() for c in ("x_m", "y_m")], 1) if clusters.num_rows else \
        np.zeros((0, 2))
    proj = project(xy, rows.lines) if len(xy) else None
    row = proj.line.copy() if proj is not None else np.zeros(0, np.int64)
    if proj is not None and max_row_distance_m is not None:
        row[proj.distance_m > max_row_distance_m] = -1
    tree = assign_trees(trees, row, xy, max_tree_distance_m) if len(xy) else np.zeros(0, np.int64)
    lidar_row = np.bincount(row[row >= 0], minlength=len(rows.names))
    lidar_tree = np.bincount(tree[tree >= 0], minlength=len(trees.names))
    return {
        "clusters": len(xy), "landmarks": int(row_count.sum()),
        "clusters_outside_rows": int((row < 0).sum()),
        "per_row": [{"row": rows.names[r], "landmarks": int(row_count[r]), "lidar_clusters": int(lidar_row[r])}
                    for r in range(len(rows.names))],
        "per_tree": [{"tree": trees.names[t], "landmarks": int(tree_count[t]), "lidar_clusters": int(lidar_tree[t])}
                     for t in range(len(trees.names))],
    }
