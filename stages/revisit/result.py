"""The relative pose every revisit method returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RelativePose:
    """``X_b = R X_a + t``: camera a's optical frame to camera b's.

    ``R (3, 3)``; ``t (3,)`` [m] (NaN when no metric scale was found); ``inliers``: the method's support
    (essential-matrix inliers passing cheirality, or LiDAR correspondences) [count]; ``ok`` and ``reason``:
    whether the method trusts its answer, and why not (empty when ok).
    """

    R: np.ndarray
    t: np.ndarray
    inliers: int
    ok: bool
    reason: str = ""

    @classmethod
    def failed(cls, reason: str, inliers: int = 0) -> RelativePose:
        return cls(np.eye(3), np.full(3, np.nan), inliers, False, reason)
