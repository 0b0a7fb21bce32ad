"""Light inside and below the canopy walls: sun transmission along the sun ray and sky access.

The explicit leaves occlude what the camera sees; shadows are approximated
instead of traced: each row's canopy is a slab (across-row half thickness,
canopy bottom to top, first to last tree) with an extinction coefficient, and
a point's direct sunlight is ``exp(-sum kappa * path length inside slabs)``
along the ray towards the sun through its own and the neighbouring rows,
modulated by a sun-fleck pattern. Sky light falls off with depth into a wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.appearance import value_noise
from sim.layout import OrchardFrame, RowLayout
from sim.terrain import Terrain

BASE_EXTINCTION = 3.5
"""extinction of a nominal canopy [1/m]: half of a 0.7 m wall passes about 30 % of the sun"""


@dataclass(frozen=True)
class CanopyLight:
    """Direct-sun transmission and sky access at points of the scene."""

    frame: OrchardFrame
    rows: RowLayout
    terrain: Terrain
    sun_enu: np.ndarray
    seed: int

    @property
    def kappa(self) -> np.ndarray:
        return BASE_EXTINCTION * self.rows.leaf_factor

    def local(self, P: np.ndarray, near: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Orchard-frame ``u``, ``v`` and height above the ground ``z`` of ENU points ``(N, 3)``.

        The ground is taken as its tangent plane at ``near`` (the viewer's position): within the few metres a
        camera sees, the undulation departs from that plane by centimetres, far less than the canopy's extent.
        """
        u, v = self.frame.from_enu(P[:, 0], P[:, 1])
        h0 = float(self.terrain.height(near[0], near[1]))
        gx, gy = self.terrain.gradient(near[0], near[1])
        z = P[:, 2] - (h0 + float(gx) * (P[:, 0] - near[0]) + float(gy) * (P[:, 1] - near[1]))
        return u.astype(np.float32), v.astype(np.float32), z.astype(np.float32)

    def sun(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Fraction ``(N,)`` of direct sunlight reaching points given in orchard coordinates (see :meth:`local`)."""
        n = len(u)
        if self.sun_enu[2] <= 0:
            return np.zeros(n, np.float32)
        su, sv = self.frame.from_enu(self.sun_enu[0], self.sun_enu[1])
        sz = float(self.sun_enu[2])
        p = self.rows.params
        sp = p.tree_spacing_m
        r0 = self.rows.nearest_row(v)
        big = np.float32(1e9)

        def interval(x: np.ndarray, a, b, s: float) -> tuple[np.ndarray, np.ndarray]:
            """Ray parameters where ``a <= x + t * s <= b``."""
            if abs(s) > 1e-9:
                t1, t2 = (a - x) / np.float32(s), (b - x) / np.float32(s)
                return np.minimum(t1, t2), np.maximum(t1, t2)
            inside = (x >= a) & (x <= b)
            return np.where(inside, -big, big), np.where(inside, big, -big)

        z_lo, z_hi = interval(z, p.canopy_bottom_m, p.canopy_top_m, sz)
        u_lo, u_hi = interval(u, -0.5 * sp, self.rows.length_m + 0.5 * sp, float(su))
        lo0 = np.maximum(np.maximum(z_lo, u_lo), 0.0)
        hi0 = np.minimum(z_hi, u_hi)
        tau = np.zeros(n, np.float32)
        vm = self.rows.v_m.astype(np.float32)
        hh = self.rows.half_thickness_m.astype(np.float32)
        kap = self.kappa.astype(np.float32)
        # the ray towards the sun can only cross the point's own row and the next one on the sun's side
        for off in (0, 1 if sv > 0 else -1):
            r = np.clip(r0 + off, 0, self.rows.n - 1)
            own = r == r0
            if off and own.all():
                continue
            v_lo, v_hi = interval(v, vm[r] - hh[r], vm[r] + hh[r], float(sv))
            length = np.maximum(np.minimum(hi0, v_hi) - np.maximum(lo0, v_lo), 0.0)
            if off:
                length = np.where(own, 0.0, length)
            tau += kap[r] * length
        fleck = 0.35 + 1.3 * value_noise(u * 7.0, z * 7.0 + v * 3.0, self.seed)
        return np.exp(-tau * fleck).astype(np.float32)

    def sky(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Sky access ``(N,)`` in [0, 1]: 1 in the open, falling with depth into a canopy wall."""
        r = self.rows.nearest_row(v)
        depth = self.rows.half_thickness_m[r].astype(np.float32) - np.abs(v - self.rows.v_m[r].astype(np.float32))
        depth = np.minimum(depth, np.float32(self.rows.params.canopy_top_m) - z)
        inside = (depth > 0) & (z > self.rows.params.canopy_bottom_m - 0.2)
        return np.where(inside, 0.25 + 0.75 * np.exp(-3.0 * np.maximum(depth, 0)), 1.0).astype(np.float32)
