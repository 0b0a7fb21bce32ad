"""Stage branches: the semantic LiDAR map + refined poses -> branch capsules with clearance, hazards (paper 000).

The geometric baseline of paper 000: geometry tokens on the workspace-cropped map (adaptive cells, covariance
eigen-features, Morton order with a deterministic tie-break), branch-like tokens chained and split into
straight capsules with a median radius, and the signed clearance of each to the vehicle's swept volume along
the refined drive. With ``labeller: mixer`` the paper's learned token mixer (:mod:`stages.branches.labeller`)
decides which tokens are branch-like instead of the thresholds.
"""

from __future__ import annotations

import itertools
import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
from scipy.spatial import cKDTree

from schemas import branches as sb
from schemas.semantic import MapClass
from schemas.table import TableRef
from stages.branches import clearance as cl
from stages.branches.capsules import Capsules, fit_capsules
from stages.branches.config import BranchesConfig
from stages.branches.labeller import label_tokens
from stages.branches.morton import morton_order
from stages.branches.ply import write_capsules_ply
from stages.branches.tokens import Tokens, tokens
from stages.common.occupancy import GroundHeight
from stages.common.poses import Poses

log = logging.getLogger(__name__)

DIAMETER_BINS_MM = (6, 11, 21, 41, 95)
"""the paper's diameter bins 6-10, 11-20, 21-40, 41-94 mm as half-open edges [mm]"""
GROUND_CELL_M = 0.5
"""square of the local ground height (median of the ground points in it) [m], as the semantic stage's"""
CLOSEST = 10
"""closest approaches listed in the report"""


def select_mask(xyz: np.ndarray, cls: np.ndarray, centres: np.ndarray, config: BranchesConfig
                ) -> tuple[np.ndarray, np.ndarray, bool, GroundHeight | None]:
    """Mask ``(N,)`` of the map points the tokens are built from, the range [m] to the drive of those points,
    whether the wood labels were used, and the local ground height (None without ground points); the points
    are not ground and at least ``min_height_m`` above it, not fruit, not leaf when the semantic map has wood
    labels and ``use_wood_labels``, within ``workspace_m`` of the drive."""
    wood = config.use_wood_labels and bool((cls == MapClass.WOOD).any())
    ground = cls == MapClass.GROUND
    keep = ~ground & (cls != MapClass.FRUIT)
    if wood:
        keep &= cls != MapClass.LEAF
    floor = GroundHeight.from_ground(xyz[ground], GROUND_CELL_M, xyz[keep, :2]) if ground.any() else None
    if floor is not None:
        keep[keep] = floor.above(xyz[keep]) >= config.min_height_m
    p = xyz[keep]
    rng = cKDTree(centres).query(p, workers=-1)[0] if len(centres) else np.linalg.norm(p, axis=1)
    inside = rng <= config.workspace_m
    keep[keep] = inside
    return keep, rng[inside], wood, floor


def select_points(xyz: np.ndarray, cls: np.ndarray, centres: np.ndarray, config: BranchesConfig
                  ) -> tuple[np.ndarray, np.ndarray, bool, GroundHeight | None]:
    """The map points of :func:`select_mask`, their range [m] to the drive, whether the wood labels were used
    and the local ground height."""
    keep, rng, wood, floor = select_mask(xyz, cls, centres, config)
    return xyz[keep], rng, wood, floor


def map_tokens(points: np.ndarray, range_m: np.ndarray, config: BranchesConfig) -> Tokens:
    """The geometry tokens of ``points`` in Morton order (Eq. 4) with the range-then-coordinates tie-break."""
    tok = tokens(points, range_m, config.tokens)
    return tok.take(morton_order(tok.xyz, tok.range_m, config.morton_bits))


def capsules_with_clearance(tok: Tokens, points: np.ndarray, sw: cl.Sweep, floor: GroundHeight | None,
                            config: BranchesConfig, like: np.ndarray | None = None
                            ) -> tuple[Capsules, np.ndarray, np.ndarray, int]:
    """The kept capsules of the branch-like tokens ``like`` (None: the geometric thresholds), their clearance
    [m], closest-approach stamps [ns] and the number dropped as driven through: a fragment shorter than
    ``min_length_m`` or with fewer than ``min_tokens`` tokens is kept only within ``near_clearance_m``."""
    c = config.capsules
    caps = fit_capsules(tok, points, c, config.tokens, like)
    d, stamp = cl.clearance(caps.start, caps.end, caps.radius, sw, config.vehicle)
    supported = (caps.n_tokens >= c.min_tokens) & (caps.length >= c.min_length_m)
    # a low capsule reaching into the swept volume is one the vehicle drove over: ground clutter the cloth
    # filter left (on the calibration twin every map point inside the volume is true ground, 0.17-0.29 m above
    # the ground estimate), not wood
    top = np.maximum(floor.above(caps.start), floor.above(caps.end)) if floor is not None else np.full(len(d), np.inf)
    driven_through = (d <= -caps.radius - config.vehicle.margin_m) & (top < config.clutter_height_m)
    keep = (supported | (d < c.near_clearance_m)) & ~driven_through
    return caps.take(keep), d[keep], stamp[keep], int(driven_through.sum())


def branches(semantic_points: TableRef, poses_refined: pa.Table, *, config: BranchesConfig,
             workdir: Path | None = None) -> dict:
    """Branch capsules of the semantic LiDAR map.

    Inputs: ``semantic_points`` (lazy SEMANTIC_POINTS: the map in ENU with its labels), ``poses_refined``
    (camera-to-ENU per frame: the drive). Outputs: ``branch_capsules`` (CAPSULES), ``branches_report`` and, with
    a ``workdir`` (the engine gives one), the file ``capsules_ply`` (:mod:`stages.branches.ply`).
    """
    if semantic_points.num_rows == 0:
        return _with_ply(_without_lidar(config), workdir)
    t = semantic_points.read(columns=["x_m", "y_m", "z_m", "class_id"])
    xyz = np.stack([t.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")], 1).astype(np.float64)
    cls = t.column("class_id").to_numpy()
    poses = Poses.from_table(poses_refined)
    order = np.argsort(poses.stamp_ns, kind="stable")
    centres, stamps = poses.centre[order], poses.stamp_ns[order]
    keep, rng, wood, floor = select_mask(xyz, cls, centres, config)
    points = xyz[keep]
    tok = map_tokens(points, rng, config)
    tok, like_mask = label_tokens(tok, cls[keep], floor, centres, config)
    sw = cl.sweep(centres, stamps, config.vehicle)
    caps, d, stamp, driven = capsules_with_clearance(tok, points, sw, floor, config, like_mask)
    hazard = d < config.vehicle.hazard_clearance_m
    table = capsule_table(caps, d, stamp, hazard)
    like = int(like_mask.sum())
    report = _report(config, caps, d, stamp, hazard, {
        "map_points": int((cls != MapClass.GROUND).sum()), "used_points": len(points), "tokens": len(tok.xyz),
        "branch_like": like, "median_linearity": float(np.median(tok.linearity)) if len(tok.xyz) else 0.0,
        "wood_labels_used": wood, "driven_through": driven})
    log.info("branches: %d points -> %d tokens (%d branch-like) -> %d capsules, %d hazards", len(points),
             len(tok.xyz), like, len(caps.radius), int(hazard.sum()))
    return _with_ply({"branch_capsules": table, "branches_report": report}, workdir)


def _with_ply(out: dict, workdir: Path | None) -> dict:
    """``out`` and, with a ``workdir``, the capsules PLY of its ``branch_capsules``."""
    if workdir is None:
        return out
    t = out["branch_capsules"]
    col = lambda *names: np.stack([t.column(n).to_numpy() for n in names], 1) if t.num_rows else np.zeros((0, 3))
    path = write_capsules_ply(Path(workdir) / "capsules.ply", col("start_x_m", "start_y_m", "start_z_m"),
                              col("end_x_m", "end_y_m", "end_z_m"), t.column("radius_m").to_numpy(),
                              t.column("clearance_m").to_numpy())
    return {**out, "capsules_ply": path}


def capsule_table(caps: Capsules, d: np.ndarray, stamp: np.ndarray, hazard: np.ndarray) -> pa.Table:
    """The CAPSULES table of capsules ``caps`` with clearance ``d`` [m] and stamps [ns]."""
    cols = {"capsule_id": np.arange(len(caps.radius), dtype=np.int64)}
    for name, a in (("start", caps.start), ("end", caps.end)):
        cols.update({f"{name}_{ax}_m": a[:, i] for i, ax in enumerate("xyz")})
    cols.update(radius_m=caps.radius, length_m=caps.length, confidence=caps.confidence,
                uncertainty_m=caps.uncertainty, clearance_m=d, stamp_ns=stamp,
                n_tokens=caps.n_tokens.astype(np.int32), n_points=caps.n_points.astype(np.int32), hazard=hazard)
    return sb.CAPSULES.table(cols, where="branches branch_capsules")


def diameter_histogram(radius_m: np.ndarray) -> dict[str, int]:
    """Capsule counts per diameter bin of the paper, plus those below and above [mm]."""
    dmm = 2000.0 * np.asarray(radius_m)
    e = DIAMETER_BINS_MM
    out = {f"<{e[0]}": int((dmm < e[0]).sum())}
    out.update({f"{a}-{b - 1}": int(((dmm >= a) & (dmm < b)).sum()) for a, b in itertools.pairwise(e)})
    out[f">{e[-1] - 1}"] = int((dmm >= e[-1]).sum())
    return out


def _report(config: BranchesConfig, caps: Capsules, d: np.ndarray, stamp: np.ndarray, hazard: np.ndarray,
            tokens_note: dict | None, skipped: str | None = None) -> dict:
    mid = (caps.start + caps.end) / 2
    closest = np.lexsort((np.arange(len(d)), d))[:CLOSEST]
    v = config.vehicle
    return {"skipped": skipped, "tokens": tokens_note, "capsules": len(caps.radius), "hazards": int(hazard.sum()),
            "margin_m": v.margin_m, "hazard_clearance_m": v.hazard_clearance_m, "boxes": [b.name for b in v.boxes],
            "capsules_by_diameter_mm": diameter_histogram(caps.radius),
            "closest_approaches": [{"capsule_id": int(i), "clearance_m": float(d[i]), "radius_m": float(caps.radius[i]),
                                    "stamp_ns": int(stamp[i]), "x_m": float(mid[i, 0]), "y_m": float(mid[i, 1]),
                                    "z_m": float(mid[i, 2])} for i in closest]}


NO_LIDAR = "the branch capsules need the LiDAR map: this run has none (semantic_points is empty); branches made none"


def _without_lidar(config: BranchesConfig) -> dict:
    """Empty, valid outputs and the reason, for a camera-only recording."""
    log.warning(NO_LIDAR)
    caps = Capsules.empty()
    z = np.zeros(0)
    return {"branch_capsules": sb.CAPSULES.empty(),
            "branches_report": _report(config, caps, z, z.astype(np.int64), z.astype(bool), None, NO_LIDAR)}
