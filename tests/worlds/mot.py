"""TRACKS tables written from a few tuples, for the MOT I/O tests."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from schemas import perception as ps


def tracks(rows: list[tuple]) -> pa.Table:
    """TRACKS from ``(track_id, frame_id, x1, y1, x2, y2, visible, score or None)`` tuples."""
    cols = list(zip(*rows))
    x1, y1, x2, y2 = (np.array(c, float) for c in cols[2:6])
    score = list(cols[7])
    return ps.TRACKS.table({
        "track_id": cols[0], "frame_id": cols[1], "u_px": (x1 + x2) / 2, "v_px": (y1 + y2) / 2,
        "x1_px": x1, "y1_px": y1, "x2_px": x2, "y2_px": y2, "visible": cols[6],
        "source": ["detected" if s is not None else "propagated" for s in score],
        "score": pa.array(score, type=pa.float32())})
