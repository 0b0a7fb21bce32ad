"""The colour detector's score: a logistic model of "this candidate is a true apple box", and its fit.

Inputs of the model (columns of the design matrix, in this order): the four mask features of
:mod:`stages.detect.color_split` and the log of the candidate's diameter over the expected apple
diameter, linearly and squared (a size prior centred near the expected size: fragments of a fruit
and fruit of the next row are smaller). The weights are fitted by L2-regularised logistic
regression of "matches a true box at IoU >= 0.5", then the bias is shifted so that the F1-optimal
threshold of the fit set lands on the paper's 0.55: the score is monotone in the fitted probability
and 0.55 is the operating point where the detector is most useful on average, not a probability.
"""

from __future__ import annotations

import numpy as np

from stages.detect.color_split import FEATURES

def design(features: np.ndarray, diameter: np.ndarray, expected: float) -> np.ndarray:
    """Design matrix ``(K, 6)`` from mask features ``(K, 4)`` and candidate diameters ``(K,)`` [px]."""
    lr = np.log(np.maximum(np.asarray(diameter, np.float64), 1e-6) / expected)
    return np.column_stack([np.asarray(features, np.float64).reshape(-1, len(FEATURES)), lr, lr * lr])


def logit(x: np.ndarray, weights) -> np.ndarray:
    """Linear predictor ``w0 + x @ w[1:]`` of a design matrix ``(K, 6)``."""
    w = np.asarray(weights, np.float64)
    return w[0] + x @ w[1:]


def sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, np.float64)))


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1e-2) -> np.ndarray:
    """Weights ``(1 + D,)`` maximising the L2-penalised Bernoulli likelihood of ``y`` given ``x (K, D)``.

    Features are standardised for the fit (the penalty then treats them alike, the bias is not
    penalised) and the weights returned for the raw features.
    """
    from scipy.optimize import minimize

    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    mu, sd = x.mean(0), x.std(0)
    sd = np.where(sd > 0, sd, 1.0)
    z = np.column_stack([np.ones(len(x)), (x - mu) / sd])
    pen = np.r_[0.0, np.full(x.shape[1], l2)]

    def nll(w):
        t = z @ w
        p = sigmoid(t)
        return np.sum(np.logaddexp(0, t) - y * t) + np.sum(pen * w * w), z.T @ (p - y) + 2 * pen * w

    res = minimize(nll, np.zeros(z.shape[1]), jac=True, method="L-BFGS-B")
    w = res.x
    return np.r_[w[0] - np.sum(w[1:] * mu / sd), w[1:] / sd]


def operating_shift(best_threshold: float, target: float) -> float:
    """Bias shift that moves a score threshold ``best_threshold`` (in (0, 1)) to ``target``."""
    t = min(max(best_threshold, 1e-9), 1 - 1e-9)
    return float(np.log(target / (1 - target)) - np.log(t / (1 - t)))
