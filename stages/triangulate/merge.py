"""Applying 3D de-duplication to the triangulated tracks: survivors re-triangulated, the rest 'merged'."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from schemas.types import Intrinsics
from stages.triangulate.config import TriangulateConfig
from stages.triangulate.duplicates import cluster_batch, find_clusters
from stages.triangulate.gates import LABELS, Reject
from stages.triangulate.observations import TrackBatch
from stages.triangulate.ransac import triangulate_batch
from stages.triangulate.tables import Verdicts, observation_columns

_PER_TRACK = ("xyz", "n_obs", "n_inliers", "parallax_deg", "median_reproj_px", "range_m", "code")


@dataclass
class MergeOutcome:
    """``observations``: observation columns of the merged landmarks (their union, relabelled to the
    survivor); ``clustered`` ``(T,)``: tracks whose observations are in there instead; ``merges``: one
    record per applied merge; ``refused``: clusters whose combined track failed a gate, and why."""

    observations: list[dict[str, np.ndarray]] = field(default_factory=list)
    clustered: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    merges: list[dict] = field(default_factory=list)
    refused: list[dict] = field(default_factory=list)


def apply_merges(batch: TrackBatch, verdicts: Verdicts, intrinsics: Intrinsics,
                 config: TriangulateConfig) -> MergeOutcome:
    """Merge duplicate accepted landmarks in place in ``verdicts``; returns what changed."""
    r = verdicts.result
    out = MergeOutcome(clustered=np.zeros(len(r.track_id), bool))
    acc = np.flatnonzero(verdicts.status == "accepted")
    if not config.dedup or len(acc) < 2:
        return out
    first = batch.frame_id[batch.start[acc]]
    last = batch.frame_id[batch.start[acc] + batch.count[acc] - 1]
    cl = find_clusters(r.track_id[acc], r.xyz[acc], first, last, r.n_inliers[acc],
                       config.dedup_fraction * config.fruit_diameter_m)
    if not cl.members:
        return out
    cb = cluster_batch(batch, acc, cl)
    cr = triangulate_batch(cb, intrinsics=intrinsics, config=config)
    ok = cr.code == Reject.ACCEPTED
    for c, m in enumerate(cl.members):
        rows = acc[m]
        entry = {"kept": int(r.track_id[rows[0]]), "merged": r.track_id[rows[1:]].tolist(),
                 "spread_m": float(cl.spread_m[c])}
        if not ok[c]:
            out.refused.append({**entry, "reason": str(LABELS[cr.code[c]])})
            continue
        for name in _PER_TRACK:
            getattr(r, name)[rows[0]] = getattr(cr, name)[c]
        verdicts.status[rows[1:]] = "merged"
        verdicts.merged_into[rows[1:]] = r.track_id[rows[0]]
        out.clustered[rows] = True
        out.merges.append(entry)
    out.observations.append(observation_columns(cb, cr, ok))
    return out
