"""Crop load per tree: apples per cm^2 of trunk cross-sectional area (TCSA), the thinning metric.

``TCSA = pi d^2 / 4`` from the trunk diameter ``d`` (measured at a fixed height
above the graft union); crop load = apples / TCSA. The trunk diameter comes
from a source chosen by ``yieldmap.crop_load.trunk_source`` in
:data:`TRUNK_SOURCES`: today ``layout`` (the layout file's trunk-diameter
column, NaN where unknown) or ``none``; a LiDAR trunk fit (the semantic or
branches stages) registers a function of the same signature.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from stages.yieldmap.rows import TreeSet


def _layout_trunks(trees: TreeSet) -> np.ndarray:
    return trees.trunk_diameter_mm if trees.trunk_diameter_mm is not None else np.full(trees.n, np.nan)


def _no_trunks(trees: TreeSet) -> np.ndarray:
    return np.full(trees.n, np.nan)


TRUNK_SOURCES: dict[str, Callable[[TreeSet], np.ndarray]] = {"layout": _layout_trunks, "none": _no_trunks}
"""trunk-diameter source name -> function of the trees giving ``(T,)`` diameters [mm] (NaN: unknown)"""


def tcsa_cm2(trunk_diameter_mm: np.ndarray) -> np.ndarray:
    """Trunk cross-sectional area [cm^2] of diameters [mm] (NaN stays NaN; non-positive gives NaN)."""
    d_cm = np.asarray(trunk_diameter_mm, float) / 10.0
    return np.where(d_cm > 0, np.pi * d_cm ** 2 / 4.0, np.nan)


def crop_load(count: np.ndarray, tcsa: np.ndarray) -> np.ndarray:
    """Apples per cm^2 of TCSA (NaN where the TCSA is unknown)."""
    tcsa = np.asarray(tcsa, float)
    return np.where(np.isfinite(tcsa) & (tcsa > 0), np.asarray(count, float) / np.where(tcsa > 0, tcsa, 1.0), np.nan)
