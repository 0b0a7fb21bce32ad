"""Orchard rows inferred from the apple landmarks, and the row/tree containers shared with layout files.

Method (straight, parallel rows; ENU horizontal plane):

1. *Direction.* For candidate azimuths ``theta`` (coarse step, then ten times
   finer around the best) the apples are projected onto the row normal and
   scored by how strongly those offsets repeat with the row spacing (the
   Rayleigh power of ``2 pi u / L`` for ``L`` within 15 % of the expected
   spacing): rows are a family of parallel lines ``L`` apart, and both sides of
   a fruit wall land on the same line. Lines of trees across the rows repeat
   with the tree spacing instead, so they do not compete.
2. *Rows.* The across-row profile at the best direction is binned, smoothed
   with a Gaussian and its peaks at least half the expected spacing apart are
   row candidates; every apple goes to its nearest candidate, candidates with
   fewer than ``min_row_apples`` apples are dropped (their apples go to the
   nearest remaining row), and each row's offset is the mean offset of its
   apples. The direction is then refined as the main axis of the within-row
   scatter pooled over rows (a least-squares fit of parallel lines), and the
   rows found again along it. Row lines span the along-row extent of their
   apples.
3. *Numbering* (the field convention, from ``corner``, default the block's
   south-west corner). Rows are numbered across the block away from the
   corner's side: from west to east when they run within 45 deg of
   north-south, from south to north otherwise (from east to west, or north to
   south, for an eastern or northern corner). Row lines start at the corner's
   end, so trees are numbered from there (from the south or west end by
   default). The spacing is refined from the offsets between neighbouring
   rows (each gap divided by its nearest whole number of expected spacings),
   and ``row_id = 1 + round((offset - first offset) / spacing)``: rows without
   fruit in between keep their place in the numbering (the paper's site
   alternates Fuji rows with harvested Gala rows).

With ``gap_rows``, the rows the numbering skips (no fruit between two fruit
rows) are added with zero fruit: lines at the offset interpolated between
their neighbours over the extent common to both (their trees are not known
without a layout and are not placed).

Limits: curved rows, blocks with several row directions, or rows closer than
half the expected spacing are not separated (supply a layout file); rows
without fruit outside the fruit rows are not seen; the row extent is that of its fruit, not of its
trees; with fewer than two rows the spacing is the configured one.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from stages.yieldmap.polyline import line_lengths

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RowSet:
    """Rows as ENU polylines ``lines[r] (K, 2)`` [m] with ids, labels and where they came from."""

    row_id: np.ndarray
    names: list[str]
    lines: list[np.ndarray]
    source: str
    info: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.row_id)

    @property
    def lengths_m(self) -> np.ndarray:
        return line_lengths(self.lines) if self.lines else np.zeros(0)


@dataclass(frozen=True)
class TreeSet:
    """Trees as ENU points ``xy (T, 2)`` [m], each on row ``row_index`` (index into a :class:`RowSet`)."""

    tree_id: np.ndarray
    row_index: np.ndarray
    names: list[str]
    xy: np.ndarray
    source: str
    info: dict = field(default_factory=dict)
    trunk_diameter_mm: np.ndarray | None = None
    """``(T,)`` trunk diameter [mm] from the layout (NaN: unknown); None: no source gives one"""

    @property
    def n(self) -> int:
        return len(self.tree_id)


def _direction_scores(xy: np.ndarray, azimuths_deg: np.ndarray, spacing_m: float) -> np.ndarray:
    """Periodic concentration of the across-row offsets at the row spacing, for every candidate azimuth.

    ``max_L |mean_k exp(2 pi i u_k / L)|^2`` over spacings ``L`` within 15 % of
    the expected one: 1 when every apple lies on a lattice of lines ``L``
    apart, ~1/N for no structure. Lines of trees across the rows (spaced by the
    tree spacing) carry no power at the row spacing, so they are not mistaken
    for rows; rows without fruit in between keep the phase (every other line).
    """
    th = np.radians(azimuths_deg)
    normal = np.stack([np.cos(th), -np.sin(th)], axis=1)  # direction (sin, cos) rotated clockwise by 90 deg
    u = xy @ normal.T  # (N, A)
    best = np.zeros(len(th))
    for L in spacing_m * np.linspace(0.85, 1.15, 13):
        ph = (2.0 * np.pi / L) * u
        power = np.mean(np.cos(ph), axis=0) ** 2 + np.mean(np.sin(ph), axis=0) ** 2
        best = np.maximum(best, power)
    return best


def row_direction(xy: np.ndarray, step_deg: float, spacing_m: float) -> float:
    """Azimuth [deg, clockwise from north, in [0, 180)] of rows about ``spacing_m`` apart through ``xy (N, 2)``."""
    coarse = np.arange(0.0, 180.0, step_deg)
    best = float(coarse[int(np.argmax(_direction_scores(xy, coarse, spacing_m)))])
    fine = best + np.arange(-step_deg, step_deg + 1e-9, step_deg / 10.0)
    best = float(fine[int(np.argmax(_direction_scores(xy, fine, spacing_m)))])
    return best % 180.0


def _axes(azimuth_deg: float) -> tuple[np.ndarray, np.ndarray]:
    th = np.radians(azimuth_deg)
    return np.array([np.sin(th), np.cos(th)]), np.array([np.cos(th), -np.sin(th)])


def _numbering_axes(azimuth_deg: float, corner: str = "south-west") -> tuple[np.ndarray, np.ndarray]:
    """Row direction and across-row axis of the field numbering from ``corner``: the across axis points away
    from the corner's side (rows within 45 deg of north-south: eastwards from a western corner, westwards from an
    eastern one; other rows: northwards from a southern corner, southwards from a northern one), and the row
    direction away from the corner's end (north from a southern corner for north-south rows; east from a western
    corner for the others)."""
    d, nrm = _axes(azimuth_deg)
    north_south = abs((azimuth_deg % 180.0) - 90.0) > 45.0
    south, west = corner.startswith("south"), corner.endswith("west")
    across_pos = west if north_south else south  # the across axis points +east (+north) from the corner
    along_pos = south if north_south else west
    if (nrm[0] if north_south else nrm[1]) * (1 if across_pos else -1) < 0:
        nrm = -nrm
    if (d[1] if north_south else d[0]) * (1 if along_pos else -1) < 0:
        d = -d
    return d, nrm


def _row_offsets(u: np.ndarray, *, expected_spacing_m: float, bin_m: float, sigma_m: float,
                 min_row_apples: int) -> tuple[np.ndarray, np.ndarray]:
    """Sorted row offsets along the normal [m] and each point's row, from the smoothed profile's peaks."""
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import find_peaks

    lo = u.min() - 3 * sigma_m
    nb = int(np.ceil((u.max() + 3 * sigma_m - lo) / bin_m)) + 1
    prof = np.bincount(np.floor((u - lo) / bin_m).astype(np.int64), minlength=nb).astype(float)
    prof = gaussian_filter1d(prof, sigma_m / bin_m, mode="constant")
    peaks, _ = find_peaks(prof, distance=max(1, int(round(0.5 * expected_spacing_m / bin_m))))
    offsets = lo + (peaks + 0.5) * bin_m
    if len(offsets) == 0:
        offsets = np.array([float(np.median(u))])
    while True:
        near = np.argmin(np.abs(u[:, None] - offsets[None, :]), axis=1)
        counts = np.bincount(near, minlength=len(offsets))
        if len(offsets) == 1 or counts.min() >= min_row_apples:
            break
        offsets = np.delete(offsets, int(np.argmin(counts)))
    offsets = np.array([np.mean(u[near == r]) for r in range(len(offsets))])
    order = np.argsort(offsets)
    return offsets[order], np.argsort(order)[near]


def _pooled_direction(p: np.ndarray, near: np.ndarray, k: int) -> float:
    """Azimuth [deg, in [0, 180)] of the main axis of the within-row scatter pooled over rows (parallel-line fit)."""
    means = np.stack([p[near == r].mean(axis=0) for r in range(k)])
    q = p - means[near]
    _, vec = np.linalg.eigh(q.T @ q)
    dx, dy = vec[:, -1]
    return float(np.degrees(np.arctan2(dx, dy)) % 180.0)


def _with_gap_rows(number: np.ndarray, offsets: np.ndarray, ends: np.ndarray,
                   apples: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Add the rows the numbering skips (no fruit between fruit rows): each at the offset interpolated between its
    numbered neighbours, spanning the along-row extent common to them."""
    full = np.arange(number[0], number[-1] + 1)
    missing = np.setdiff1d(full, number)
    if not len(missing):
        return number, offsets, ends, apples
    hi = np.searchsorted(number, missing)
    w = (missing - number[hi - 1]) / (number[hi] - number[hi - 1])
    gap_off = offsets[hi - 1] + w * (offsets[hi] - offsets[hi - 1])
    gap_ends = np.stack([np.maximum(ends[hi - 1, 0], ends[hi, 0]), np.minimum(ends[hi - 1, 1], ends[hi, 1])], axis=1)
    order = np.argsort(np.concatenate([number, missing]), kind="stable")
    return (np.concatenate([number, missing])[order], np.concatenate([offsets, gap_off])[order],
            np.concatenate([ends, gap_ends])[order], np.concatenate([apples, np.zeros(len(missing), np.int64)])[order])


def infer_rows(xy: np.ndarray, *, expected_spacing_m: float, step_deg: float, bin_m: float, sigma_m: float,
               min_row_apples: int, corner: str = "south-west", gap_rows: bool = False) -> RowSet:
    """Rows through apple positions ``xy (N, 2)`` ENU [m] (see the module docstring for the method)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    if len(xy) < max(min_row_apples, 2):
        log.warning("rows: %d apples are too few to infer rows (need %d)", len(xy), max(min_row_apples, 2))
        return RowSet(np.zeros(0, np.int32), [], [], "inferred", {"reason": "too few apples"})
    centre = np.median(xy, axis=0)
    p = xy - centre
    opts = dict(expected_spacing_m=expected_spacing_m, bin_m=bin_m, sigma_m=sigma_m, min_row_apples=min_row_apples)
    coarse = row_direction(p, step_deg, expected_spacing_m)
    d, nrm = _axes(coarse)
    offsets, near = _row_offsets(p @ nrm, **opts)
    azimuth = _pooled_direction(p, near, len(offsets))
    if abs((azimuth - coarse + 90.0) % 180.0 - 90.0) > 2 * step_deg:
        azimuth = coarse  # the refinement jumped to another structure: keep the profile's answer
    d, nrm = _numbering_axes(azimuth, corner)
    azimuth = float(np.degrees(np.arctan2(d[0], d[1])) % 360.0)
    u, s = p @ nrm, p @ d
    offsets, near = _row_offsets(u, **opts)

    spacing = expected_spacing_m
    if len(offsets) > 1:
        gaps = np.diff(offsets)
        k = np.maximum(np.round(gaps / expected_spacing_m), 1.0)
        spacing = float(np.median(gaps / k))
    number = 1 + np.round((offsets - offsets[0]) / spacing).astype(np.int64)
    ends = np.array([[s[near == r].min(), s[near == r].max()] for r in range(len(offsets))])
    apples_per_row = np.bincount(near, minlength=len(offsets))
    if gap_rows:
        number, offsets, ends, apples_per_row = _with_gap_rows(number, offsets, ends, apples_per_row)
    lines = [centre + offsets[r] * nrm + ends[r][:, None] * d for r in range(len(offsets))]
    info = {"azimuth_deg": azimuth, "azimuth_profile_deg": coarse, "spacing_m": spacing,
            "offsets_m": offsets.tolist(), "apples_per_row": apples_per_row.tolist()}
    log.info("rows: %d rows inferred at azimuth %.2f deg, spacing %.2f m", len(offsets), azimuth, spacing)
    return RowSet(number.astype(np.int32), [f"row {int(i)}" for i in number], lines, "inferred", info)
