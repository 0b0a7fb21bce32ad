"""Evaluation of the branch capsules against the twin's branch cylinders (evaluation code: never called by the stage).

Truth: the twin's tapered cylinders (``branches`` truth table), moved into the run's ENU frame; a cylinder is
*observed* when at least ``MIN_OBSERVED_POINTS`` map points have it as their true object (trunk or branch
return). Centrelines are compared as points every ``STEP_M``; a distance below ``TOL_M`` plus the true radius
counts as on the branch: the twin's LiDAR has about 1 cm range noise and the map 2 cm voxels, so a centreline
fitted to a cylinder's returns lies within about 2σ + half a voxel = 30 mm of its surface, which is r from its
axis.

- *cylinder recall* per diameter bin (paper 000 Fig. 4a bins 6-10, 11-20, 21-40, 41-94 mm): a cylinder is found
  when at least half of its axis lies within ``r + TOL_M`` of a capsule centreline;
- *point recall* per bin: the share of the map's true wood points of the bin's cylinders that lie within
  ``r_capsule + TOL_M`` of a capsule axis (the paper's recall counts points);
- *centreline Chamfer* [mm]: the mean of the two directed mean nearest distances between the capsules'
  centrelines and the observed cylinders' axes, each distance capped at 150 mm (paper: 18.7 mm);
- *radius MAE* [mm]: each capsule matched to the cylinder nearest its midpoint (within ``r + TOL_M``), against
  that cylinder's radius at the capsule's projection on it;
- *clearance error* [mm]: over matched pairs where either clearance is within 0.5 m of the swept volume (paper),
  ``e = d_capsule - d_cylinder`` with both computed against the same swept volume (so the error is the
  perception's), ``d_cylinder`` the least clearance of the true wood the capsule covers (the cylinders' axis
  points within ``r + TOL_M`` of its centreline, on one cylinder or several of a branch); the *unsafe overestimation rate* is the share with ``e > m``; observed cylinders within
  0.5 m that no capsule matches are counted apart (a miss also overstates the free space).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
from scipy.spatial import cKDTree

from schemas.ground_truth import read_scene, read_truth
from schemas.semantic import MapClass
from stages.branches import clearance as cl
from stages.branches.config import VehicleConfig
from stages.common.frames import Origin, parse_origin, reframe
from stages.common.labels_eval import point_truth

STEP_M = 0.005
"""spacing of the centreline points compared [m]"""
TOL_M = 0.03
"""distance beyond the radius within which a centreline counts as on the branch [m] (derived above)"""
CHAMFER_CAP_M = 0.15
"""cap of each nearest distance in the Chamfer error [m] (paper: 150 mm)"""
NEAR_M = 0.5
"""clearance errors are scored where a clearance is within this of the volume [m] (paper: 0.5 m)"""
FOUND_COVERAGE = 0.5
"""a cylinder is found when this share of its axis is covered [-]"""
MIN_OBSERVED_POINTS = 5
"""map points of a cylinder for it to count as observed [-]"""
BINS_MM = ((6, 11), (11, 21), (21, 41), (41, 95))
"""the paper's diameter bins as half-open ranges [mm]"""


@dataclass(frozen=True)
class Cylinders:
    """Truth cylinders in the run's frame: ``start``/``end (B, 3)`` [m], ``r0``/``r1 (B,)`` [m], ``branch_id``,
    ``kind``."""

    start: np.ndarray
    end: np.ndarray
    r0: np.ndarray
    r1: np.ndarray
    branch_id: np.ndarray
    kind: np.ndarray

    @property
    def diameter_mm(self) -> np.ndarray:
        return 1000.0 * (self.r0 + self.r1)


def read_cylinders(truth: Path, run_origin: Origin) -> Cylinders:
    """The twin's branch cylinders in the run's ENU frame."""
    b = read_truth(truth, "branches")
    src = parse_origin(read_scene(truth)["origin"], "scene.json")
    xyz = lambda p: reframe(np.stack([b.column(f"{p}{a}_m").to_numpy() for a in "xyz"], 1), src, run_origin)
    return Cylinders(xyz("start_"), xyz("end_"), b.column("radius_start_m").to_numpy(),
                     b.column("radius_end_m").to_numpy(), b.column("branch_id").to_numpy(),
                     np.asarray(b.column("kind").to_pylist()))


def capsule_arrays(caps: pa.Table) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Start, end ``(C, 3)``, radius and clearance ``(C,)`` of a CAPSULES table."""
    g = lambda p: np.stack([caps.column(f"{p}{a}_m").to_numpy() for a in "xyz"], 1).reshape(-1, 3)
    return g("start_"), g("end_"), caps.column("radius_m").to_numpy(), caps.column("clearance_m").to_numpy()


def _samples(start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``STEP_M`` along segments, their segment and their fraction along it."""
    pts, seg = cl.centreline_samples(start, end, STEP_M)
    d = end - start
    t = np.einsum("ij,ij->i", pts - start[seg], d[seg]) / np.maximum(np.einsum("ij,ij->i", d, d)[seg], 1e-18)
    return pts, seg, t


def axis_coverage(start: np.ndarray, end: np.ndarray, r0: np.ndarray, r1: np.ndarray, cap_start: np.ndarray,
                  cap_end: np.ndarray) -> np.ndarray:
    """Share ``(B,)`` of each cylinder's axis (points every ``STEP_M``) that lies within its radius plus
    ``TOL_M`` of a capsule centreline."""
    if not len(cap_start):
        return np.zeros(len(start))
    tp, tseg, tt = _samples(start, end)
    tr = r0[tseg] + tt * (r1 - r0)[tseg]
    cp, _, _ = _samples(cap_start, cap_end)
    dist, _ = cKDTree(cp).query(tp, workers=-1)
    return np.bincount(tseg, weights=dist <= tr + TOL_M, minlength=len(start)) / np.bincount(tseg, minlength=len(start))


def observed(points: pa.Table, truth: Path, cyl: Cylinders) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per cylinder, its count of map points ``(B,)``; and the map's true wood points ``(W, 3)`` with their
    cylinder index ``(W,)``."""
    true, obj = point_truth(points, truth)
    wood = true == MapClass.WOOD
    index = {int(b): i for i, b in enumerate(cyl.branch_id)}
    which = np.array([index.get(int(o), -1) for o in obj[wood]], np.int64)
    xyz = np.stack([points.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)[wood]
    ok = which >= 0
    return np.bincount(which[ok], minlength=len(cyl.r0)), xyz[ok], which[ok]


def _bin_of(diameter_mm: np.ndarray) -> np.ndarray:
    out = np.full(len(diameter_mm), -1)
    for k, (a, b) in enumerate(BINS_MM):
        out[(diameter_mm >= a) & (diameter_mm < b)] = k
    return out


def _label(k: int) -> str:
    return f"{BINS_MM[k][0]}-{BINS_MM[k][1] - 1}"


def score(caps: pa.Table, points: pa.Table, truth: Path, run_origin: Origin, sweep: cl.Sweep,
          vehicle: VehicleConfig) -> dict:
    """The capsules of a run against its twin's cylinders; see the module docstring for every number."""
    cyl = read_cylinders(truth, run_origin)
    n_obs, wood_xyz, wood_cyl = observed(points, truth, cyl)
    seen = n_obs >= MIN_OBSERVED_POINTS
    s, e, r, d = capsule_arrays(caps)
    bins = _bin_of(cyl.diameter_mm)
    tp, tseg, _ = _samples(cyl.start, cyl.end)
    out: dict = {"capsules": len(r), "cylinders": len(cyl.r0), "observed_cylinders": int(seen.sum())}
    if not len(r):
        return out | {"recall_by_diameter": {}, "note": "no capsules"}
    cp, cseg, _ = _samples(s, e)
    ctree = cKDTree(cp)
    found = axis_coverage(cyl.start, cyl.end, cyl.r0, cyl.r1, s, e) >= FOUND_COVERAGE
    dw, nw = ctree.query(wood_xyz, workers=-1) if len(wood_xyz) else (np.zeros(0), np.zeros(0, int))
    on = dw <= r[cseg[nw]] + TOL_M
    out["recall_by_diameter"] = {_label(k): {
        "cylinders": int((bins == k).sum()), "observed": int(((bins == k) & seen).sum()),
        "recall_all_pct": _pct(found[bins == k]), "recall_observed_pct": _pct(found[(bins == k) & seen]),
        "point_recall_pct": _pct(on[bins[wood_cyl] == k])} for k in range(len(BINS_MM))}
    out["chamfer_mm"] = _chamfer(cp, tp[seen[tseg]])
    out |= _radius_and_clearance(s, e, r, d, cp, cseg, cyl, seen, sweep, vehicle)
    return out


def _pct(mask: np.ndarray) -> float | None:
    return float(100.0 * mask.mean()) if len(mask) else None


def _chamfer(a: np.ndarray, b: np.ndarray) -> float | None:
    if not len(a) or not len(b):
        return None
    ab = np.minimum(cKDTree(b).query(a, workers=-1)[0], CHAMFER_CAP_M).mean()
    ba = np.minimum(cKDTree(a).query(b, workers=-1)[0], CHAMFER_CAP_M).mean()
    return float(500.0 * (ab + ba))


def covered_clearance(cap_samples: np.ndarray, cap_seg: np.ndarray, n_caps: int, cyl: Cylinders,
                      sweep: cl.Sweep, vehicle: VehicleConfig) -> np.ndarray:
    """Per capsule ``(C,)``, the true clearance [m] of the wood it covers (inf: none): the least Eq. 6 clearance
    of the cylinders' axis points (every ``STEP_M``, with their radius) that lie within their radius plus
    ``TOL_M`` of the capsule's centreline (``cap_samples``, each of capsule ``cap_seg``). A capsule is compared
    with the stretch of wood it stands for, which may run over several cylinders of a branch; a cylinder's
    closest approach on a stretch no capsule covers is a miss, counted apart."""
    tp, tseg, tt = _samples(cyl.start, cyl.end)
    tr = cyl.r0[tseg] + tt * (cyl.r1 - cyl.r0)[tseg]
    dist, nearest = cKDTree(cap_samples).query(tp, workers=-1)
    on = dist <= tr + TOL_M
    vol, _ = cl.volume_distance(tp[on], sweep, vehicle)
    out = np.full(n_caps, np.inf)
    np.minimum.at(out, cap_seg[nearest[on]], vol - tr[on] - vehicle.margin_m)
    return out


def _radius_and_clearance(s, e, r, d, cp: np.ndarray, cseg: np.ndarray, cyl: Cylinders, seen: np.ndarray,
                          sweep: cl.Sweep, vehicle: VehicleConfig) -> dict:
    """Radius MAE of matched capsules and the clearance errors of matched pairs near the volume; ``cp``, ``cseg``:
    the capsules' centreline samples and their capsule (:func:`_samples`)."""
    mid = (s + e) / 2
    tp, tseg, tt = _samples(cyl.start, cyl.end)
    dist, k = cKDTree(tp).query(mid, workers=-1)
    j = tseg[k]
    r_true = cyl.r0[j] + tt[k] * (cyl.r1 - cyl.r0)[j]
    match = dist <= r_true + TOL_M
    err_r = np.abs(r - r_true)[match]
    d_cyl, _ = cl.clearance(cyl.start, cyl.end, (cyl.r0 + cyl.r1) / 2, sweep, vehicle)
    d_part = covered_clearance(cp, cseg, len(d), cyl, sweep, vehicle)
    pair = np.isfinite(d_part) & ((d <= NEAR_M) | (d_part <= NEAR_M))
    ec = (d - d_part)[pair]
    near_seen = seen & (d_cyl <= NEAR_M)
    missed = near_seen & ~np.isin(np.arange(len(seen)), j[match])
    bins = _bin_of(2000.0 * r_true[match])
    return {
        "precision_pct": _pct(match),
        "radius_mae_mm": float(1000 * err_r.mean()) if len(err_r) else None,
        "radius_bias_mm": float(1000 * (r - r_true)[match].mean()) if match.any() else None,
        "radius_mae_by_diameter_mm": {_label(b): float(1000 * err_r[bins == b].mean()) if (bins == b).any() else None
                                      for b in range(len(BINS_MM))},
        "clearance_pairs": int(pair.sum()),
        "clearance_mae_mm": float(1000 * np.abs(ec).mean()) if len(ec) else None,
        "clearance_bias_mm": float(1000 * ec.mean()) if len(ec) else None,
        "clearance_p95_mm": float(1000 * np.percentile(np.abs(ec), 95)) if len(ec) else None,
        "unsafe_overestimation_pct": _pct(ec > vehicle.margin_m),
        "near_observed_cylinders": int(near_seen.sum()),
        "near_observed_missed": int(missed.sum()),
    }
