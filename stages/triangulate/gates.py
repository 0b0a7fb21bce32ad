"""The geometric gates of a triangulated track and the reason recorded when one rejects it.

Gates are checked in the order of :class:`Reject`; a rejected track records the first that fails.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from schemas.types import Intrinsics
from stages.common.projection import reprojection_px
from stages.triangulate.config import TriangulateConfig


class Reject(IntEnum):
    """Why a track gave no landmark (``ACCEPTED`` when it did); ``label`` is what the artifact stores."""

    ACCEPTED = 0
    TOO_FEW_OBSERVATIONS = 1
    """fewer visible observations with a finite pose than ``min_observations``"""
    SINGLE_VIEWPOINT = 2
    """the camera centres span less than ``min_baseline_m``: every ray leaves one place"""
    DEGENERATE = 3
    """no view pair and no inlier set fixes a finite point (rays parallel or coincident)"""
    BEHIND_CAMERA = 4
    """views agree on a point only behind the cameras (cheirality fails)"""
    TOO_FEW_INLIERS = 5
    """fewer than ``min_inliers`` observations within ``inlier_gate_px`` in front of the camera"""
    PARALLAX = 6
    """largest angle between inlier rays below ``min_parallax_deg``"""
    TOO_FAR = 7
    """median camera-to-landmark distance above ``max_range_m``"""
    REPROJECTION = 8
    """median inlier reprojection error above ``max_median_reproj_px``"""

    @property
    def label(self) -> str:
        return self.name.lower()


def line_error_px(K: Intrinsics, Xc: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Pixel error ``(...)`` of optical-frame points ``Xc (..., 3)`` [m] against pixels ``uv (..., 2)`` along
    the whole viewing line, cheirality ignored: a point behind the camera is turned through the camera
    centre (``-Xc``, the same line) before it is projected, so it is as consistent as its mirror image.

    The RANSAC consensus is counted with this error and then again with the explicit depth test
    ``z > min_depth_m``; a large consensus that is lost to the depth test is :attr:`Reject.BEHIND_CAMERA`,
    not :attr:`Reject.TOO_FEW_INLIERS`. Points at zero depth or non-finite give ``inf``.
    """
    behind = Xc[..., 2:3] < 0
    return reprojection_px(K, np.where(behind, -Xc, Xc), uv)


def verdict(config: TriangulateConfig, *, n_obs, baseline_m, any_hypothesis, point_ok, behind_support,
            n_inliers, parallax_deg, range_m, median_px) -> np.ndarray:
    """Reject code ``(T,)`` of every track from its statistics (all ``(T,)`` arrays).

    ``baseline_m``: largest distance of a camera centre from the track's mean centre [m];
    ``any_hypothesis``: some view pair gave a finite point; ``point_ok``: the final re-triangulation is
    finite; ``behind_support``: the largest RANSAC consensus, cheirality ignored (:func:`line_error_px`),
    reaches ``min_inliers``.
    """
    checks = [
        (Reject.TOO_FEW_OBSERVATIONS, n_obs < config.min_observations),
        (Reject.SINGLE_VIEWPOINT, 2.0 * baseline_m < config.min_baseline_m),
        (Reject.DEGENERATE, ~any_hypothesis),
        (Reject.BEHIND_CAMERA, (n_inliers < config.min_inliers) & behind_support),
        (Reject.TOO_FEW_INLIERS, (n_inliers < config.min_inliers) | ~point_ok),
        (Reject.PARALLAX, ~(parallax_deg >= config.min_parallax_deg)),
        (Reject.TOO_FAR, ~(range_m <= config.max_range_m)),
        (Reject.REPROJECTION, ~(median_px <= config.max_median_reproj_px)),
    ]
    code = np.zeros(len(n_obs), np.int8)
    for reason, fails in checks[::-1]:
        code = np.where(fails, np.int8(reason), code)
    return code


LABELS = np.array([r.label for r in Reject], dtype=object)
"""``LABELS[code]``: the stored reason of a reject code (``'accepted'`` for 0)."""
