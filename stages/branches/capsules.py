"""Branch capsules from the tokens: branch-likeness, chains, straight segments, radii (the geometric baseline).

- *branch-like* tokens are linear (``linearity >= min_linearity``), not scattered (``scattering <=
  max_scattering``) and have a reliable covariance (``min_neighbours``);
- they are linked into *chains* where closer than ``link_cells`` near-cell sides (deterministic DBSCAN with
  two points, i.e. single linkage);
- a chain is split in two at the median of its projection on its principal axis until every piece is
  straight (RMS distance of its tokens from its axis at most ``max_offset_m``);
- a piece's axis is the principal axis through its tokens' centroid, its endpoints the extreme projections
  extended by half a cell, its radius the median orthogonal distance of its map points from the axis (paper:
  the confidence-weighted median; here every map point weighs the same) with the range noise removed in
  quadrature.

The capsules come out in the Morton order of their first token (tokens are Morton-ordered, so that is the
lowest token index of each), an order that depends only on the token set.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from stages.branches.config import CapsuleConfig, TokenConfig
from stages.branches.tokens import Tokens
from stages.common.dbscan import dbscan


@dataclass(frozen=True)
class Capsules:
    """``start``/``end (C, 3)`` [m, ENU] axis endpoints, ``radius (C,)`` [m], ``n_tokens``/``n_points (C,)``,
    ``confidence (C,)`` [-] (mean linearity x token confidence), ``uncertainty (C,)`` [m] (RMS distance of the
    tokens from the axis)."""

    start: np.ndarray
    end: np.ndarray
    radius: np.ndarray
    n_tokens: np.ndarray
    n_points: np.ndarray
    confidence: np.ndarray
    uncertainty: np.ndarray

    @property
    def length(self) -> np.ndarray:
        return np.linalg.norm(self.end - self.start, axis=1)

    def take(self, mask: np.ndarray) -> Capsules:
        return Capsules(self.start[mask], self.end[mask], self.radius[mask], self.n_tokens[mask],
                        self.n_points[mask], self.confidence[mask], self.uncertainty[mask])

    @staticmethod
    def empty() -> Capsules:
        z = np.zeros(0)
        return Capsules(np.zeros((0, 3)), np.zeros((0, 3)), z, z.astype(np.int64), z.astype(np.int64), z, z)


def branch_like(tok: Tokens, cfg: CapsuleConfig, tcfg: TokenConfig) -> np.ndarray:
    """Mask ``(T,)`` of the tokens with cylinder-like (line-like) neighbourhoods."""
    return (tok.linearity >= cfg.min_linearity) & (tok.scattering <= cfg.max_scattering) & \
        (tok.n_neighbours >= tcfg.min_neighbours)


def _axis(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centroid, unit principal axis and RMS orthogonal distance of points ``p (n, 3)``."""
    c = p.mean(0)
    d = p - c
    w, v = np.linalg.eigh(d.T @ d / len(p))
    return c, v[:, 2], float(np.sqrt(max(w[0] + w[1], 0.0)))


def straight_pieces(p: np.ndarray, idx: np.ndarray, max_offset_m: float) -> list[np.ndarray]:
    """Split the tokens ``idx`` (centres ``p[idx]``) at the median of their principal projection until every
    piece is straight; pieces of one token are dropped. Depth-first, the lower half first."""
    out: list[np.ndarray] = []
    todo = [idx]
    while todo:
        cur = todo.pop()
        if len(cur) < 2:
            continue
        c, u, rms = _axis(p[cur])
        if rms <= max_offset_m:
            out.append(cur)
            continue
        t = (p[cur] - c) @ u
        order = np.lexsort((cur, t))
        half = len(cur) // 2
        todo += [cur[order[half:]], cur[order[:half]]]
    return out


def _points_of(tok_idx: np.ndarray, starts: np.ndarray, counts: np.ndarray, by_token: np.ndarray) -> np.ndarray:
    """Indices of the map points of tokens ``tok_idx`` (from the token-sorted point index ``by_token``)."""
    n = counts[tok_idx]
    base = np.repeat(starts[tok_idx] - np.r_[0, np.cumsum(n)[:-1]], n)
    return by_token[base + np.arange(n.sum())]


def fit_capsules(tok: Tokens, points: np.ndarray, cfg: CapsuleConfig, tcfg: TokenConfig,
                 like_mask: np.ndarray | None = None) -> Capsules:
    """The capsules of the branch-like tokens (``like_mask (T,)``; None: :func:`branch_like`); ``points (N, 3)``
    the map points the tokens were built from."""
    like = np.flatnonzero(branch_like(tok, cfg, tcfg) if like_mask is None else like_mask)
    if len(like) < 2:
        return Capsules.empty()
    chain = dbscan(tok.xyz[like], cfg.link_cells * tcfg.near_cell_m, 2)
    by_token = np.argsort(tok.point_token, kind="stable")
    counts = np.bincount(tok.point_token, minlength=len(tok.xyz))
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    order = np.argsort(chain, kind="stable")
    cs = chain[order]
    bounds = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1], True])
    rows = []
    for a, b in itertools.pairwise(bounds):
        if cs[a] < 0:
            continue
        for piece in straight_pieces(tok.xyz, like[order[a:b]], cfg.max_offset_m):
            rows.append(_capsule(tok, points, piece, _points_of(piece, starts, counts, by_token), cfg))
    if not rows:
        return Capsules.empty()
    rows.sort(key=lambda row: row[-1])  # by the Morton rank of each capsule's first token (ranks are unique)
    cols = list(zip(*rows))
    return Capsules(np.array(cols[0]), np.array(cols[1]), np.array(cols[2]), np.array(cols[3], np.int64),
                    np.array(cols[4], np.int64), np.array(cols[5]), np.array(cols[6]))


def _capsule(tok: Tokens, points: np.ndarray, piece: np.ndarray, pts: np.ndarray, cfg: CapsuleConfig) -> tuple:
    """One capsule row: start, end, radius, tokens, points, confidence, uncertainty, first token."""
    c, u, rms = _axis(tok.xyz[piece])
    t = (tok.xyz[piece] - c) @ u
    pad = 0.5 * float(tok.cell_m[piece].mean())
    q = points[pts] - c
    orth = np.linalg.norm(q - np.outer(q @ u, u), axis=1)
    d = float(np.median(orth)) if len(orth) else 0.0
    r = min(np.sqrt(max(d * d - cfg.noise_m ** 2, 0.0)), cfg.max_radius_m)
    conf = float(np.mean(tok.linearity[piece] * np.minimum(tok.confidence[piece], 1.0)))
    return c + (t.min() - pad) * u, c + (t.max() + pad) * u, r, len(piece), len(pts), conf, rms, int(piece.min())
