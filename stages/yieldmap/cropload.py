"""Crop load per tree: apples per cm^2 of trunk cross-sectional area (TCSA), the thinning metric.

``TCSA = pi d^2 / 4`` from the trunk diameter ``d`` (measured at a fixed height
above the graft union); crop load = apples / TCSA. The trunk diameter comes
from a pluggable source: today the layout file's trunk-diameter column (null
where unknown); a LiDAR trunk fit can provide the same per-tree array later.
"""

from __future__ import annotations

import numpy as np


def tcsa_cm2(trunk_diameter_mm: np.ndarray) -> np.ndarray:
    """Trunk cross-sectional area [cm^2] of diameters [mm] (NaN stays NaN; non-positive gives NaN)."""
    d_cm = np.asarray(trunk_diameter_mm, float) / 10.0
    return np.where(d_cm > 0, np.pi * d_cm ** 2 / 4.0, np.nan)


def crop_load(count: np.ndarray, tcsa: np.ndarray) -> np.ndarray:
    """Apples per cm^2 of TCSA (NaN where the TCSA is unknown)."""
    tcsa = np.asarray(tcsa, float)
    return np.where(np.isfinite(tcsa) & (tcsa > 0), np.asarray(count, float) / np.where(tcsa > 0, tcsa, 1.0), np.nan)
