"""The twin's planting plan as a grower keeps it: ``layout.csv``, one line per tree of the block.

Columns: ``row`` (1-based, the twin's row numbers), ``tree`` (1-based from the
row's first tree, ``index_in_row + 1``), ``x`` longitude and ``y`` latitude
[deg, WGS84] of the trunk base, and ``trunk_diameter_mm``, the trunk diameter
at ``TRUNK_HEIGHT_M`` above the ground (where growers measure it for the
trunk cross-sectional area), interpolated along the tapered trunk cylinder.
Every tree is listed, fruitless ones and the near-empty pollinator rows
included. The row form (``form="rows"``) has one line per row instead: ``row``,
the first and last tree's ``x_first``, ``y_first``, ``x_last``, ``y_last`` and
the number of ``trees`` (a grower's plan of a regular planting; the twin's
small planting jitter is then not in it). The pipeline never reads it by itself: a run config points
``yieldmap.rows.layout`` at it (``orchard sim-layout`` writes it).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

TRUNK_HEIGHT_M = 0.30
"""height above the trunk base of the trunk diameter [m] (30 cm, the usual TCSA height above the graft)"""


def trunk_diameters_mm(branches, tree_ids: np.ndarray, height_m: float = TRUNK_HEIGHT_M) -> np.ndarray:
    """Diameter [mm] at ``height_m`` above its base of each tree's trunk (NaN: a tree without a trunk cylinder)."""
    kind = np.asarray(branches.column("kind").to_pylist())
    tid = branches.column("tree_id").to_numpy()
    z0, z1 = branches.column("start_z_m").to_numpy(), branches.column("end_z_m").to_numpy()
    r0, r1 = branches.column("radius_start_m").to_numpy(), branches.column("radius_end_m").to_numpy()
    out = np.full(len(tree_ids), np.nan)
    for i, t in enumerate(tree_ids):
        k = np.flatnonzero((tid == t) & (kind == "trunk"))
        if not len(k):
            continue
        base = z0[k].min()
        seg = k[np.argmin(z0[k])]
        frac = np.clip((base + height_m - z0[seg]) / max(z1[seg] - z0[seg], 1e-9), 0.0, 1.0)
        out[i] = 2000.0 * (r0[seg] + frac * (r1[seg] - r0[seg]))
    return out


def write_planting_plan(truth: Path, out: Path, form: str = "trees") -> Path:
    """Write the twin's ``layout.csv`` (see the module docstring; ``form`` 'trees' or 'rows') from its truth
    folder ``truth``."""
    from schemas.ground_truth import read_scene, read_truth

    scene = read_scene(truth)
    o = scene["origin"]
    trees = read_truth(truth, "trees").sort_by([("row_id", "ascending"), ("index_in_row", "ascending")])
    xyz = np.stack([trees.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], axis=1)
    import pymap3d

    lat, lon, _ = pymap3d.enu2geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2], o["latitude_deg"], o["longitude_deg"],
                                       o["altitude_m"])
    trunk = trunk_diameters_mm(read_truth(truth, "branches"), trees.column("tree_id").to_numpy())
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if form == "rows":
        return _write_rows(out, trees.column("row_id").to_numpy(), lon, lat)
    with open(out, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["row", "tree", "x", "y", "trunk_diameter_mm"])
        for r, j, x, y, d in zip(trees.column("row_id").to_pylist(), trees.column("index_in_row").to_pylist(), lon,
                                 lat, trunk):
            w.writerow([r, j + 1, f"{x:.9f}", f"{y:.9f}", f"{d:.1f}"])
    return out


def _write_rows(out: Path, row: np.ndarray, lon: np.ndarray, lat: np.ndarray) -> Path:
    """One line per row: its first and last tree (rows sorted by tree along them) and its tree count."""
    with open(out, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["row", "x_first", "y_first", "x_last", "y_last", "trees"])
        for r in np.unique(row):
            k = np.flatnonzero(row == r)
            w.writerow([int(r), f"{lon[k[0]]:.9f}", f"{lat[k[0]]:.9f}", f"{lon[k[-1]]:.9f}", f"{lat[k[-1]]:.9f}",
                        len(k)])
    return out
