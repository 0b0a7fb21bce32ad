"""MOTChallenge text files: tracks written for TrackEval and other MOT tools, tracker and truth files read back.

One line per (track, frame): ``frame, id, bb_left, bb_top, bb_width, bb_height,
conf, -1, -1, -1`` with ``frame = frame_id + 1`` (MOT frames start at 1), ``id =
track_id``, the box in pixels and ``conf`` the associated detection's score, or
-1 when the box was propagated by the tracker without a detection. Only visible
rows are written by default: MOT files have no visibility flag, and a box the
tracker itself marks invisible is not a claim that the apple is seen.

Ground-truth files have ``frame, id, bb_left, bb_top, bb_width, bb_height, consider, class,
visibility``: rows with ``consider == 0`` are "ignore" rows (:func:`read_mot_truth` drops them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas import perception as ps
from schemas.errors import InputDataError, InputNotFoundError


def tracks_to_mot(tracks: pa.Table, visible_only: bool = True) -> np.ndarray:
    """The MOT rows ``(n, 10)`` of a ``tracks`` table, sorted by frame then id."""
    if tracks.num_rows == 0:
        return np.zeros((0, 10))
    keep = tracks.column("visible").to_numpy(zero_copy_only=False) if visible_only else np.ones(tracks.num_rows, bool)
    col = {c: tracks.column(c).to_numpy(zero_copy_only=False) for c in ("frame_id", "track_id", "x1_px", "y1_px",
                                                                       "x2_px", "y2_px")}
    score = tracks.column("score").fill_null(-1.0).to_numpy(zero_copy_only=False).astype(np.float64)
    out = np.column_stack([col["frame_id"] + 1, col["track_id"], col["x1_px"], col["y1_px"],
                           col["x2_px"] - col["x1_px"], col["y2_px"] - col["y1_px"], score,
                           -np.ones((len(score), 3))]).astype(np.float64)[keep]
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def write_mot(tracks: pa.Table, path: str | Path, visible_only: bool = True) -> int:
    """Write ``tracks`` as a MOTChallenge text file at ``path``; returns the number of lines."""
    rows = tracks_to_mot(tracks, visible_only)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"{int(r[0])},{int(r[1])},{r[2]:.3f},{r[3]:.3f},{r[4]:.3f},{r[5]:.3f},{r[6]:.4g},-1,-1,-1"
             for r in rows]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + ("\n" if lines else ""))
    tmp.replace(path)
    return len(lines)


def read_mot_array(path: str | Path, min_columns: int = 6) -> np.ndarray:
    """The numeric rows ``(n, k)`` of a MOTChallenge text file (comma or space separated).

    Raises InputNotFoundError when the file is missing and InputDataError naming the file and
    line when a line has fewer than ``min_columns`` numbers or a non-numeric field.
    """
    path = Path(path)
    if not path.is_file():
        raise InputNotFoundError(f"MOT file not found: {path}")
    rows: list[list[float]] = []
    width = None
    for no, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise InputDataError(f"{path}:{no}: non-numeric field in MOT line {line!r}") from None
        if len(vals) < min_columns:
            raise InputDataError(f"{path}:{no}: MOT line has {len(vals)} fields, needs at least {min_columns} "
                                 "(frame, id, bb_left, bb_top, bb_width, bb_height)")
        width = len(vals) if width is None else min(width, len(vals))
        rows.append(vals)
    if not rows:
        return np.zeros((0, min_columns))
    return np.array([r[:width] for r in rows], np.float64)


def read_mot(path: str | Path) -> pa.Table:
    """A ``tracks`` table from a MOTChallenge tracker file (every row visible; conf < 0 means propagated)."""
    a = read_mot_array(path)
    if not len(a):
        return ps.TRACKS.empty()
    if (a[:, 0] < 1).any() or (a[:, 0] != np.round(a[:, 0])).any():
        bad = a[(a[:, 0] < 1) | (a[:, 0] != np.round(a[:, 0])), 0][0]
        raise InputDataError(f"{path}: MOT frame numbers are integers from 1, found {bad}")
    if (a[:, 4] < 0).any() or (a[:, 5] < 0).any():
        raise InputDataError(f"{path}: negative box width or height (bb_width / bb_height) in a MOT line")
    conf = a[:, 6] if a.shape[1] > 6 else np.full(len(a), -1.0)
    x1, y1, w, h = a[:, 2], a[:, 3], a[:, 4], a[:, 5]
    detected = conf >= 0
    return ps.TRACKS.table({
        "track_id": a[:, 1].astype(np.int64), "frame_id": a[:, 0].astype(np.int64) - 1,
        "u_px": x1 + w / 2, "v_px": y1 + h / 2, "x1_px": x1, "y1_px": y1, "x2_px": x1 + w, "y2_px": y1 + h,
        "visible": np.ones(len(a), bool), "source": np.where(detected, "detected", "propagated").tolist(),
        "score": pa.array(conf, mask=~detected, type=pa.float32())}, where=str(path))


def read_mot_truth(path: str | Path, mot_class: int | None = None) -> np.ndarray:
    """The considered rows ``(n, k)`` of a MOTChallenge ground-truth file, as :func:`read_mot_array`.

    Rows whose ``consider`` flag (7th column) is 0 are dropped and, with ``mot_class``, rows of another
    class (8th column, MOT classes count from 1); a file without those columns keeps all its rows.
    """
    a = read_mot_array(path)
    if a.shape[1] >= 7:
        a = a[a[:, 6] != 0]
    if mot_class is not None and a.shape[1] >= 8:
        a = a[a[:, 7].astype(int) == mot_class]
    return a
