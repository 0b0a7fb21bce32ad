"""The ``triangulate_report`` JSON document: what became of every track and observation."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from stages.triangulate.gates import Reject


def _quantiles(values: np.ndarray) -> dict[str, float]:
    v = values[np.isfinite(values)]
    if not len(v):
        return {}
    return {"median": float(np.median(v)), "p10": float(np.percentile(v, 10)), "p90": float(np.percentile(v, 90))}


def summarise(landmarks: pa.Table, observations: pa.Table, dropped: dict, merges: list[dict],
              refused: list[dict], partitions: int) -> dict:
    """Counts per status and reject reason (every reason listed, zeros included), dropped observation rows
    by cause, observation and inlier totals, statistics of the accepted landmarks, and every merge."""
    status = np.asarray(landmarks.column("status").to_pylist(), dtype=object)
    reason = np.asarray(landmarks.column("reject_reason").to_pylist(), dtype=object)
    acc = status == "accepted"
    stats = {c: _quantiles(landmarks.column(c).to_numpy(zero_copy_only=False).astype(np.float64)[acc])
             for c in ("max_parallax_deg", "median_reproj_px", "range_m")}
    inl = observations.column("inlier").to_numpy(zero_copy_only=False)
    return {
        "tracks": int(len(status)), "accepted": int(acc.sum()), "merged": int((status == "merged").sum()),
        "rejected": {r.label: int((reason == r.label).sum()) for r in Reject if r != Reject.ACCEPTED},
        "all_rejected": bool(len(status) and not acc.any()),
        "observations_dropped": dropped,
        "observations": {"rows": int(observations.num_rows), "inliers": int(inl.sum())},
        "accepted_stats": stats, "merges": merges, "merges_refused": refused, "partitions": int(partitions),
    }
