"""3D de-duplication: one apple seen in two separate passes becomes one landmark.

Two accepted landmarks are candidates when their centres are closer than a fraction of a fruit diameter
and their observation intervals ``[first frame, last frame]`` never overlap: two distinct apples close
together are seen at the same time, the same apple seen again (it left the view and came back, or the
other side of the row) is not. Candidates are grouped greedily, closest pair first, into clusters whose
members are all within the radius of each other and pairwise disjoint in time. Each cluster is then
re-triangulated from the union of its observations by the same RANSAC and gates; the merge is applied
only when that combined track is accepted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from stages.triangulate.observations import TrackBatch


@dataclass(frozen=True)
class Clusters:
    """Merge candidates: ``members[c]`` are row indices (into the accepted landmarks' arrays) of cluster
    ``c``, the first being the survivor (most inliers, then smallest track id); ``spread_m[c]`` is the
    largest distance between two members [m]."""

    members: list[np.ndarray]
    spread_m: np.ndarray


def find_clusters(track_id: np.ndarray, xyz: np.ndarray, first: np.ndarray, last: np.ndarray,
                  n_inliers: np.ndarray, radius_m: float) -> Clusters:
    """Clusters of landmarks ``(n,)`` closer than ``radius_m`` and never seen at the same time."""
    if len(xyz) < 2:
        return Clusters([], np.zeros(0))
    pairs = cKDTree(xyz).query_pairs(radius_m, output_type="ndarray")
    if not len(pairs):
        return Clusters([], np.zeros(0))
    dist = np.linalg.norm(xyz[pairs[:, 0]] - xyz[pairs[:, 1]], axis=1)
    root = np.arange(len(xyz))
    members: dict[int, np.ndarray] = {}
    for p, q in pairs[np.argsort(dist, kind="stable")]:
        ra, rb = root[p], root[q]
        if ra == rb:
            continue
        A, B = members.get(ra, np.array([ra])), members.get(rb, np.array([rb]))
        overlap = (first[A][:, None] <= last[B][None, :]) & (first[B][None, :] <= last[A][:, None])
        far = np.linalg.norm(xyz[A][:, None] - xyz[B][None, :], axis=-1) >= radius_m
        if overlap.any() or far.any():
            continue
        merged = np.concatenate([A, B])
        members[ra] = merged
        members.pop(rb, None)
        root[merged] = ra
    out, spread = [], []
    for m in members.values():
        m = m[np.lexsort((track_id[m], -n_inliers[m]))]
        out.append(m)
        spread.append(float(np.linalg.norm(xyz[m][:, None] - xyz[m][None, :], axis=-1).max()))
    return Clusters(out, np.asarray(spread))


def cluster_batch(batch: TrackBatch, rows: np.ndarray, clusters: Clusters) -> TrackBatch:
    """A batch with one track per cluster (id of its survivor) holding the union of the members'
    observations in frame order; ``rows`` maps accepted-landmark indices to tracks of ``batch``."""
    obs, ids, counts = [], [], []
    for m in clusters.members:
        t = rows[m]
        r = np.concatenate([np.arange(batch.start[k], batch.start[k] + batch.count[k]) for k in t])
        obs.append(r[np.argsort(batch.frame_id[r], kind="stable")])
        ids.append(batch.track_id[t[0]])
        counts.append(len(r))
    r = np.concatenate(obs) if obs else np.zeros(0, np.int64)
    count = np.asarray(counts, np.int64)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64) if len(count) else count
    return TrackBatch(np.asarray(ids, np.int64), start, count, batch.frame_id[r], batch.uv[r], batch.wh[r],
                      batch.R_wc[r], batch.centre[r])
