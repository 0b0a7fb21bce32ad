"""Colour classes shared by every exporter: quantile breaks of a value and a matplotlib colour ramp."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ZERO_RGBA = np.array([215, 215, 215, 255])
"""colour of the zero class (no fruit): light grey, so an empty cell or tree is drawn, not left out"""


@dataclass(frozen=True)
class Classes:
    """``n`` classes ``[edges[i], edges[i + 1]]`` with RGBA colours ``rgba (n, 4)`` in 0..255.

    With ``zero``, class 0 is ``[0, 0]`` (no fruit) and class 1 starts at 0 too: a value ``v <= 0`` is in
    class 0, ``0 < v <= edges[2]`` in class 1 (a boundary value goes to the lower class, as QGIS's
    graduated renderer, which takes the first range holding it).
    """

    edges: np.ndarray
    rgba: np.ndarray
    zero: bool = False

    @property
    def n(self) -> int:
        return len(self.rgba)

    def index(self, values: np.ndarray) -> np.ndarray:
        """Class of every value (values below the first edge go to class 0, above the last to the last)."""
        v = np.asarray(values, float)
        if not self.zero:
            return np.clip(np.searchsorted(self.edges[1:-1], v, side="right"), 0, self.n - 1)
        positive = np.clip(np.searchsorted(self.edges[2:-1], v, side="left") + 1, 1, self.n - 1)
        return np.where(v > 0, positive, 0)

    def labels(self, unit: str) -> list[str]:
        """Legend text of every class: ``0 kg`` for the zero class, ``lo - hi kg`` for the others."""
        u = f" {unit}" if unit else ""
        out = []
        for i in range(self.n):
            lo, hi = float(self.edges[i]), float(self.edges[i + 1])
            if self.zero and i == 0:
                out.append(f"0{u} (none)")
            elif self.zero and i == 1:
                out.append(f"> 0 - {hi:.3g}{u}")
            else:
                out.append(f"{lo:.3g} - {hi:.3g}{u}")
        return out


def ramp(name: str, n: int) -> np.ndarray:
    """``n`` RGBA colours (0..255) evenly spaced along matplotlib colour map ``name``, light to dark."""
    from matplotlib import colormaps

    cmap = colormaps[name]
    return np.round(np.array([cmap(x) for x in np.linspace(0.15, 1.0, n)]) * 255).astype(int)


def quantile_classes(values: np.ndarray, n: int, cmap: str, zero: bool = False) -> Classes:
    """Quantile classes of the positive finite ``values`` (equal counts); one class when all are equal.

    ``zero``: add a first class ``[0, 0]`` (grey) for the values without fruit, and start the first coloured
    class at 0, so every value ``>= 0`` falls in a class and is drawn.
    """
    v = np.asarray(values, float)
    v = v[np.isfinite(v) & (v > 0)]
    if len(v) == 0:
        edges = np.array([0.0, 1.0])
    else:
        edges = np.unique(np.quantile(v, np.linspace(0.0, 1.0, n + 1)))
        if len(edges) < 2:
            edges = np.array([edges[0] * 0.999, edges[0] * 1.001 + 1e-12])
    if not zero:
        return Classes(edges, ramp(cmap, len(edges) - 1))
    edges = np.concatenate([[0.0, 0.0], edges[1:]])
    return Classes(edges, np.vstack([ZERO_RGBA, ramp(cmap, len(edges) - 2)]), zero=True)
