"""Completion of the map points no camera labelled: a vote of labelled neighbours, then the run's own class prior.

Most of a LiDAR map lies outside every frame's view (the far face of a row, the next row, the canopy's inside
hidden by the depth check), so after the fusion and the column grid those points still have no label. The
posterior of a point without evidence is its prior (paper 004 Eq. 12 with no observation: ``O_n = O_0``), so
each such point takes, in turn:

1. the most common label of the labelled points among its ``k`` nearest within ``radius_m`` (a spatial prior:
   a hidden point next to labelled ones is most likely what they are);
2. the most common label of the camera-labelled points in its height band of ``height_bin_m`` above the ground
   (the class prior of this very run, conditioned on height; the whole map's prior for a band with fewer than
   ``min_band_points`` labelled points).

Then, when ``trunk_height_m`` is set, every point lower than that above the ground that is not fruit becomes
``wood``: a trained tree's clear trunk below its first branches carries no leaves, and the camera, which sees
the trunk against the leaves behind it, calls it leaf more often than not.

Nothing here reads truth: the prior is counted from the fused labels of the same run.
"""

from __future__ import annotations

import numpy as np

from schemas.semantic import UNLABELLED, MapClass
from stages.semantic.config import CompletionConfig

N_CLASSES = 4
"""MapClass values 0-3"""


def complete(xyz: np.ndarray, labels: np.ndarray, height: np.ndarray, config: CompletionConfig) -> np.ndarray:
    """Labels ``(N,)`` with every unlabelled point of ``labels`` filled; ``height (N,)`` [m] above the ground."""
    out = np.asarray(labels, np.int8).copy()
    if not len(out) or not (out >= 0).any():
        return out
    camera = out.copy()
    out = neighbour_vote(xyz, out, config.k, config.radius_m)
    out = height_prior(out, camera, height, config.height_bin_m, config.min_band_points)
    if config.trunk_height_m is not None:
        out[(height < config.trunk_height_m) & (out != MapClass.FRUIT)] = int(MapClass.WOOD)
    return out


def neighbour_vote(xyz: np.ndarray, labels: np.ndarray, k: int, radius_m: float) -> np.ndarray:
    """Unlabelled points take the most common label of their labelled neighbours (``k`` nearest within
    ``radius_m``); ties go to the lower class, points with no labelled neighbour stay unlabelled."""
    from scipy.spatial import cKDTree

    out = labels.copy()
    have = np.flatnonzero(out >= 0)
    todo = np.flatnonzero(out < 0)
    if not len(todo) or not len(have):
        return out
    dist, nn = cKDTree(xyz[have]).query(xyz[todo], k=min(k, len(have)), distance_upper_bound=radius_m)
    dist, nn = dist.reshape(len(todo), -1), nn.reshape(len(todo), -1)
    near = np.isfinite(dist)
    votes = np.where(near, labels[have][np.minimum(nn, len(have) - 1)], UNLABELLED)
    counts = np.stack([(votes == c).sum(1) for c in range(N_CLASSES)], 1)
    voted = counts.sum(1) > 0
    out[todo[voted]] = counts[voted].argmax(1).astype(np.int8)
    return out


def height_prior(labels: np.ndarray, camera: np.ndarray, height: np.ndarray, bin_m: float,
                 min_points: int) -> np.ndarray:
    """Unlabelled points take the most common ``camera`` label of their height band above the ground."""
    out = labels.copy()
    todo = out < 0
    have = camera >= 0
    if not todo.any() or not have.any():
        return out
    band = np.floor(np.maximum(height, 0.0) / bin_m).astype(np.int64)
    n_bands = int(band.max()) + 1
    counts = np.zeros((n_bands, N_CLASSES), np.int64)
    np.add.at(counts, (band[have], camera[have].astype(np.int64)), 1)
    overall = int(counts.sum(0).argmax())
    best = np.where(counts.sum(1) >= min_points, counts.argmax(1), overall)
    out[todo] = best[band[todo]].astype(np.int8)
    return out
