"""Colour classes shared by every exporter: quantile breaks of a value and a matplotlib colour ramp."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Classes:
    """``n`` classes ``[edges[i], edges[i + 1]]`` with RGBA colours ``rgba (n, 4)`` in 0..255."""

    edges: np.ndarray
    rgba: np.ndarray

    @property
    def n(self) -> int:
        return len(self.rgba)

    def index(self, values: np.ndarray) -> np.ndarray:
        """Class of every value (values below the first edge go to class 0, above the last to the last)."""
        return np.clip(np.searchsorted(self.edges[1:-1], values, side="right"), 0, self.n - 1)


def ramp(name: str, n: int) -> np.ndarray:
    """``n`` RGBA colours (0..255) evenly spaced along matplotlib colour map ``name``, light to dark."""
    from matplotlib import colormaps

    cmap = colormaps[name]
    return np.round(np.array([cmap(x) for x in np.linspace(0.15, 1.0, n)]) * 255).astype(int)


def quantile_classes(values: np.ndarray, n: int, cmap: str) -> Classes:
    """Quantile classes of the positive finite ``values`` (equal counts); one class when all are equal."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v) & (v > 0)]
    if len(v) == 0:
        edges = np.array([0.0, 1.0])
    else:
        edges = np.unique(np.quantile(v, np.linspace(0.0, 1.0, n + 1)))
        if len(edges) < 2:
            edges = np.array([edges[0] * 0.999, edges[0] * 1.001 + 1e-12])
    return Classes(edges, ramp(cmap, len(edges) - 1))
