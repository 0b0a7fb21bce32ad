"""Assembling the ``landmarks_init`` and ``observations`` artifacts from per-track results."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas import landmarks as ls
from stages.triangulate.gates import LABELS, Reject
from stages.triangulate.observations import TrackBatch
from stages.triangulate.ransac import BatchResult


@dataclass
class Verdicts:
    """Mutable per-track outcome while merges are applied: ``status`` ('accepted', 'rejected', 'merged')
    and ``merged_into`` (-1 when not merged) for every track of ``result``."""

    result: BatchResult
    status: np.ndarray
    merged_into: np.ndarray

    @classmethod
    def of(cls, result: BatchResult) -> "Verdicts":
        status = np.where(result.code == Reject.ACCEPTED, "accepted", "rejected").astype(object)
        return cls(result, status, np.full(len(result.track_id), -1, np.int64))


def _nan_float(values: np.ndarray, type_: pa.DataType) -> pa.Array:
    # NaN stays NaN (not null): the schema's coordinates are non-nullable, NaN means "no point"
    return pa.array(np.asarray(values, np.float64), type=pa.float64()).cast(type_)


def landmarks_table(all_ids: np.ndarray, v: Verdicts) -> pa.Table:
    """One row per track id in ``all_ids``; tracks absent from the results had no usable observation."""
    r = v.result
    pos = np.searchsorted(r.track_id, all_ids)
    pos = np.clip(pos, 0, max(len(r.track_id) - 1, 0))
    found = (r.track_id[pos] == all_ids) if len(r.track_id) else np.zeros(len(all_ids), bool)
    n = len(all_ids)

    def col(values, fill, dtype):
        out = np.full((n,) + np.shape(values)[1:], fill, dtype=dtype)
        out[found] = np.asarray(values)[pos[found]]
        return out

    code = col(r.code, Reject.TOO_FEW_OBSERVATIONS, np.int8)
    status = col(v.status, "rejected", object)
    xyz = col(r.xyz, np.nan, np.float64)
    reason = np.where(status == "rejected", LABELS[code], None)
    merged = col(v.merged_into, -1, np.int64)
    return ls.LANDMARKS_INIT.table({
        "track_id": all_ids, "x_m": _nan_float(xyz[:, 0], pa.float64()),
        "y_m": _nan_float(xyz[:, 1], pa.float64()), "z_m": _nan_float(xyz[:, 2], pa.float64()),
        "n_obs": col(r.n_obs, 0, np.int32), "n_inliers": col(r.n_inliers, 0, np.int32),
        "max_parallax_deg": _nan_float(col(r.parallax_deg, np.nan, np.float64), pa.float32()),
        "median_reproj_px": _nan_float(col(r.median_reproj_px, np.nan, np.float64), pa.float32()),
        "range_m": _nan_float(col(r.range_m, np.nan, np.float64), pa.float32()),
        "status": status.tolist(), "reject_reason": reason.tolist(),
        "merged_into": pa.array(merged, mask=merged < 0, type=pa.int64()),
    }, where="triangulate landmarks_init")


def observation_columns(batch: TrackBatch, result: BatchResult, keep: np.ndarray) -> dict[str, np.ndarray]:
    """Observation rows of the tracks of ``batch`` flagged in ``keep (T,)``, with their inlier flags."""
    rows = np.repeat(keep, batch.count)
    seg = batch.segment
    return {"track_id": batch.track_id[seg][rows], "frame_id": batch.frame_id[rows],
            "u_px": batch.uv[rows, 0], "v_px": batch.uv[rows, 1], "w_px": batch.wh[rows, 0],
            "h_px": batch.wh[rows, 1], "inlier": result.inlier[rows]}


def observations_table(parts: list[dict[str, np.ndarray]]) -> pa.Table:
    """The ``observations`` artifact from column groups, sorted by track then frame."""
    cols = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    order = np.lexsort((cols["frame_id"], cols["track_id"]))
    return ls.OBSERVATIONS.table({k: v[order] for k, v in cols.items()}, where="triangulate observations")
