"""The scale order of the tokens (paper 000 Eq. 5): ``s_i = rank(α r_i + β (1 - l_i) + γ z_i - δ q_i)``.

``r`` is the provisional radius [m] (:attr:`Tokens.radius_m`), ``l`` the linearity, ``z`` the range to the
drive [m] and ``q`` the confidence. It places thin, line-like, near, well-observed tokens first, next to each
other even where leaves separate them in space. Equal scores keep their Morton order (the tokens come
Morton-ordered, so the tie-break is the token index), so the order is a function of the token set alone, and
:func:`restore` is the integer inverse permutation that returns a scale-ordered sequence to the Morton order.

The geometric baseline does not consume this order: it is the second stream of the paper's learned mixer, which
this project has not built.
"""

from __future__ import annotations

import numpy as np

from stages.branches.config import ScaleOrderConfig
from stages.branches.tokens import Tokens


def scale_score(radius_m: np.ndarray, linearity: np.ndarray, range_m: np.ndarray, confidence: np.ndarray,
                cfg: ScaleOrderConfig) -> np.ndarray:
    """The score of Eq. 5 inside the rank, ``(T,)`` [-]."""
    return (cfg.alpha_per_m * np.asarray(radius_m, np.float64) + cfg.beta * (1.0 - np.asarray(linearity, np.float64))
            + cfg.gamma_per_m * np.asarray(range_m, np.float64) - cfg.delta * np.asarray(confidence, np.float64))


def scale_order(tok: Tokens, cfg: ScaleOrderConfig | None = None) -> np.ndarray:
    """The permutation ``(T,)`` that sorts the (Morton-ordered) tokens by their Eq. 5 score, ties by index
    (``cfg`` None: the default coefficients)."""
    score = scale_score(tok.radius_m, tok.linearity, tok.range_m, np.minimum(tok.confidence, 1.0),
                        cfg or ScaleOrderConfig())
    return np.lexsort((np.arange(len(score)), score))


def restore(order: np.ndarray) -> np.ndarray:
    """The inverse permutation: ``seq[restore(order)]`` puts ``seq`` (in ``order``) back in token order."""
    inv = np.empty(len(order), np.int64)
    inv[np.asarray(order)] = np.arange(len(order))
    return inv


__all__ = ["restore", "scale_order", "scale_score"]
