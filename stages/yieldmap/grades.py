"""Size grades like a packing house's: apples binned by diameter, counts and mass per grade for the block and rows.

Grades are the intervals between ascending bin edges ``e_1 < ... < e_m`` [mm]:
``< e_1``, ``[e_1, e_2)``, ..., ``>= e_m``, labelled ``'<65'``, ``'65-70'``, ...,
``'>80'`` (a diameter on an edge goes to the grade above it, as a sizer's
ring passes it). Every grade appears in every row's distribution, empty ones
with zero count and mass, so distributions of rows and runs line up.

Noise-corrected distribution (when the block's fruit spread ``tau``, the
robust CV of its diameters, is known, e.g. from packing-house records): with
``x = ln d`` measured as true ``ln d`` plus independent noise, the measured
robust spread ``s`` gives the noise variance ``sigma^2 = s^2 - tau^2``. Under a
normal prior ``N(mu, tau^2)`` (``mu`` the measured median) each measured apple's
true ``ln d`` is ``N(mu + w (x - mu), w sigma^2)`` with ``w = tau^2 / (tau^2 +
sigma^2)``, and an apple without a measurement follows the prior. The expected
apples per grade are the sums of these probabilities; their spread over the
apples is ``w^2 (tau^2 + sigma^2) + w sigma^2 = tau^2``, the block's, where the
measured grades spread by ``s``. Limits: assumes unbiased, size-independent
noise; it corrects the distribution, not any single apple's grade.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas import yieldmap as ys


def _fmt(v: float) -> str:
    return f"{v:g}"


@dataclass(frozen=True)
class Grades:
    """The grade bins of ascending edges ``edges_mm (m,)``: ``m + 1`` grades."""

    edges_mm: tuple[float, ...]

    @property
    def labels(self) -> list[str]:
        e = self.edges_mm
        return [f"<{_fmt(e[0])}"] + [f"{_fmt(a)}-{_fmt(b)}" for a, b in zip(e[:-1], e[1:])] + [f">{_fmt(e[-1])}"]

    @property
    def bounds_mm(self) -> tuple[list[float | None], list[float | None]]:
        """Lower (inclusive) and upper (exclusive) bound of every grade; None where open."""
        e = list(self.edges_mm)
        return [None, *e], [*e, None]

    def index(self, diameter_mm: np.ndarray) -> np.ndarray:
        """Grade index ``0..m`` of every diameter [mm]."""
        return np.searchsorted(np.asarray(self.edges_mm, float), np.asarray(diameter_mm, float), side="right")

    def label(self, diameter_mm: np.ndarray) -> list[str]:
        labels = np.array(self.labels, dtype=object)
        return labels[self.index(diameter_mm)].tolist()


def noise_corrected_counts(grades: Grades, diameter_mm: np.ndarray, measured: np.ndarray,
                           fruit_cv: float) -> np.ndarray:
    """Expected apples per grade ``(G,)`` with the measurement noise removed (see the module docstring)."""
    from scipy.stats import norm

    from stages.yieldmap.plausibility import robust_cv

    d = np.asarray(diameter_mm, float)
    m = np.asarray(measured, bool) & np.isfinite(d) & (d > 0)
    if not m.any():
        return np.zeros(len(grades.labels))
    x = np.log(d[m])
    mu = float(np.median(x))
    s = robust_cv(d[m]) or 0.0
    tau2 = fruit_cv ** 2
    sigma2 = max(s * s - tau2, 0.0)
    w = tau2 / (tau2 + sigma2) if tau2 + sigma2 > 0 else 1.0
    mean = np.concatenate([mu + w * (x - mu), np.full(int((~m).sum()), mu)])
    sd = np.concatenate([np.full(len(x), np.sqrt(w * sigma2)), np.full(int((~m).sum()), fruit_cv)])
    edges = np.log(np.asarray(grades.edges_mm, float))
    cdf = norm.cdf((edges[None, :] - mean[:, None]) / np.maximum(sd, 1e-12)[:, None])
    cdf = np.column_stack([np.zeros(len(mean)), cdf, np.ones(len(mean))])
    return np.diff(cdf, axis=1).sum(axis=0)


def grade_totals(grade: np.ndarray, groups: np.ndarray, n_groups: int, n_grades: int,
                 mass_kg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Counts and mass [kg] ``(n_groups, n_grades)`` of apples with grade index ``grade`` in ``groups`` (-1: none)."""
    inside = groups >= 0
    flat = groups[inside] * n_grades + grade[inside]
    size = n_groups * n_grades
    count = np.bincount(flat, minlength=size).reshape(n_groups, n_grades)
    mass = np.bincount(flat, weights=mass_kg[inside], minlength=size).reshape(n_groups, n_grades)
    return count.astype(np.int64), mass


def size_grades_table(grades: Grades, diameter_mm: np.ndarray, mass_kg: np.ndarray, apple_row: np.ndarray,
                      row_id: np.ndarray) -> pa.Table:
    """The ``size_grades`` table: the block's distribution, then every row's (in ``row_id`` order)."""
    g = grades.index(diameter_mm)
    k = len(grades.labels)
    n = len(diameter_mm)
    block_c, block_m = grade_totals(g, np.zeros(n, np.int64), 1, k, mass_kg)
    row_c, row_m = grade_totals(g, np.asarray(apple_row, np.int64), len(row_id), k, mass_kg)
    lo, hi = grades.bounds_mm
    scope = ["block"] * k + ["row"] * (k * len(row_id))
    rid = [None] * k + [int(r) for r in np.repeat(row_id, k)]
    return ys.SIZE_GRADES.table({
        "scope": scope, "row_id": pa.array(rid, pa.int32()),
        "grade": grades.labels * (1 + len(row_id)), "lo_mm": pa.array(lo * (1 + len(row_id)), pa.float64()),
        "hi_mm": pa.array(hi * (1 + len(row_id)), pa.float64()),
        "count": np.concatenate([block_c.ravel(), row_c.ravel()]),
        "mass_kg": np.concatenate([block_m.ravel(), row_m.ravel()]),
    }, where="yield size_grades")
