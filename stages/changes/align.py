"""Date B's apple map moved onto date A's: a block-wide yaw and translation, then a smooth local offset field.

Both dates are georeferenced by GNSS, so their maps already agree within the fused poses' error (decimetres)
and the block fit starts at identity, held there by a prior. Each date's pose drift is smooth along a pass,
so the residual disagreement is a slowly varying offset: each apple of B moves by the median offset of the
mutual-nearest pairs around it. Neighbouring apples of one cluster (~0.1 m apart) are closer than the first
gate, which is why the pairs are mutual nearest neighbours and the loss is Cauchy: a wrong pair is outvoted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.changes.config import AlignConfig


@dataclass(frozen=True)
class Alignment:
    """``moved (N, 3)`` date B's apples in date A's frame [m, ENU]; the block fit ``yaw_rad`` about
    ``centre_m (3,)`` and ``translation_m (3,)``; ``local_offset_m (N, 3)`` added after it; ``pairs`` mutual
    pairs of the last fit."""

    moved: np.ndarray
    yaw_rad: float
    centre_m: np.ndarray
    translation_m: np.ndarray
    local_offset_m: np.ndarray
    pairs: int

    def block(self, points: np.ndarray) -> np.ndarray:
        """Points ``(N, 3)`` of date B's frame moved by the block fit alone (camera centres)."""
        return (np.asarray(points, np.float64) - self.centre_m) @ _rot_z(self.yaw_rad).T + self.centre_m + \
            self.translation_m

    def block_rotation(self, R_wc: np.ndarray) -> np.ndarray:
        """Camera rotations ``(F, 3, 3)`` of date B's frame turned by the block yaw."""
        return np.einsum("ij,fjk->fik", _rot_z(self.yaw_rad), R_wc)


def mutual_pairs(a: np.ndarray, b: np.ndarray, gate_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(ia, ib)`` of the points of ``a`` and ``b`` that are each other's nearest within ``gate_m``."""
    from scipy.spatial import cKDTree

    if not len(a) or not len(b):
        z = np.zeros(0, np.int64)
        return z, z
    d_ab, j = cKDTree(b).query(a, distance_upper_bound=gate_m)
    _, i = cKDTree(a).query(b, distance_upper_bound=gate_m)
    ia = np.flatnonzero(np.isfinite(d_ab))
    ib = j[ia]
    keep = i[ib] == ia
    return ia[keep], ib[keep]


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _block_step(a: np.ndarray, b: np.ndarray, centre: np.ndarray, yaw: float, t: np.ndarray, scale_m: float,
                cfg: AlignConfig) -> tuple[float, np.ndarray]:
    """One Gauss-Newton step of ``a ~ Rz(yaw) (b - centre) + centre + t`` over pairs ``a, b (k, 3)``, Cauchy
    weights of scale ``scale_m``, priors ``t ~ 0``, ``yaw ~ 0``; parameters ``(yaw, tx, ty, tz)``."""
    q = (b - centre) @ _rot_z(yaw).T
    r = a - (q + centre + t)
    w = 1.0 / (1.0 + (np.linalg.norm(r, axis=1) / scale_m) ** 2)
    # d(residual)/d(yaw) = -dRz/dyaw (b - c) = -(-q_y, q_x, 0); d(residual)/dt = -I
    J = np.zeros((len(q), 3, 4))
    J[:, 0, 0], J[:, 1, 0] = q[:, 1], -q[:, 0]
    J[:, :, 1:] = -np.eye(3)
    H = np.einsum("kri,k,krj->ij", J, w, J)
    g = np.einsum("kri,k,kr->i", J, w, r)
    prior = np.array([1.0 / np.radians(cfg.prior_yaw_sigma_deg) ** 2, *[1.0 / cfg.prior_translation_sigma_m ** 2] * 3])
    # sigma of one pair's residual is of the order of the gate's Cauchy scale: the priors are in those units
    prior *= scale_m ** 2
    H += np.diag(prior)
    g += prior * np.r_[yaw, t]
    step = -np.linalg.solve(H, g)
    return yaw + step[0], t + step[1:]


def align(a: np.ndarray, b: np.ndarray, cfg: AlignConfig) -> Alignment:
    """Move date B's apples ``b (N, 3)`` onto date A's ``a (M, 3)`` (both [m] in date A's ENU frame)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    centre = b.mean(0) if len(b) else np.zeros(3)
    yaw, t = 0.0, np.zeros(3)
    pairs = 0
    for gate in cfg.gates_m:
        for _ in range(cfg.iterations):
            moved = (b - centre) @ _rot_z(yaw).T + centre + t
            ia, ib = mutual_pairs(a, moved, gate)
            pairs = len(ia)
            if pairs < 3:
                break
            yaw, t = _block_step(a[ia], b[ib], centre, yaw, t, gate / 2, cfg)
    moved = (b - centre) @ _rot_z(yaw).T + centre + t
    offset = local_offsets(a, moved, cfg)
    return Alignment(moved + offset, float(yaw), centre, t, offset, pairs)


def local_offsets(a: np.ndarray, b: np.ndarray, cfg: AlignConfig) -> np.ndarray:
    """Offset ``(N, 3)`` [m] of each of ``b`` toward ``a``: the per-axis median of the mutual pairs' offsets
    within ``local_radius_m`` of it (zero where fewer than ``local_min_pairs`` pairs are near)."""
    from scipy.spatial import cKDTree

    out = np.zeros_like(b)
    ia, ib = mutual_pairs(a, b, cfg.local_gate_m)
    if len(ia) < cfg.local_min_pairs:
        return out
    d = a[ia] - b[ib]
    near = cKDTree(b[ib]).query_ball_point(b, cfg.local_radius_m)
    for k, idx in enumerate(near):  # one median per apple of B (a few thousand), over its neighbourhood's pairs
        if len(idx) >= cfg.local_min_pairs:
            out[k] = np.median(d[idx], axis=0)
    return out
