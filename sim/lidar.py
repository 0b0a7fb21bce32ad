"""The spinning LiDAR: a fixed beam pattern ray cast against the scene, with range noise, dropout and labels.

Beams are ordered firing by firing (every channel of azimuth step 0, then of
step 1, ...), as a spinning sensor reports them. Each scan is cast from the
LiDAR pose at the scan stamp (the cloud is motion compensated to that stamp).
Points are in the LiDAR frame; every kept point carries its class and object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.ground_truth import SceneClass
from sim.orchard import Orchard
from sim.params import LidarParams
from sim.rng import stream
from sim.scene import Scene

REFLECTIVITY = {SceneClass.GROUND: 0.22, SceneClass.TRUNK: 0.30, SceneClass.BRANCH: 0.30, SceneClass.LEAF: 0.55,
                SceneClass.FRUIT: 0.40}
"""near-infrared reflectance per class, scaled to the intensity field (0-255)"""


@dataclass(frozen=True)
class LidarScan:
    """Returns of one scan: ``xyz (N, 3)`` float32 in the LiDAR frame, intensity, class and object id."""

    xyz: np.ndarray
    intensity: np.ndarray
    cls: np.ndarray
    obj: np.ndarray
    """apple id (fruit), branch id (trunk/branch), tree id (leaf), -1 (ground)"""


class Lidar:
    """Casts the beam pattern of :class:`LidarParams` into a :class:`Scene`."""

    def __init__(self, scene: Scene, orchard: Orchard, params: LidarParams, seed: int):
        self.scene = scene
        self.p = params
        self.seed = seed
        self._leaf_tree = orchard.leaves.tree.astype(np.int64)
        el = np.radians(np.linspace(params.elevation_deg[0], params.elevation_deg[1], params.channels))
        az = 2 * np.pi * np.arange(params.azimuth_samples) / params.azimuth_samples
        A, E = np.meshgrid(az, el, indexing="ij")  # azimuth-major order
        self.dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
        self._refl = np.zeros(8, np.float32)
        for c, v in REFLECTIVITY.items():
            self._refl[int(c)] = v

    def scan(self, T_wl: np.ndarray, scan_id: int) -> LidarScan:
        """Returns of the scan taken at LiDAR pose ``T_wl (4, 4)``."""
        p = self.p
        R, t = T_wl[:3, :3], T_wl[:3, 3]
        d = (self.dirs @ R.T).astype(np.float32)
        hits = self.scene.cast(np.broadcast_to(t.astype(np.float32), d.shape), d)
        rng = stream(self.seed, "lidar.scan", scan_id)
        u = rng.random((2, len(d)))
        drop = p.dropout + np.where(hits.cls == SceneClass.LEAF, p.leaf_dropout, 0.0)
        keep = (hits.cls >= 0) & (hits.t >= p.min_range_m) & (hits.t <= p.max_range_m) & (u[0] >= drop)
        idx = np.flatnonzero(keep)
        rng_m = hits.t[idx] + rng.normal(0.0, p.range_noise_m, len(idx)).astype(np.float32)
        xyz = (self.dirs[idx] * rng_m[:, None]).astype(np.float32)
        cls = hits.cls[idx]
        inten = (255.0 * self._refl[cls] * (0.75 + 0.5 * u[1, idx])).astype(np.float32)
        obj = hits.obj[idx]
        obj = np.where(cls == SceneClass.LEAF, self._leaf_tree[np.maximum(obj, 0)], obj)
        obj = np.where(cls == SceneClass.GROUND, -1, obj)
        return LidarScan(xyz=xyz, intensity=inten, cls=cls, obj=obj)
