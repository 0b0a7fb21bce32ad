"""Rows of the small tables (poses, GNSS, IMU) put in stamp order, and rows that share a stamp.

The result must not depend on the order the rows came in (bag order, CSV row order): rows are sorted by
stamp, and rows that share a stamp by their values, so the same set of rows always gives the same table.
"""

from __future__ import annotations

import numpy as np


def sorted_rows(rows: list[tuple]) -> list[tuple]:
    """``rows`` (stamp first) sorted by stamp; rows that share a stamp by the text of their values."""
    rows = sorted(rows, key=lambda r: r[0])
    stamps = np.fromiter((r[0] for r in rows), np.int64, len(rows))
    if len(rows) > 1 and (stamps[1:] == stamps[:-1]).any():
        rows.sort(key=lambda r: (r[0], repr(r[1:])))
    return rows


def repeated_stamps(stamps: np.ndarray, values: np.ndarray | None, keep: np.ndarray,
                    rows: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Masks ``(same, differ)`` over the rows (sorted by :func:`sorted_rows`): a kept row whose stamp a kept
    row before it has, with the same values as that group's first kept row, or with other values.

    ``values`` ``(N, k)`` are compared exactly (NaN rows must not be kept); without them, ``rows`` (the
    rows' values) are compared by their text."""
    same = np.zeros(len(stamps), bool)
    differ = np.zeros(len(stamps), bool)
    kept = np.flatnonzero(keep)
    s = stamps[kept]
    if len(s) < 2:
        return same, differ
    starts = np.r_[True, s[1:] != s[:-1]]
    group_first = np.maximum.accumulate(np.where(starts, np.arange(len(s)), 0))
    for j in np.flatnonzero(~starts):
        i, f = kept[j], kept[group_first[j]]
        equal = (np.array_equal(values[i], values[f]) if values is not None
                 else repr(rows[i]) == repr(rows[f]) if rows is not None else True)
        (same if equal else differ)[i] = True
    return same, differ


def conflict_message(where: str, stamps: np.ndarray, values: np.ndarray, keep: np.ndarray, differ: np.ndarray) -> str:
    """One line naming the file or topic, the first stamp with differing pose rows, and their values."""
    i = int(np.flatnonzero(differ)[0])
    rows = values[(stamps == stamps[i]) & keep]
    shown = " and ".join("(" + ", ".join(f"{v:.6g}" for v in r) + ")" for r in np.unique(rows, axis=0)[:3])
    return (f"{where}: {len(rows)} pose rows have stamp {int(stamps[i])} ns with different values "
            f"(x, y, z [m], qx, qy, qz, qw): {shown}; remove all but one (identical repeats are dropped)")
