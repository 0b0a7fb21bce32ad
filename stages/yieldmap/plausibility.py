"""Plausibility of measured apple sizes by the run's own size distribution (beyond the hard radius range).

Fruit volumes of one block are close to log-normal, so the model works on
``ln V = 3 ln r + const``. The robust z-score of an apple is
``z = (ln V - median) / (1.4826 MAD)`` over the apples whose size was measured
(the 1.4826 makes the MAD a standard deviation under normality); it is
scale-free, so it does not depend on the density or the units. An apple with
``|z| > max_robust_z`` is an outlier of the distribution: a box merged over a
cluster or cut by a leaf rather than an apple's size. Such apples keep their
count and take the imputed (median) size, exactly like those outside the hard
range. The default threshold (5, see
:class:`stages.yieldmap.config.PlausibilityConfig`) sits above Iglewicz and
Hoaglin's 3.5 for normal data because a normal radius has a long lower tail in
log-volume. Limits: with a very broad measured distribution (noisy boxes) the
MAD is broad too, and single large fruit inside it are not flagged.
"""

from __future__ import annotations

import numpy as np

MAD_TO_SD = 1.4826
"""MAD of a normal distribution times this is its standard deviation"""


def robust_z(radius_m: np.ndarray) -> np.ndarray:
    """Robust z of the log-volume of every finite radius [m] (NaN for non-finite; 0 when the MAD is 0)."""
    r = np.asarray(radius_m, float)
    ok = np.isfinite(r) & (r > 0)
    z = np.full(len(r), np.nan)
    if not ok.any():
        return z
    lv = 3.0 * np.log(r[ok])
    med = np.median(lv)
    mad = MAD_TO_SD * np.median(np.abs(lv - med))
    z[ok] = (lv - med) / mad if mad > 0 else 0.0
    return z


def robust_cv(radius_m: np.ndarray) -> float | None:
    """1.4826 MAD of ln r over the finite positive radii: the robust CV of the size (None without any)."""
    r = np.asarray(radius_m, float)
    r = r[np.isfinite(r) & (r > 0)]
    if not len(r):
        return None
    lr = np.log(r)
    return float(MAD_TO_SD * np.median(np.abs(lr - np.median(lr))))


def outliers(radius_m: np.ndarray, max_robust_z: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The robust z of every radius and whether it is an outlier (never, when ``max_robust_z`` is None)."""
    z = robust_z(radius_m)
    if max_robust_z is None:
        return z, np.zeros(len(z), bool)
    return z, np.isfinite(z) & (np.abs(z) > max_robust_z)
