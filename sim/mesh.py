"""Triangle-mesh primitives for ray casting: spheres, tapered cylinders, leaf blades, height fields.

Each builder is vectorised over many instances and returns ``(vertices (V, 3)
float32, triangles (T, 3) uint32, owner (T,) int64)`` where ``owner`` is the
index of the instance every triangle belongs to.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray]


@lru_cache(maxsize=4)
def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: ``level`` midpoint subdivisions of an icosahedron (20 * 4**level faces)."""
    g = (1.0 + 5 ** 0.5) / 2.0
    v = [(-1, g, 0), (1, g, 0), (-1, -g, 0), (1, -g, 0), (0, -1, g), (0, 1, g), (0, -1, -g), (0, 1, -g),
         (g, 0, -1), (g, 0, 1), (-g, 0, -1), (-g, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
         (8, 6, 7), (9, 8, 1)]
    verts = [np.asarray(p, float) / np.linalg.norm(p) for p in v]
    faces = f
    for _ in range(level):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.asarray(verts), np.asarray(faces, dtype=np.int64)


def spheres(centres: np.ndarray, radii: np.ndarray, level: int = 2) -> Mesh:
    """Icospheres with their vertices on the spheres (the mesh is inscribed)."""
    uv, uf = icosphere(level)
    n = len(centres)
    V = (centres[:, None, :] + radii[:, None, None] * uv[None]).reshape(-1, 3)
    F = (uf[None] + (np.arange(n) * len(uv))[:, None, None]).reshape(-1, 3)
    owner = np.repeat(np.arange(n), len(uf))
    return V.astype(np.float32), F.astype(np.uint32), owner


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``(N, 3)`` perpendicular to unit ``axis`` and to each other."""
    helper = np.where(np.abs(axis[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(axis, e1)


def frustums(p0: np.ndarray, p1: np.ndarray, r0: np.ndarray, r1: np.ndarray, sides: int = 10) -> Mesh:
    """Closed tapered cylinders from ``p0`` (radius ``r0``) to ``p1`` (radius ``r1``), capped at both ends."""
    n = len(p0)
    axis = p1 - p0
    axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    e1, e2 = _perpendicular_basis(axis)
    th = 2 * np.pi * np.arange(sides) / sides
    ring = np.cos(th)[None, :, None] * e1[:, None] + np.sin(th)[None, :, None] * e2[:, None]  # (n, s, 3)
    a = p0[:, None] + r0[:, None, None] * ring
    b = p1[:, None] + r1[:, None, None] * ring
    V = np.concatenate([a, b, p0[:, None], p1[:, None]], axis=1)  # per instance: 2s + 2 vertices
    k = np.arange(sides)
    k1 = (k + 1) % sides
    s = sides
    side = np.concatenate([np.stack([k, k1, s + k], 1), np.stack([k1, s + k1, s + k], 1)])
    cap0 = np.stack([np.full(s, 2 * s), k1, k], 1)
    cap1 = np.stack([np.full(s, 2 * s + 1), s + k, s + k1], 1)
    local = np.concatenate([side, cap0, cap1])
    per = 2 * s + 2
    F = (local[None] + (np.arange(n) * per)[:, None, None]).reshape(-1, 3)
    owner = np.repeat(np.arange(n), len(local))
    return V.reshape(-1, 3).astype(np.float32), F.astype(np.uint32), owner


def kites(centres: np.ndarray, major: np.ndarray, minor: np.ndarray, half_len: np.ndarray,
          half_wid: np.ndarray) -> Mesh:
    """Flat leaf blades as kites (2 triangles each): tip at ``+half_len`` along unit ``major``, widest
    (``half_wid`` either side along unit ``minor``) a fifth of the way back from the centre, base at
    ``-0.8 half_len``; area ``1.8 * half_len * half_wid``."""
    n = len(centres)
    a = half_len[:, None]
    b = half_wid[:, None]
    V = np.stack([centres + a * major, centres - 0.2 * a * major + b * minor, centres - 0.8 * a * major,
                  centres - 0.2 * a * major - b * minor], 1)
    local = np.array([[0, 1, 3], [1, 2, 3]])
    F = (local[None] + (np.arange(n) * 4)[:, None, None]).reshape(-1, 3)
    owner = np.repeat(np.arange(n), 2)
    return V.reshape(-1, 3).astype(np.float32), F.astype(np.uint32), owner


def height_field(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> Mesh:
    """Triangulated grid over ``x (nx,)`` by ``y (ny,)`` with heights ``z (ny, nx)``, normals up."""
    X, Y = np.meshgrid(x, y)
    V = np.stack([X, Y, z], -1).reshape(-1, 3)
    nx = len(x)
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(len(y) - 1))
    a = (j * nx + i).ravel()
    b, c, d = a + 1, a + nx, a + nx + 1
    F = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return V.astype(np.float32), F.astype(np.uint32), np.zeros(len(F), np.int64)
