"""Marginal covariance of every landmark: one top-down pass over the Bayes tree of the solution.

GTSAM's ``Marginals.marginalCovariance`` answers each key by re-eliminating a small factor graph built from
the key's clique and its cached separator marginal, several milliseconds per landmark at orchard scale.
Here the tree is walked once from the roots, passing each clique's joint marginal down in closed form.
For a clique with frontal variables ``F``, separator ``S`` and conditional ``R F + T S = d`` (unit noise),

    Sigma_FS = -R^-1 T Sigma_SS,    Sigma_FF = R^-1 R^-T - Sigma_FS (R^-1 T)^T

and a child's separator marginal is a sub-block of its parent's ``[F, S]`` marginal (running intersection).
Only the current clique's marginal and the pending children's separator marginals are held at a time.
"""

from __future__ import annotations

import gtsam
import numpy as np
from scipy.linalg import solve_triangular
from threadpoolctl import threadpool_limits

from stages.refine.graph import Graph, landmark_key, pose_key

POSE_DIM, POINT_DIM = 6, 3


def _dims(graph: Graph) -> dict[int, int]:
    d = {pose_key(i): POSE_DIM for i in range(graph.n_frames)}
    d.update({landmark_key(j): POINT_DIM for j in range(len(graph.landmark_arrival))})
    return d


def _blocks(keys: list[int], frontal_rows: int, dims: dict[int, int]) -> tuple[np.ndarray, int]:
    """Offsets ``(len(keys) + 1,)`` of each key's block in a conditional and the number of frontal keys
    (the leading keys whose dimensions add up to the rows of ``R``)."""
    off = np.concatenate([[0], np.cumsum([dims[k] for k in keys])]).astype(int)
    return off, int(np.searchsorted(off, frontal_rows))


def landmark_covariances(graph: Graph, values: gtsam.Values) -> np.ndarray:
    """``(L, 3, 3)`` marginal covariances [m^2, ENU] of the landmarks, the graph linearised at ``values``
    (robust losses at their weights there), eliminated multifrontally in COLAMD order.

    BLAS runs single-threaded here: the clique blocks are a few hundred wide, where threads cost more than
    they give, and on a loaded machine they oversubscribe the cores (6x slower measured on 2 shared cores).
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _walk(graph, values)


def _walk(graph: Graph, values: gtsam.Values) -> np.ndarray:
    n_lm = len(graph.landmark_arrival)
    out = np.full((n_lm, 3, 3), np.nan)
    if n_lm == 0:
        return out
    dims = _dims(graph)
    index = {landmark_key(j): j for j in range(n_lm)}
    tree = graph.graph.linearize(values).eliminateMultifrontal()
    stack = [(root, np.zeros((0, 0))) for root in tree.roots()]
    while stack:
        clique, sigma_ss = stack.pop()
        cond = clique.conditional()
        keys = list(cond.keys())
        R = cond.R()
        nf = R.shape[0]
        off, n_front = _blocks(keys, nf, dims)
        r_inv = solve_triangular(R, np.eye(nf), lower=False)
        if sigma_ss.size:
            G = r_inv @ cond.S()
            sigma_fs = -G @ sigma_ss
            sigma_ff = r_inv @ r_inv.T - sigma_fs @ G.T
        else:
            sigma_fs = np.zeros((nf, 0))
            sigma_ff = r_inv @ r_inv.T
        for a, k in enumerate(keys[:n_front]):
            j = index.get(k)
            if j is not None:
                out[j] = sigma_ff[off[a]:off[a + 1], off[a]:off[a + 1]]
        n_child = clique.nrChildren()
        if not n_child:
            continue
        joint = np.block([[sigma_ff, sigma_fs], [sigma_fs.T, sigma_ss]]) if sigma_ss.size else sigma_ff
        where = {k: np.arange(off[a], off[a + 1]) for a, k in enumerate(keys)}
        for c in range(n_child):
            child = clique[c]
            ck = list(child.conditional().keys())
            _, cf = _blocks(ck, child.conditional().R().shape[0], dims)
            sep = ck[cf:]
            idx = np.concatenate([where[k] for k in sep]) if sep else np.zeros(0, int)
            stack.append((child, joint[np.ix_(idx, idx)]))
    return 0.5 * (out + np.swapaxes(out, 1, 2))
