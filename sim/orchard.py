"""The orchard's geometry: trees (trunk/leader, scaffolds, fruiting laterals), leaves and apples, in ENU.

Palmette training: the leader and its scaffold tiers lie in the row plane,
fruiting laterals grow out of it towards both faces of the wall, and apples
hang in clusters from laterals (towards the faces) and from spurs on the
scaffolds (deep in the canopy, mostly hidden). Leaves cluster around the wood
and fill the canopy envelope. Per-tree fruit load varies smoothly along each
row with per-tree scatter, fruitless trees (and the paper's two-tree gap in the
last fruit row) included; pollinator rows keep only a few leftover apples.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sim.dates import on_date
from sim.layout import OrchardFrame, RowLayout, make_rows
from sim.params import OrchardParams, SimParams
from sim.rng import stream
from sim.smooth import smooth_signal
from sim.terrain import Terrain
from sim.tree import TreeGrower

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Trees:
    """Per tree: row (0-based index), position in the row, trunk base (ENU), height and load."""

    row_index: np.ndarray
    index_in_row: np.ndarray
    base: np.ndarray
    height_m: np.ndarray
    load_factor: np.ndarray
    fruitless: np.ndarray

    @property
    def n(self) -> int:
        return len(self.row_index)


@dataclass(frozen=True)
class Branches:
    """Tapered cylinders: owning tree, kind (sim.tree TRUNK/SCAFFOLD/LATERAL), axis end points (ENU), radii [m]."""

    tree: np.ndarray
    kind: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    r0: np.ndarray
    r1: np.ndarray


@dataclass(frozen=True)
class Leaves:
    """Leaf blades: owning tree, centre, unit major/minor axes and normal (ENU), half sizes [m] (see mesh.kites)."""

    tree: np.ndarray
    centre: np.ndarray
    major: np.ndarray
    minor: np.ndarray
    normal: np.ndarray
    half_len: np.ndarray
    half_wid: np.ndarray


@dataclass(frozen=True)
class Apples:
    """Apples: tree, row (0-based index), cluster, centre (ENU), radius [m], density [kg/m^3], mass [kg]."""

    tree: np.ndarray
    row_index: np.ndarray
    cluster: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    density: np.ndarray
    mass: np.ndarray
    depth_m: np.ndarray
    """signed distance from the row's centre plane (+v) [m]"""
    apple_id: np.ndarray | None = None
    """each apple's id in the truth, stable across the dates of one block; None: its index (nothing dropped)"""

    @property
    def n(self) -> int:
        return len(self.tree)

    @property
    def ids(self) -> np.ndarray:
        """Truth id of every apple (its index on the first date; the survivors keep theirs on later dates)."""
        return np.arange(self.n) if self.apple_id is None else self.apple_id


@dataclass(frozen=True)
class Orchard:
    """The whole block."""

    frame: OrchardFrame
    terrain: Terrain
    rows: RowLayout
    trees: Trees
    branches: Branches
    leaves: Leaves
    apples: Apples

    def bounds(self, margin_m: float) -> tuple[float, float, float, float]:
        """ENU ``(xmin, ymin, xmax, ymax)`` of the block's corners grown by ``margin_m``."""
        u = np.array([-margin_m, self.rows.length_m + margin_m])
        v = np.array([-margin_m, self.rows.v_m[-1] + margin_m])
        U, V = np.meshgrid(u, v)
        x, y = self.frame.to_enu(U.ravel(), V.ravel())
        return float(x.min()), float(y.min()), float(x.max()), float(y.max())


def _tree_loads(p: OrchardParams, rows: RowLayout, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Expected apples ``(rows, trees)`` and fruitless flags: smooth log-normal variation, gaps, empty trees."""
    rng = stream(seed, "orchard.load")
    sig = np.sqrt(np.log1p(p.load_cv ** 2))
    u = np.arange(p.trees_per_row) * p.tree_spacing_m
    lam = np.zeros((rows.n, p.trees_per_row))
    fruitless = np.zeros((rows.n, p.trees_per_row), bool)
    for r in range(rows.n):
        if not rows.fruit[r]:
            lam[r] = p.empty_row_apples_per_tree
            continue
        smooth = smooth_signal(rng, 1.0, (5.0, 30.0), terms=6)(u)[:, 0]
        z = (smooth + rng.normal(0, 1, len(u))) / np.sqrt(2.0)
        lam[r] = p.apples_per_tree * rows.load_factor[r] * np.exp(sig * z - sig ** 2 / 2)
        fruitless[r] = rng.random(len(u)) < p.fruitless_tree_probability
    if p.gap_trees > 0 and p.trees_per_row > p.gap_trees + 2:
        last = rows.last_fruit_index
        start = int(rng.integers(1, p.trees_per_row - p.gap_trees - 1))
        fruitless[last, start:start + p.gap_trees] = True
    lam[fruitless] = 0.0
    return lam, fruitless


def _remove_overlaps(centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Keep-mask removing, greedily in index order, every apple that intersects an earlier kept one."""
    keep = np.ones(len(centre), bool)
    if len(centre) < 2:
        return keep
    tree = cKDTree(centre)
    pairs = tree.query_pairs(2 * radius.max(), output_type="ndarray")
    if not len(pairs):
        return keep
    d = np.linalg.norm(centre[pairs[:, 0]] - centre[pairs[:, 1]], axis=1)
    clash = pairs[d < radius[pairs[:, 0]] + radius[pairs[:, 1]]]
    clash = clash[np.lexsort((clash[:, 1], clash[:, 0]))]
    for i, j in clash:
        if keep[i] and keep[j]:
            keep[j] = False
    return keep


def build_orchard(params: SimParams, seed: int) -> Orchard:
    """Generate the block for ``seed``: rows, trees, wood, leaves and apples, all in ENU metres."""
    p = params.orchard
    frame = OrchardFrame(p.row_azimuth_deg)
    terrain = Terrain.from_params(params.site, stream(seed, "terrain"))
    rows = make_rows(p, stream(seed, "orchard.rows"))
    lam, fruitless = _tree_loads(p, rows, seed)
    n_apples = stream(seed, "orchard.counts").poisson(lam)

    tr_row, tr_idx, tr_base, tr_h = [], [], [], []
    wood: list[tuple] = []
    wood_tree: list[int] = []
    leaf_parts: list[tuple] = []
    ap_parts: list[tuple] = []
    tree_id = 0
    for r in range(rows.n):
        for j in range(p.trees_per_row):
            rng = stream(seed, "orchard.tree", tree_id)
            g = TreeGrower(p, rows, r, rng)
            jitter = rng.normal(0, [0.03, 0.02])
            u, v = j * p.tree_spacing_m + jitter[0], rows.v_m[r] + jitter[1]
            x, y = frame.to_enu(u, v)
            base = np.array([float(x), float(y), float(terrain.height(x, y))])
            segs, H = g.wood()
            wood += [(s, base) for s in segs]
            wood_tree += [tree_id] * len(segs)
            n_leaf = rng.poisson(p.leaves_per_tree * rows.leaf_factor[r])
            leaf_parts.append((tree_id, base, g.leaves(segs, n_leaf)))
            C, R, cl = g.apples(segs, int(n_apples[r, j]))
            ap_parts.append((tree_id, r, base, C, R, cl))
            tr_row.append(r)
            tr_idx.append(j)
            tr_base.append(base)
            tr_h.append(H)
            tree_id += 1

    def to_enu(local: np.ndarray, base: np.ndarray) -> np.ndarray:
        return frame.vec_to_enu(local) + base

    p0 = np.array([to_enu(s[0], b) for s, b in wood])
    p1 = np.array([to_enu(s[1], b) for s, b in wood])
    # the thinnest wood is the preset's thinnest lateral (the branch paper's 6 mm)
    r_min = p.lateral_diameter_m[0] / 2
    branches = Branches(tree=np.array(wood_tree), kind=np.array([s[4] for s, _ in wood]), p0=p0, p1=p1,
                        r0=np.maximum([s[2] for s, _ in wood], r_min), r1=np.maximum([s[3] for s, _ in wood], r_min))

    lt = np.concatenate([np.full(len(parts[0]), t) for t, _, parts in leaf_parts])
    lc = np.concatenate([to_enu(parts[0], b) for _, b, parts in leaf_parts])
    lm = np.concatenate([frame.vec_to_enu(parts[1]) for _, _, parts in leaf_parts])
    ln = np.concatenate([frame.vec_to_enu(parts[2]) for _, _, parts in leaf_parts])
    lz = np.concatenate([frame.vec_to_enu(parts[3]) for _, _, parts in leaf_parts])
    leaves = Leaves(tree=lt, centre=lc, major=lm, minor=ln, normal=lz,
                    half_len=np.concatenate([parts[4] for _, _, parts in leaf_parts]),
                    half_wid=np.concatenate([parts[5] for _, _, parts in leaf_parts]))

    apples = _assemble_apples(ap_parts, frame, rows, p, seed)
    trees = Trees(row_index=np.array(tr_row), index_in_row=np.array(tr_idx), base=np.array(tr_base),
                  height_m=np.array(tr_h), load_factor=(lam / np.maximum(p.apples_per_tree, 1e-9)).ravel(),
                  fruitless=fruitless.ravel())
    leaves, apples = on_date(leaves, apples, params.recording, seed)
    log.info("orchard: %d rows x %d trees, %d branch cylinders, %d leaves, %d apples", rows.n, p.trees_per_row,
             len(branches.tree), len(leaves.tree), apples.n)
    return Orchard(frame, terrain, rows, trees, branches, leaves, apples)


def _assemble_apples(parts: list, frame: OrchardFrame, rows: RowLayout, p: OrchardParams,
                     seed: int) -> Apples:
    tree, row, cl, C, R = [], [], [], [], []
    offset = 0
    for t, r, base, c, rad, clus in parts:
        if not len(rad):
            continue
        tree.append(np.full(len(rad), t))
        row.append(np.full(len(rad), r))
        cl.append(clus + offset)
        offset += int(clus.max()) + 1
        C.append(frame.vec_to_enu(c) + base)
        R.append(rad)
    if not C:
        e = np.zeros(0)
        return Apples(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), e, e, e,
                      e)
    tree, row, cl = np.concatenate(tree), np.concatenate(row), np.concatenate(cl)
    C, R = np.concatenate(C), np.concatenate(R)
    # fruit of neighbouring trees can meet where their canopies overlap
    keep = _remove_overlaps(C, R)
    tree, row, cl, C, R = tree[keep], row[keep], cl[keep], C[keep], R[keep]
    rng = stream(seed, "orchard.density")
    rho = np.clip(rng.normal(p.apple_density_kg_m3, p.apple_density_sd_kg_m3, len(R)),
                  0.8 * p.apple_density_kg_m3, 1.2 * p.apple_density_kg_m3)
    _, v = frame.from_enu(C[:, 0], C[:, 1])
    return Apples(tree=tree, row_index=row, cluster=cl, centre=C, radius=R, density=rho,
                  mass=rho * 4.0 / 3.0 * np.pi * R ** 3, depth_m=v - rows.v_m[row])
