"""The yield summary's LiDAR cross-check: fruit clusters placed on rows and trees like apples, counted beside the
camera landmarks."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from stages.yieldmap.crosscheck import crosscheck
from stages.yieldmap.rows import RowSet, TreeSet


def test_clusters_are_counted_per_row_and_tree_beside_the_landmarks():
    # two north-south rows at x = 0 and x = 3.5, trees every metre at y = 0, 1, 2
    rows = RowSet(np.array([1, 2]), ["1", "2"], [np.array([[0.0, -1.0], [0.0, 3.0]]), np.array([[3.5, -1.0],
                                                                                                 [3.5, 3.0]])], "test")
    xy = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 2.0], [3.5, 0.0], [3.5, 1.0], [3.5, 2.0]])
    trees = TreeSet(np.arange(6), np.array([0, 0, 0, 1, 1, 1]), [f"t{i}" for i in range(6)], xy, "test")
    # three clusters by tree 0, one by tree 4, one 10 m from any row (outside with a 1.5 m row limit)
    c = np.array([[0.1, 0.1], [-0.2, -0.1], [0.3, 0.2], [3.4, 1.1], [10.0, 1.0]])
    clusters = pa.table({"x_m": c[:, 0], "y_m": c[:, 1]})
    out = crosscheck(clusters, rows, trees, np.array([5, 2]), np.array([2, 2, 1, 0, 2, 0]), 1.5, None)
    assert out["clusters"] == 5 and out["landmarks"] == 7 and out["clusters_outside_rows"] == 1
    assert [r["lidar_clusters"] for r in out["per_row"]] == [3, 1]
    assert [t["lidar_clusters"] for t in out["per_tree"]] == [3, 0, 0, 0, 1, 0]
    assert [t["landmarks"] for t in out["per_tree"]] == [2, 2, 1, 0, 2, 0]
