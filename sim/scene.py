"""The ray-casting scene: the orchard's triangles in one Embree BVH (open3d RaycastingScene, CPU).

The camera's per-pixel z-buffer and the LiDAR both cast rays here. A hit is
reported as its class (:class:`schemas.ground_truth.SceneClass`) and the index
of the object within that class (apple, branch, leaf, or 0 for the ground).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from schemas.ground_truth import SceneClass
from sim.mesh import frustums, kites, spheres
from sim.orchard import Orchard
from sim.tree import TRUNK

log = logging.getLogger(__name__)

MISS = -1
"""class of a ray that hits nothing (sky)"""


@dataclass(frozen=True)
class Hits:
    """First intersection of each ray: distance (in units of the ray direction), class and object index."""

    t: np.ndarray
    """``(N,)`` float32, inf on a miss"""
    cls: np.ndarray
    """``(N,)`` int8 SceneClass value, MISS on a miss"""
    obj: np.ndarray
    """``(N,)`` int64 object index within its class (apple/branch/leaf index; 0 ground), -1 on a miss"""


class Scene:
    """Ground, wood, leaves and apples as four meshes of one RaycastingScene."""

    def __init__(self, orchard: Orchard, ground_margin_m: float = 45.0, sphere_level: int = 2,
                 branch_sides: int = 10, nthreads: int = 0):
        import open3d as o3d

        self._o3d = o3d
        self.nthreads = nthreads
        """ray-casting threads (0: all cores)"""
        self.rc = o3d.t.geometry.RaycastingScene()
        self._cls: list[np.ndarray] = []
        self._owner: list[np.ndarray] = []
        o = orchard
        self.n_triangles = 0
        self._add(*o.terrain.mesh(o.bounds(ground_margin_m)), cls=np.array([SceneClass.GROUND], np.int8))
        b = o.branches
        V, F, own = frustums(b.p0, b.p1, b.r0, b.r1, sides=branch_sides)
        wood_cls = np.where(b.kind == TRUNK, SceneClass.TRUNK, SceneClass.BRANCH).astype(np.int8)
        self._add(V, F, own, cls=wood_cls)
        lv = o.leaves
        if len(lv.tree):
            V, F, own = kites(lv.centre, lv.major, lv.minor, lv.half_len, lv.half_wid)
            self._add(V, F, own, cls=np.array([SceneClass.LEAF], np.int8))
        if o.apples.n:
            V, F, own = spheres(o.apples.centre, o.apples.radius, level=sphere_level)
            self._add(V, F, own, cls=np.array([SceneClass.FRUIT], np.int8))
        log.info("scene: %d triangles", self.n_triangles)

    def _add(self, V: np.ndarray, F: np.ndarray, owner: np.ndarray, cls: np.ndarray) -> None:
        o3d = self._o3d
        gid = self.rc.add_triangles(o3d.core.Tensor(np.ascontiguousarray(V, np.float32)),
                                    o3d.core.Tensor(np.ascontiguousarray(F, np.uint32)))
        if gid != len(self._owner):
            raise RuntimeError(f"open3d returned geometry id {gid}, expected {len(self._owner)}")
        # per-triangle class (the wood mesh mixes trunk and branch) and owning object
        self._cls.append(cls[owner] if len(cls) > 1 else np.full(len(F), cls[0], np.int8))
        self._owner.append(owner.astype(np.int64))
        self.n_triangles += len(F)
        self._offsets = np.concatenate([[0], np.cumsum([len(c) for c in self._cls])]).astype(np.int64)
        # one extra entry past the end stands for a miss
        self._tri_cls = np.concatenate(self._cls + [np.array([MISS], np.int8)])
        self._tri_obj = np.concatenate(self._owner + [np.array([-1], np.int64)])

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        """Cast rays ``origins`` (``(N, 3)``, or one ``(3,)`` origin for all) + t * ``directions (N, 3)``."""
        rays = np.empty((len(directions), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        out = self.rc.cast_rays(self._o3d.core.Tensor(rays), nthreads=self.nthreads)
        t = out["t_hit"].numpy()
        gid = out["geometry_ids"].numpy().astype(np.int64)
        pid = out["primitive_ids"].numpy().astype(np.int64)
        hit = gid < len(self._owner)
        flat = np.where(hit, self._offsets[np.minimum(gid, len(self._owner) - 1)] + pid, self.n_triangles)
        return Hits(t=t, cls=self._tri_cls[flat], obj=self._tri_obj[flat])
