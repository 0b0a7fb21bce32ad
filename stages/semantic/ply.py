"""The class-coloured map as a binary little-endian PLY (x, y, z float64 in ENU, red/green/blue, class)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

BLOCK = 1 << 20
"""vertices written at a time [-]"""
CLASS_RGB = {-1: (160, 160, 160), 0: (150, 110, 70), 1: (120, 60, 20), 2: (40, 170, 40), 3: (230, 20, 30)}
"""display colour per class: unlabelled grey, ground soil, wood bark, leaf green, fruit red"""


def class_colours(labels: np.ndarray) -> np.ndarray:
    """``(N, 3) uint8`` colours of ``labels (N,)``."""
    lut = np.zeros((5, 3), np.uint8)
    for c, rgb in CLASS_RGB.items():
        lut[c + 1] = rgb
    return lut[np.asarray(labels, np.int64) + 1]


def write_ply(path: Path, xyz: np.ndarray, labels: np.ndarray) -> Path:
    """Write ``xyz (N, 3)`` [m, ENU] with class colours to ``path``."""
    n = len(xyz)
    dt = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                   ("class", "i1")])
    header = ("ply\nformat binary_little_endian 1.0\ncomment orchard-yield semantic map, local ENU [m]; class 0 "
              "ground 1 wood 2 leaf 3 fruit -1 unlabelled\n"
              f"element vertex {n}\nproperty double x\nproperty double y\nproperty double z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty char class\nend_header\n")
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        for a in range(0, n, BLOCK):  # a block of records at a time: no copy of the whole map
            rec = np.empty(min(BLOCK, n - a), dt)
            for k, axis in enumerate("xyz"):
                rec[axis] = xyz[a:a + len(rec), k]
            rgb = class_colours(labels[a:a + len(rec)])
            rec["red"], rec["green"], rec["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
            rec["class"] = labels[a:a + len(rec)]
            fh.write(rec.data)
    return Path(path)
