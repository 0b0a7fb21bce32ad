"""The block's frame and row layout: rows along a bearing, their spacing, cultivars and canopy envelopes.

Orchard frame: ``u`` along the rows (from tree 0 towards the last tree), ``v``
across them (towards higher row numbers, to the left of ``u``), ``z`` up. Row
``r`` (1-based) has its centre line at ``v = (r - 1) * spacing`` and tree ``j``
at ``u = j * tree_spacing``; the ENU origin is the base of row 1, tree 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.params import OrchardParams


@dataclass(frozen=True)
class OrchardFrame:
    """Rotation between the orchard frame ``(u, v)`` and ENU ``(x, y)``; both share the origin and ``z``."""

    azimuth_deg: float
    """bearing of +u, clockwise from north [deg]"""

    @property
    def along(self) -> np.ndarray:
        a = np.radians(self.azimuth_deg)
        return np.array([np.sin(a), np.cos(a)])

    @property
    def across(self) -> np.ndarray:
        """+v: +u turned 90 degrees counter-clockwise (to the left)."""
        d = self.along
        return np.array([-d[1], d[0]])

    def to_enu(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(u, float)
        v = np.asarray(v, float)
        d, c = self.along, self.across
        return u * d[0] + v * c[0], u * d[1] + v * c[1]

    def from_enu(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        d, c = self.along, self.across
        return x * d[0] + y * d[1], x * c[0] + y * c[1]

    def vec_to_enu(self, a: np.ndarray) -> np.ndarray:
        """Vectors ``(..., 3)`` given as ``(u, v, z)`` components, in ENU."""
        a = np.asarray(a, float)
        x, y = self.to_enu(a[..., 0], a[..., 1])
        return np.stack([x, y, a[..., 2]], -1)

    def vec_from_enu(self, a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, float)
        u, v = self.from_enu(a[..., 0], a[..., 1])
        return np.stack([u, v, a[..., 2]], -1)


@dataclass(frozen=True)
class RowLayout:
    """Per-row properties of the block (arrays indexed by ``row_id - 1``)."""

    row_id: np.ndarray
    v_m: np.ndarray
    """centre line across-row offset [m]"""
    fruit: np.ndarray
    cultivar: tuple[str, ...]
    half_thickness_m: np.ndarray
    """canopy half thickness at mid height [m]"""
    leaf_factor: np.ndarray
    load_factor: np.ndarray
    """row mean load relative to the preset's apples_per_tree [-]"""
    params: OrchardParams

    @property
    def n(self) -> int:
        return len(self.row_id)

    @property
    def length_m(self) -> float:
        """Centre line length from the first to the last tree [m]."""
        return (self.params.trees_per_row - 1) * self.params.tree_spacing_m

    def half_width(self, row_index, z_rel) -> np.ndarray:
        """Canopy half thickness of row index ``row_index`` (0-based) at height ``z_rel`` above ground [m].

        Palmette walls narrow towards the top and slightly towards the bottom.
        """
        p = self.params
        zb, zt = p.canopy_bottom_m, p.canopy_top_m
        zm = 0.5 * (zb + zt)
        z = np.asarray(z_rel, float)
        up = np.clip((z - zm) / (zt - zm), 0, 1)
        down = np.clip((zm - z) / (zm - zb), 0, 1)
        return self.half_thickness_m[row_index] * (1 - 0.45 * up ** 2 - 0.2 * down ** 2)

    def nearest_row(self, v) -> np.ndarray:
        """0-based index of the row whose centre line is nearest to across-row offset ``v``."""
        s = self.params.row_spacing_m
        return np.clip(np.rint(np.asarray(v, float) / s), 0, self.n - 1).astype(np.int64)

    @property
    def last_fruit_index(self) -> int:
        return int(np.flatnonzero(self.fruit)[-1])


def make_rows(p: OrchardParams, rng: np.random.Generator) -> RowLayout:
    """Rows 1..2F+1: odd rows harvested pollinators (Gala), even rows the Fuji crop; the last fruit row denser."""
    n = 2 * p.fruit_rows + 1
    row_id = np.arange(1, n + 1)
    fruit = row_id % 2 == 0
    thick = rng.uniform(*p.thickness_range_m, n)
    leaf = np.where(fruit, 1.0, p.empty_row_leaf_factor)
    last = int(np.flatnonzero(fruit)[-1])
    leaf[last] = p.dense_row_leaf_factor
    load = np.clip(rng.normal(1.0, 0.08, n), 0.75, 1.25)
    return RowLayout(row_id=row_id, v_m=(row_id - 1) * p.row_spacing_m, fruit=fruit,
                     cultivar=tuple("Fuji" if f else "Gala" for f in fruit), half_thickness_m=thick / 2,
                     leaf_factor=leaf, load_factor=load, params=p)
