"""One palmette tree grown in its local frame: leader, scaffold tiers, fruiting laterals, fruit clusters, leaves.

Local frame: ``u`` along the row, ``v`` across it, ``z`` up, origin at the trunk
base. The leader and its scaffolds lie in the row plane; laterals grow out of it
towards both faces of the wall; apples hang in clusters from laterals (near the
faces) and from scaffold spurs (deep inside); leaves clump around the wood and
fill the canopy envelope of the row.
"""

from __future__ import annotations

import numpy as np

from sim.layout import RowLayout
from sim.params import OrchardParams

TRUNK, SCAFFOLD, LATERAL = 0, 1, 2
"""kinds of woody segment"""
KIND_NAMES = ("trunk", "scaffold", "lateral")


def point_segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances ``(N, M)`` from points ``x (N, 3)`` to segments ``a-b (M, 3)``."""
    ab = b - a
    t = np.einsum("nmk,mk->nm", x[:, None] - a[None], ab) / np.maximum(np.einsum("mk,mk->m", ab, ab), 1e-12)
    t = np.clip(t, 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(x[:, None] - closest, axis=2)


class TreeGrower:
    """Grows one tree in its local frame ``(u, v, z)`` (origin at the trunk base)."""

    def __init__(self, p: OrchardParams, rows: RowLayout, row_index: int, rng: np.random.Generator):
        self.p = p
        self.rows = rows
        self.ri = row_index
        self.rng = rng

    def half_width(self, z) -> np.ndarray:
        return self.rows.half_width(self.ri, z)

    def wood(self) -> tuple[list[tuple], float]:
        """Segments ``(p0, p1, r0, r1, kind)`` of leader, scaffolds and laterals (local frame), and the tree height."""
        p, rng = self.p, self.rng
        H = p.canopy_top_m + rng.normal(0.0, 0.08)
        zk = H * np.linspace(0, 1, 5)
        lean = rng.normal(0, 0.03, 2)
        pts = np.stack([lean[0] * zk / H + np.r_[0, rng.normal(0, 0.015, 4)],
                        lean[1] * zk / H + np.r_[0, rng.normal(0, 0.01, 4)], zk], 1)
        rb, rt = p.trunk_base_diameter_m / 2 * rng.uniform(0.8, 1.0), p.leader_top_diameter_m / 2
        rad = rb + (rt - rb) * (zk / H) ** 0.8
        segs = [(pts[k], pts[k + 1], rad[k], rad[k + 1], TRUNK) for k in range(4)]

        def on_leader(z: float) -> tuple[np.ndarray, float]:
            return np.array([np.interp(z, zk, pts[:, 0]), np.interp(z, zk, pts[:, 1]), z]), float(np.interp(z, zk, rad))

        tiers = max(p.scaffold_tiers, 1)
        span = p.canopy_top_m - p.canopy_bottom_m - 0.6
        for t in range(tiers):
            z = p.canopy_bottom_m + 0.15 + span * t / max(tiers - 1, 1) + rng.normal(0, 0.05)
            for side in (-1.0, 1.0):
                start, _ = on_leader(z)
                el = np.radians(rng.uniform(22, 38) + 14 * t / tiers)
                length = rng.uniform(0.42, 0.62) * p.tree_spacing_m
                d1 = np.array([side * np.cos(el), rng.normal(0, 0.08), np.sin(el)])
                d1 /= np.linalg.norm(d1)
                el2 = el + np.radians(rng.uniform(8, 20))
                d2 = np.array([side * np.cos(el2), d1[1], np.sin(el2)])
                d2 /= np.linalg.norm(d2)
                r0 = rng.uniform(*p.scaffold_diameter_m) / 2 * (1 - 0.35 * t / tiers)
                mid = start + d1 * length / 2
                segs.append((start, mid, r0, 0.7 * r0, SCAFFOLD))
                segs.append((mid, mid + d2 * length / 2, 0.7 * r0, 0.4 * r0, SCAFFOLD))
        segs += self._laterals(segs)
        return segs, H

    def _laterals(self, parents: list) -> list:
        p, rng = self.p, self.rng
        P0 = np.array([s[0] for s in parents])
        P1 = np.array([s[1] for s in parents])
        R0 = np.array([s[2] for s in parents])
        R1 = np.array([s[3] for s in parents])
        L = np.linalg.norm(P1 - P0, axis=1)
        n = p.laterals_per_tree
        sides = np.where(rng.permutation(n) % 2 == 0, 1.0, -1.0)
        pick = rng.choice(len(parents), n, p=L / L.sum())
        f = rng.uniform(0.15, 0.95, n)
        out = []
        for k in range(n):
            i = pick[k]
            start = P0[i] + f[k] * (P1[i] - P0[i])
            pr = R0[i] + f[k] * (R1[i] - R0[i])
            d = np.array([rng.normal(0, 0.35), sides[k], rng.normal(0.1, 0.3)])
            d /= np.linalg.norm(d)
            reach = rng.uniform(0.45, 1.0) * float(self.half_width(start[2]))
            length = max((reach - sides[k] * start[1]) / abs(d[1]), 0.08)
            mid = start + d * length / 2
            db = d + np.array([0.0, 0.0, -0.35])
            db /= np.linalg.norm(db)
            r0 = min(rng.uniform(*p.lateral_diameter_m) / 2, 0.6 * pr)
            out.append((start, mid, r0, 0.7 * r0, LATERAL))
            out.append((mid, mid + db * length / 2, 0.7 * r0, 0.45 * r0, LATERAL))
        return out

    def apples(self, segs: list, n_apples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apple centres (local), radii and cluster index within the tree, ``n_apples`` drawn in clusters.

        A cluster is re-drawn (up to 20 tries) where it would intersect fruit already placed or the leader or
        a scaffold, so fruit never interpenetrates.
        """
        p, rng = self.p, self.rng
        if n_apples <= 0:
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
        kinds = np.array([s[4] for s in segs])
        P0 = np.array([s[0] for s in segs])
        P1 = np.array([s[1] for s in segs])
        R0 = np.array([s[2] for s in segs])
        R1 = np.array([s[3] for s in segs])
        lat = np.flatnonzero(kinds == LATERAL)
        sca = np.flatnonzero(kinds == SCAFFOLD)
        stiff = np.flatnonzero(kinds != LATERAL)
        stiff_r = np.maximum(R0[stiff], R1[stiff])
        centres = np.zeros((0, 3))
        radii = np.zeros(0)
        clusters: list[int] = []
        c = 0
        tries = 0
        while len(radii) < n_apples and tries < 20 * n_apples:
            tries += 1
            k = min(1 + rng.poisson(max(p.cluster_size_mean - 1.0, 0.0)), n_apples - len(radii))
            # fruit hangs mostly from laterals (out towards the faces), some from scaffold spurs (deep inside)
            if len(sca) and (rng.random() < 0.15 or not len(lat)):
                i, f = rng.choice(sca), rng.uniform(0.2, 1.0)
            else:
                i, f = rng.choice(lat), rng.uniform(0.35, 1.0)
            attach = P0[i] + f * (P1[i] - P0[i])
            wood_r = R0[i] + f * (R1[i] - R0[i])
            rs = np.clip(rng.normal(p.apple_diameter_mean_m, p.apple_diameter_sd_m, k), *p.apple_diameter_range_m) / 2
            # apples of a cluster hang around the spur on a ring wide enough that neighbours do not intersect
            ring = 1.08 * rs.max() / np.sin(np.pi / k) if k > 1 else 0.0
            tilt = np.radians(rng.uniform(35, 55, k)) if k > 1 else np.zeros(1)
            stem = wood_r + rs + rng.uniform(0.015, 0.03, k)
            if k > 1:
                stem = np.maximum(stem, ring / np.sin(tilt))
            phi = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(k) / k + rng.normal(0, 0.1, k)
            d = np.stack([np.sin(tilt) * np.cos(phi), np.sin(tilt) * np.sin(phi), -np.cos(tilt)], 1)
            C = attach + d * stem[:, None]
            # keep the fruit inside the canopy wall (a little may poke out of its face) and above the ground
            hw = self.half_width(C[:, 2])
            C[:, 1] = np.clip(C[:, 1], -(hw + 0.5 * rs), hw + 0.5 * rs)
            if (C[:, 2] < 0.3).any():
                continue
            if len(radii):
                gap = np.linalg.norm(C[:, None] - centres[None], axis=2) - rs[:, None] - radii[None]
                if (gap < 0.002).any():
                    continue
            inner = np.linalg.norm(C[:, None] - C[None], axis=2) - rs[:, None] - rs[None]
            if (inner[~np.eye(k, dtype=bool)] < 0.002).any():
                continue
            if len(stiff) and (point_segment_distance(C, P0[stiff], P1[stiff]) < rs[:, None] + stiff_r[None]).any():
                continue
            centres = np.concatenate([centres, C])
            radii = np.concatenate([radii, rs])
            clusters += [c] * k
            c += 1
        return centres, radii, np.array(clusters, np.int64)

    def leaves(self, segs: list, n: int) -> tuple[np.ndarray, ...]:
        """Leaf centres (local), unit major/minor/normal and half sizes: clumped on the wood, filling the wall."""
        p, rng = self.p, self.rng
        kinds = np.array([s[4] for s in segs])
        P0 = np.array([s[0] for s in segs])
        P1 = np.array([s[1] for s in segs])
        L = np.linalg.norm(P1 - P0, axis=1) * np.where(kinds == TRUNK, 0.3, 1.0)
        n_near = int(round(0.65 * n))
        pick = rng.choice(len(segs), n_near, p=L / L.sum())
        f = rng.uniform(0, 1, (n_near, 1))
        near = P0[pick] + f * (P1[pick] - P0[pick]) + rng.normal(0, 0.07, (n_near, 3))
        s = p.tree_spacing_m
        zb, zt = p.canopy_bottom_m, p.canopy_top_m

        def uniform(m: int) -> np.ndarray:
            z = rng.uniform(zb, zt, m)
            return np.stack([rng.uniform(-0.55 * s, 0.55 * s, m), rng.uniform(-1, 1, m) * self.half_width(z), z], 1)

        X = np.concatenate([near, uniform(n - n_near)])
        outside = (np.abs(X[:, 1]) > self.half_width(X[:, 2])) | (X[:, 2] < zb) | (X[:, 2] > zt + 0.1) \
            | (np.abs(X[:, 0]) > 0.6 * s)
        X[outside] = uniform(int(outside.sum()))
        nrm = rng.normal(0, 1, (n, 3)) + np.array([0.0, 0.0, 0.6])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        t = np.cross(nrm, rng.normal(0, 1, (n, 3)))
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        b = np.cross(nrm, t)
        scale = rng.uniform(0.75, 1.25, n)
        # kite blades: tip-to-base length is 1.8 half lengths
        return X, t, b, nrm, p.leaf_length_m / 1.8 * scale, p.leaf_width_m / 2 * scale * rng.uniform(0.85, 1.15, n)
