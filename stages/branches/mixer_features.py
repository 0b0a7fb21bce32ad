"""Per-token inputs of the learned mixer (paper 000 §Geometry Tokens, §Dual-Order Serialization), in NumPy.

Each token gives :data:`N_FEATURES` numbers, each scaled to about [0, 1] (or [-1, 1]) by its physical range:
its features g (linearity, planarity, scattering, density, confidence), its neighbour count, its principal axis (sign fixed; a trunk is vertical, a cordon arm horizontal), the unit
vector from the nearest pose of the drive to it (the side the sensor saw it from), its range to the drive, provisional radius,
cell side, point count and height above the ground, the shares of its points the semantic map labels wood and
leaf-or-unlabelled, and its relative position: the offsets to the previous and the next token of the Morton
sequence. Everything is a function of the token set (and the labels of its points), not of the input order.
"""

from __future__ import annotations

import numpy as np

from schemas.semantic import MapClass
from stages.branches.tokens import Tokens
from stages.common.occupancy import GroundHeight

N_FEATURES = 25
"""inputs per token [-]"""
WORKSPACE_M = 3.5
"""range scale [m] (the stage's workspace crop)"""
RADIUS_SCALE_M = 0.1
"""provisional radius scale [m] (the thickest branch's radius)"""
CELL_SCALE_M = 0.048
"""cell side scale [m] (the far cell)"""
HEIGHT_SCALE_M = 3.0
"""height scale [m] (the canopy's top)"""
STEP_SCALE_M = 0.1
"""scale of the offsets to the neighbouring tokens of the sequence [m]; clipped to +-1 after it"""


def label_shares(tok: Tokens, point_cls: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Share ``(T,)`` of each token's points labelled wood, and labelled leaf or unlabelled (None: no labels)."""
    T = len(tok.xyz)
    if point_cls is None or not len(tok.point_token):
        return np.zeros(T), np.ones(T)
    n = np.maximum(np.bincount(tok.point_token, minlength=T), 1)
    cls = np.asarray(point_cls)
    wood = np.bincount(tok.point_token, weights=cls == MapClass.WOOD, minlength=T) / n
    other = np.bincount(tok.point_token, weights=(cls == MapClass.LEAF) | (cls < 0), minlength=T) / n
    return wood, other


def view_vectors(xyz: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Unit vectors ``(T, 3)`` from the nearest of the drive's ``centres (P, 3)`` to each of ``xyz (T, 3)``."""
    if not len(centres) or not len(xyz):
        return np.zeros((len(xyz), 3))
    from scipy.spatial import cKDTree

    v = xyz - centres[cKDTree(centres).query(xyz)[1]]
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)


def token_features(tok: Tokens, floor: GroundHeight | None, point_cls: np.ndarray | None, centres: np.ndarray
                   ) -> np.ndarray:
    """The ``(T, N_FEATURES)`` float32 inputs of the Morton-ordered tokens ``tok``; ``point_cls`` the map labels
    of the points the tokens were built from (in their order), ``floor`` the local ground (None: height 0),
    ``centres (P, 3)`` the drive's poses."""
    T = len(tok.xyz)
    view = view_vectors(tok.xyz, np.asarray(centres, np.float64).reshape(-1, 3))
    height = floor.above(tok.xyz) / HEIGHT_SCALE_M if floor is not None and T else np.zeros(T)
    wood, other = label_shares(tok, point_cls)
    step = np.diff(tok.xyz, axis=0) / STEP_SCALE_M if T > 1 else np.zeros((0, 3))
    prev = np.clip(np.vstack([np.zeros((1, 3)), step]), -1, 1) if T else np.zeros((0, 3))
    nxt = np.clip(np.vstack([step, np.zeros((1, 3))]), -1, 1) if T else np.zeros((0, 3))
    cols = [tok.linearity, tok.planarity, tok.scattering, np.log10(1.0 + tok.density) / 4.0,
            np.minimum(tok.confidence, 1.0), tok.n_neighbours / 32.0, *tok.direction.T, *view.T,
            tok.range_m / WORKSPACE_M, tok.radius_m / RADIUS_SCALE_M, tok.cell_m / CELL_SCALE_M,
            np.log1p(tok.n_points) / 3.0, height, wood, other, *prev.T, *nxt.T]
    out = np.stack([np.asarray(c, np.float64) for c in cols], 1).astype(np.float32) if T else \
        np.zeros((0, N_FEATURES), np.float32)
    return out


__all__ = ["N_FEATURES", "label_shares", "token_features"]
