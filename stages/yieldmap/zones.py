"""Yield zones: grid cells classified low / medium / high by their kg per m^2.

Only cells holding fruit are classified (an empty cell is no zone: it is a
gap or off the rows, and would otherwise make the low class all zeros). Two
methods:

* ``quantiles``: equal-count classes, breaks at the 1/3 and 2/3 quantiles;
* ``jenks``: Fisher-Jenks natural breaks, the exact partition of the sorted
  values into ``k`` contiguous classes minimising the summed within-class
  squared deviation, by dynamic programming (``O(k n^2)``); above
  ``max_values`` values it runs on that many evenly spaced order statistics.

A value equal to a break goes to the class above it; equal values never
straddle a break.
"""

from __future__ import annotations

import numpy as np

ZONES = ("low", "medium", "high")


def quantile_breaks(values: np.ndarray, k: int) -> np.ndarray:
    """``k - 1`` breaks at the ``i / k`` quantiles of ``values``."""
    return np.quantile(values, np.arange(1, k) / k)


def jenks_breaks(values: np.ndarray, k: int, max_values: int = 2000) -> np.ndarray:
    """``k - 1`` Fisher-Jenks breaks: the lowest value of each class after the first."""
    v = np.sort(np.asarray(values, float))
    if len(v) > max_values:
        v = v[np.round(np.linspace(0, len(v) - 1, max_values)).astype(np.int64)]
    n = len(v)
    if n <= k:
        return v[1:] if n > 1 else np.full(k - 1, v[0] if n else 0.0)
    s1 = np.concatenate([[0.0], np.cumsum(v)])
    s2 = np.concatenate([[0.0], np.cumsum(v * v)])

    def ssd(i: np.ndarray, j: int) -> np.ndarray:  # within-class squared deviation of v[i:j]
        m = j - i
        return s2[j] - s2[i] - (s1[j] - s1[i]) ** 2 / m

    cost = np.full((k + 1, n + 1), np.inf)
    start = np.zeros((k + 1, n + 1), np.int64)
    cost[0, 0] = 0.0
    for c in range(1, k + 1):
        for j in range(c, n + 1):
            i = np.arange(c - 1, j)
            total = cost[c - 1, i] + ssd(i, j)
            b = int(np.argmin(total))
            cost[c, j], start[c, j] = total[b], i[b]
    cuts, j = [], n
    for c in range(k, 1, -1):
        j = int(start[c, j])
        cuts.append(v[j])
    return np.array(cuts[::-1])


def classify(values: np.ndarray, has_fruit: np.ndarray, method: str) -> list[str | None]:
    """Zone label of every cell (None for cells without fruit) by ``method`` ('quantiles' or 'jenks')."""
    values = np.asarray(values, float)
    has_fruit = np.asarray(has_fruit, bool)
    out: list[str | None] = [None] * len(values)
    v = values[has_fruit]
    if len(v) == 0:
        return out
    breaks = jenks_breaks(v, len(ZONES)) if method == "jenks" else quantile_breaks(v, len(ZONES))
    cls = np.searchsorted(breaks, values, side="right")
    for i in np.flatnonzero(has_fruit):
        out[i] = ZONES[int(cls[i])]
    return out
