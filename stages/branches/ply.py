"""The capsules PLY ``capsules.ply``: every capsule as a closed prism mesh in ENU metres, coloured by clearance.

A capsule of axis ``start -> end`` and radius ``r`` becomes a prism of :data:`SIDES` sides around the axis
(radius ``r``, or :data:`MIN_DRAWN_RADIUS_M` where ``r`` is smaller, so that a thin twig is still drawn) with
flat caps; PLY meshes open in MeshLab, CloudCompare and Open3D. Vertex properties: ``x y z`` (double, m, ENU),
``red green blue`` (uchar, by clearance: :func:`clearance_rgb`) and ``capsule_id`` (int, the row of
``branch_capsules``); faces are triangles (``vertex_indices``).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

SIDES = 8
"""sides of the prism drawn around each capsule axis [-]"""
MIN_DRAWN_RADIUS_M = 0.005
"""thinner capsules are drawn with this radius [m] (the table keeps the measured one)"""
COLOUR_BANDS_M = (0.0, 0.15, 0.5)
"""clearance colour bands [m]: red below the first (a hazard at the default threshold), orange below the
second (the paper's near band), yellow below the third, green beyond"""
BAND_RGB = np.array([[215, 25, 28], [253, 141, 60], [254, 224, 139], [26, 152, 80]], np.uint8)

_VERTEX = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                    ("capsule_id", "<i4")])
_FACE = np.dtype([("n", "u1"), ("a", "<i4"), ("b", "<i4"), ("c", "<i4")])


def clearance_rgb(clearance_m: np.ndarray) -> np.ndarray:
    """``(C, 3)`` colours of the clearance bands :data:`COLOUR_BANDS_M`."""
    return BAND_RGB[np.searchsorted(np.asarray(COLOUR_BANDS_M), np.asarray(clearance_m, np.float64), side="right")]


def _frames(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``(C, 3)`` orthogonal to each unit axis and to each other."""
    helper = np.where(np.abs(axis[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(axis, u)


def prism_mesh(start: np.ndarray, end: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(C * 2 * SIDES, 3)`` (per capsule: the start ring, then the end ring) and triangles
    ``(C * (4 * SIDES - 4), 3)``: two per side, ``SIDES - 2`` per cap, outward-facing."""
    start, end = np.asarray(start, np.float64).reshape(-1, 3), np.asarray(end, np.float64).reshape(-1, 3)
    C = len(start)
    axis = end - start
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    axis = np.where(length > 0, axis / np.where(length > 0, length, 1.0), [[0.0, 0.0, 1.0]])
    u, v = _frames(axis)
    ang = 2 * np.pi * np.arange(SIDES) / SIDES
    r = np.maximum(np.asarray(radius, np.float64), MIN_DRAWN_RADIUS_M)[:, None, None]
    ring = r * (np.cos(ang)[None, :, None] * u[:, None] + np.sin(ang)[None, :, None] * v[:, None])
    verts = np.concatenate([start[:, None] + ring, end[:, None] + ring], axis=1).reshape(-1, 3)
    k = np.arange(SIDES)
    k1 = (k + 1) % SIDES
    side = np.concatenate([np.c_[k, k1, SIDES + k1], np.c_[k, SIDES + k1, SIDES + k]])
    fan = np.arange(1, SIDES - 1)
    caps = np.concatenate([np.c_[np.zeros_like(fan), fan + 1, fan],  # start cap faces -axis
                           SIDES + np.c_[np.zeros_like(fan), fan, fan + 1]])  # end cap faces +axis
    one = np.concatenate([side, caps])
    faces = (one[None] + (2 * SIDES * np.arange(C))[:, None, None]).reshape(-1, 3)
    return verts, faces


def write_capsules_ply(path: Path, start: np.ndarray, end: np.ndarray, radius: np.ndarray,
                       clearance_m: np.ndarray) -> Path:
    """Write the capsules as a binary little-endian PLY mesh; capsule ``i`` is vertex block ``i``."""
    verts, faces = prism_mesh(start, end, radius)
    C = len(np.asarray(radius))
    v = np.empty(len(verts), _VERTEX)
    v["x"], v["y"], v["z"] = verts[:, 0], verts[:, 1], verts[:, 2]
    rgb = np.repeat(clearance_rgb(clearance_m), 2 * SIDES, axis=0) if C else np.zeros((0, 3), np.uint8)
    v["red"], v["green"], v["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    v["capsule_id"] = np.repeat(np.arange(C), 2 * SIDES)
    f = np.empty(len(faces), _FACE)
    f["n"], f["a"], f["b"], f["c"] = 3, faces[:, 0], faces[:, 1], faces[:, 2]
    bands = ", ".join(f"{b:g}" for b in COLOUR_BANDS_M)
    header = ["ply", "format binary_little_endian 1.0",
              "comment orchard branch capsules: x y z in the run's local ENU metres (east, north, up)",
              (f"comment each capsule a {SIDES}-sided prism of its radius (at least {MIN_DRAWN_RADIUS_M} m drawn); "
               f"colour by clearance: red / orange / yellow / green split at {bands} m"),
              "comment capsule_id = branch_capsules.capsule_id",
              f"element vertex {len(v)}", "property double x", "property double y", "property double z",
              "property uchar red", "property uchar green", "property uchar blue", "property int capsule_id",
              f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    path = Path(path)
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(v.tobytes())
        fh.write(f.tobytes())
    log.info("branches: wrote %s (%d capsules, %d triangles)", path.name, C, len(f))
    return path
