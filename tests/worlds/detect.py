"""Small synthetic canopies with known apples (positions and sizes), for the detector tests.

A frame is BGR foliage with texture, an optional grey-brown branch and shaded apples (limb darkening,
a specular highlight); the apples' true boxes are the squares around their discs.
"""

from __future__ import annotations

import numpy as np

FOLIAGE = np.array([50, 130, 60], float)
"""BGR of the leaves: redness (60 - 130) / 191 = -0.37, below the reference clamp -0.15"""
BLUSH = np.array([50, 50, 180], float)
"""BGR of the blush: redness 130 / 231 = 0.56, so 0.71 above the clamped foliage reference"""
BARK = np.array([60, 80, 100], float)
"""BGR of a grey-brown branch: redness 20 / 181 = 0.11, i.e. 0.26 above the reference: above the
hysteresis low threshold (0.15) but below the seed threshold (0.30)"""


def canopy(h, w, apples, seed=0, branch=True):
    """A BGR frame: textured foliage, an optional branch, shaded apples with a specular highlight.

    ``apples``: ``(cx, cy, radius)`` [px]. Each apple darkens towards its rim (limb darkening to 70 %),
    which changes brightness but not redness.
    """
    rng = np.random.default_rng(seed)
    img = np.tile(FOLIAGE, (h, w, 1)) * rng.uniform(0.6, 1.3, (h, w, 1))
    img += rng.normal(0, 6, (h, w, 3))
    yy, xx = np.mgrid[0:h, 0:w]
    if branch:
        on = np.abs((yy - 0.15 * h) - 0.3 * (xx - 0.1 * w)) < 0.012 * w + 2
        img[on] = BARK * rng.uniform(0.8, 1.1, (on.sum(), 1))
    for cx, cy, r in apples:
        rho2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / r ** 2
        inside = rho2 <= 1
        img[inside] = BLUSH * (1 - 0.3 * rho2[inside])[:, None]
        spot = ((xx - cx + 0.35 * r) ** 2 + (yy - cy + 0.35 * r) ** 2) <= (0.15 * r) ** 2
        img[spot] = 245
    return np.clip(img, 0, 255).astype(np.uint8)


def truth(apples):
    return np.array([[cx - r, cy - r, cx + r, cy + r] for cx, cy, r in apples], float)
