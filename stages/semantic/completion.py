"""Completion of the map points no camera labelled: a vote of labelled neighbours, then the run's own class prior.

Most of a LiDAR map lies outside every frame's view (the far face of a row, the next row, the canopy's inside
hidden by the depth check), so after the fusion and the column grid those points still have no label. The
posterior of a point without evidence is its prior (paper 004 Eq. 12 with no observation: ``O_n = O_0``), so
each such point takes the most common label of the camera-labelled points in its height band of
``height_bin_m`` above the ground (the class prior of this very run, conditioned on height; the whole map's prior
for a band with fewer than ``min_band_points`` labelled points). The KNN smoothing after it then relabels the
points next to labelled ones where their neighbours agree. (A vote of the labelled neighbours within 0.2 m
before the prior changed nothing on the tuning twin: the unseen points lie away from the seen ones, on the
far face and the next row, and the smoothing already votes at the boundary.)

Then, when ``trunk_height_m`` is set, every point lower than that above the ground that is not fruit becomes
``wood``: a trained tree's clear trunk below its first branches carries no leaves, and the camera, which sees
the trunk against the leaves behind it, calls it leaf more often than not.

When ``leader_radius_m`` is set, every non-fruit point closer than that in XY to a trunk found in the map
(:func:`stages.semantic.canopy.find_trees`) becomes ``wood`` at every height: the central leader of a trellised
tree (palmette, spindle) stands over its trunk, seen by the camera through the leaves.

Last, when ``ground_height_m`` is set, every non-fruit point lower than that above the local ground (the median
of the CSF's ground points in its cell) becomes ``ground``: the cloth, stiff by design, bridges furrows and
slopes and leaves their points above it, where the trunk zone would call them wood.

Nothing here reads truth: the prior is counted from the fused labels of the same run.
"""

from __future__ import annotations

import numpy as np

from schemas.semantic import MapClass
from stages.semantic.config import CompletionConfig

N_CLASSES = 4
"""MapClass values 0-3"""


def complete(labels: np.ndarray, height: np.ndarray, config: CompletionConfig,
             trunk_distance: np.ndarray | None = None) -> np.ndarray:
    """Labels ``(N,)`` with every unlabelled point of ``labels`` filled; ``height (N,)`` [m] above the ground,
    ``trunk_distance (N,)`` [m] XY distance to the nearest trunk (needed for the leader zone)."""
    out = np.asarray(labels, np.int8).copy()
    if not len(out) or not (out >= 0).any():
        return out
    out = height_prior(out, height, config.height_bin_m, config.min_band_points)
    if config.trunk_height_m is not None:
        out[(height < config.trunk_height_m) & (out != MapClass.FRUIT)] = int(MapClass.WOOD)
    if config.leader_radius_m is not None and trunk_distance is not None:
        out[(trunk_distance < config.leader_radius_m) & (out != MapClass.FRUIT)] = int(MapClass.WOOD)
    if config.ground_height_m is not None:
        out[(height < config.ground_height_m) & (out != MapClass.FRUIT)] = int(MapClass.GROUND)
    return out


def height_prior(labels: np.ndarray, height: np.ndarray, bin_m: float, min_points: int) -> np.ndarray:
    """Unlabelled points take the most common label of the labelled points of their height band above the
    ground (``bin_m`` [m] high; the whole map's most common label for a band with under ``min_points``)."""
    out = labels.copy()
    todo = out < 0
    have = ~todo
    if not todo.any() or not have.any():
        return out
    band = np.floor(np.maximum(height, 0.0) / bin_m).astype(np.int64)
    n_bands = int(band.max()) + 1
    counts = np.zeros((n_bands, N_CLASSES), np.int64)
    np.add.at(counts, (band[have], out[have].astype(np.int64)), 1)
    overall = int(counts.sum(0).argmax())
    best = np.where(counts.sum(1) >= min_points, counts.argmax(1), overall)
    out[todo] = best[band[todo]].astype(np.int8)
    return out
