"""Poses and landmarks as numpy arrays out of a GTSAM ``Values`` (keys ``x<i>``, ``l<j>`` of graph.py)."""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from schemas.errors import StageError


@dataclass(frozen=True)
class State:
    """Camera-to-ENU rotations ``R`` ``(F, 3, 3)``, camera centres ``t`` ``(F, 3)`` [m] and landmark points
    ``X`` ``(L, 3)`` [m, ENU], in the row order of the :class:`stages.refine.problem.Problem`."""

    R: np.ndarray
    t: np.ndarray
    X: np.ndarray


def extract(values: gtsam.Values, n_frames: int, n_landmarks: int) -> State:
    """The state held by ``values``; GTSAM orders keys by symbol index, which is the problem's row order."""
    poses = gtsam.utilities.extractPose3(values).reshape(-1, 12)
    points = gtsam.utilities.extractPoint3(values).reshape(-1, 3)
    if len(poses) != n_frames or len(points) != n_landmarks:
        raise StageError(f"values hold {len(poses)} poses and {len(points)} points, the problem "
                         f"{n_frames} and {n_landmarks}")
    return State(poses[:, :9].reshape(-1, 3, 3), poses[:, 9:].copy(), points.copy())
