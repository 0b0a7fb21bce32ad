"""Small twin orchards for the learned branch mixer: training data (seeds >= 1000) and held-out evaluation.

Each twin is the ``tiny`` preset's row (five trees, both sides driven) recorded with the demo's 16-beam LiDAR
(the camera shrunk to 64 x 40 px: the map needs none of it). Its returns are moved into the world with the
twin's TRUE scan poses and built into a map as the semantic stage builds one (2 cm voxels, statistical outlier
filter, cloth-filter ground). The map's labels imitate what the semantic stage gives a twin run: a camera label
per point (the true class, a share ``CAMERA_CONFUSION`` of them replaced by another class at random, as the
colour segmenter confuses bark, leaf and fruit), then the LiDAR reflectance bands of the twin runs
(data/runs/calib.yaml) and the soil rule. The truth (per-return class, cylinders) stays in the twin's truth
folder: read for the training targets and the scores, never by the stage.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from schemas.semantic import SEMANTIC_POINTS, MapClass
from schemas.table import TableRef

log = logging.getLogger(__name__)

MIN_TRAINING_SEED = 1000
"""orchard seeds below this are the project's runs' (demo 0, calib 1, tiny 0): never trained on"""
CAMERA_CONFUSION = 0.3
"""share of the non-ground points whose camera label is replaced by another class [-] (the twin runs' colour
segmenter before the bands; calib mIoU 57 % without them)"""
REFLECTANCE = {"enabled": True, "wood": (0, 96), "leaf": (96, 65536), "fruit": (77, 128), "ground": (0, 72),
               "ground_max_height_m": 0.3}
"""the twin runs' reflectance bands (data/runs/calib.yaml, semantic.reflectance)"""


@dataclass(frozen=True)
class TwinMap:
    """One twin's labelled map (SEMANTIC_POINTS parquet), its true camera poses and its truth folder."""

    seed: int
    points: TableRef
    poses: pa.Table
    truth: Path


def _generate(seed: int, out: Path):
    """The tiny row with the demo LiDAR and a token camera, generated into ``out``; its ingested LiDAR table."""
    from sim import generate, preset
    from sim.params import CameraParams, LidarParams
    from stages.ingest import IngestConfig, ingest

    p = preset("tiny")
    p = p.model_copy(update={"lidar": LidarParams(channels=16, azimuth_samples=512),
                             "camera": CameraParams(width_px=64, height_px=40, fps=10.0)})
    res = generate(p, out, seed=seed, workers=1)
    lid = pa.concat_tables([c for name, c in ingest(sources=[res.bag], config=IngestConfig()) if name == "lidar"])
    return res.truth, lid


def world_returns(lid: pa.Table, truth: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Every return in the truth's ENU frame (true scan poses), its scan, index in the scan and intensity."""
    from schemas.ground_truth import read_truth
    from schemas.types import quat_to_matrix

    scans = read_truth(truth, "lidar_scans").to_pydict()
    sid = lid.column("scan_id").to_numpy().astype(np.int64)
    xyz = np.stack([lid.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1).astype(np.float64)
    R = quat_to_matrix(np.stack([scans[k] for k in ("qx", "qy", "qz", "qw")], 1))
    t = np.stack([scans[k] for k in ("x_m", "y_m", "z_m")], 1)
    world = np.einsum("nij,nj->ni", R[sid], xyz) + t[sid]
    starts = np.r_[0, np.flatnonzero(np.diff(sid)) + 1]
    point_index = np.arange(len(sid)) - np.repeat(starts, np.diff(np.r_[starts, len(sid)]))
    return world, sid, point_index, lid.column("intensity").to_numpy(), int(sid.max()) + 1


def camera_labels(true_cls: np.ndarray, ground: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Labels ``(M,)`` as a colour segmenter gives them: ground where the cloth filter says so; elsewhere the
    true class (true ground read as wood or leaf), a share ``CAMERA_CONFUSION`` replaced by another class."""
    fused = np.array([MapClass.WOOD, MapClass.LEAF, MapClass.FRUIT], np.int8)
    lab = np.where(true_cls == MapClass.GROUND, fused[rng.integers(0, 2, len(true_cls))], true_cls).astype(np.int8)
    flip = rng.random(len(lab)) < CAMERA_CONFUSION
    other = fused[rng.integers(0, 3, len(lab))]
    lab = np.where(flip, other, lab)
    return np.where(ground, np.int8(MapClass.GROUND), lab).astype(np.int8)


def build_map(seed: int, folder: Path) -> TwinMap:
    """Generate twin ``seed`` into ``folder`` and write its labelled map ``folder/points.parquet``."""
    from stages.common import ground as gr
    from stages.common import lidarmap as lm
    from stages.common.labels_eval import point_truth
    from stages.common.occupancy import GroundHeight
    from stages.semantic.config import ReflectanceConfig, SemanticConfig
    from stages.semantic.reflectance import apply_bands, representative_intensity

    folder = Path(folder)
    truth, lid = _generate(seed, folder / "twin")
    world, sid, pidx, inten, scans = world_returns(lid, truth)
    sem = SemanticConfig()
    m = lm.build_map(lm.ScanCloud(world, sid, pidx, scans, 0), sem.map.voxel_m, sem.map.sor_neighbours,
                     sem.map.sor_std_ratio)
    ground = gr.csf_ground(m.xyz, sem.ground)
    ids = pa.table({"scan_id": m.scan_id.astype(np.int32), "point_index": m.point_index.astype(np.int32)})
    true_cls = point_truth(ids, truth)[0].astype(np.int8)
    labels = camera_labels(true_cls, ground, np.random.default_rng(seed))
    floor = GroundHeight.from_ground(m.xyz[ground], 0.5, m.xyz[:, :2])
    height = floor.above(m.xyz)
    rep = representative_intensity(sid, inten, m.scan_id, m.point_index)
    cls = apply_bands(labels, rep, height, ReflectanceConfig(**REFLECTANCE))
    n = len(m.xyz)
    zi, zf = np.zeros(n, np.int32), np.zeros(n, np.float32)
    cols = {"x_m": m.xyz[:, 0], "y_m": m.xyz[:, 1], "z_m": m.xyz[:, 2], "class_id": cls, "logodds_wood": zf,
            "logodds_leaf": zf, "logodds_fruit": zf, "n_observations": zi, "n_raw": m.n_raw.astype(np.int32),
            "scan_id": ids.column("scan_id").to_numpy(), "point_index": ids.column("point_index").to_numpy()}
    cols.update({c: cls for c in SEMANTIC_POINTS.names if c.startswith("class_") and c != "class_id"})
    path = folder / "points.parquet"
    pq.write_table(SEMANTIC_POINTS.table(cols), path)
    (folder / "done.json").write_text(json.dumps({"seed": seed, "map_points": n}) + "\n")
    return open_map(seed, folder)


def open_map(seed: int, folder: Path) -> TwinMap:
    """The twin map already built in ``folder``."""
    from schemas.ground_truth import read_truth

    truth = Path(folder) / "twin" / "truth"
    return TwinMap(seed, TableRef(str(Path(folder) / "points.parquet"), SEMANTIC_POINTS),
                   read_truth(truth, "camera_poses"), truth)


def twin_map(seed: int, cache: Path) -> TwinMap:
    """Twin ``seed``'s map from ``cache/<seed>`` (built there when missing)."""
    folder = Path(cache) / f"branch_twin_{seed}"
    if (folder / "done.json").is_file():
        return open_map(seed, folder)
    if folder.exists():
        import shutil

        shutil.rmtree(folder)
    log.info("branch twin %d: generating into %s", seed, folder)
    return build_map(seed, folder)


@dataclass(frozen=True)
class TokenSet:
    """One twin's Morton-ordered tokens as the mixer sees them: ``feats (T, F)``, Eq. 5 ``score (T,)``,
    ``conf (T,)``; and their truth: ``wood (T,)`` 1 where most of the token's points are true wood (trunk or
    branch returns), ``radius_m (T,)`` the radius of the cylinder most of them lie on (NaN for other tokens),
    ``offset_m (T, 3)`` from the token's centre to the nearest point of that cylinder's axis (NaN likewise)."""

    seed: int
    feats: np.ndarray
    score: np.ndarray
    conf: np.ndarray
    wood: np.ndarray
    radius_m: np.ndarray
    offset_m: np.ndarray


def token_set(tm: TwinMap, config) -> TokenSet:
    """The tokens the branches stage builds on twin map ``tm`` with ``config`` (a BranchesConfig), their mixer
    inputs and their truth targets."""
    from schemas.ground_truth import read_truth
    from stages.branches.mixer_features import token_features
    from stages.branches.scale_order import scale_score
    from stages.branches.stage import map_tokens, select_mask
    from stages.common.labels_eval import point_truth
    from stages.common.poses import Poses

    t = tm.points.read(columns=["x_m", "y_m", "z_m", "class_id", "scan_id", "point_index"])
    xyz = np.stack([t.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")], 1).astype(np.float64)
    cls = t.column("class_id").to_numpy()
    poses = Poses.from_table(tm.poses)
    centres = poses.centre[np.argsort(poses.stamp_ns, kind="stable")]
    keep, rng, _, floor = select_mask(xyz, cls, centres, config)
    tok = map_tokens(xyz[keep], rng, config)
    true_cls, obj = point_truth(t.filter(pa.array(keep)), tm.truth)
    T = len(tok.xyz)
    n = np.maximum(np.bincount(tok.point_token, minlength=T), 1)
    is_wood = true_cls == MapClass.WOOD
    wood = np.bincount(tok.point_token, weights=is_wood, minlength=T) / n >= 0.5
    b = read_truth(tm.truth, "branches")
    row_of = {int(k): i for i, k in enumerate(b.column("branch_id").to_pylist())}
    p0 = np.stack([b.column(f"start_{a}_m").to_numpy() for a in "xyz"], 1)
    p1 = np.stack([b.column(f"end_{a}_m").to_numpy() for a in "xyz"], 1)
    rb = (b.column("radius_start_m").to_numpy() + b.column("radius_end_m").to_numpy()) / 2
    # the cylinder of a token: the most common object among its wood points
    key = tok.point_token[is_wood] * (int(obj.max()) + 2) + obj[is_wood] + 1
    uk, cnt = np.unique(key, return_counts=True)
    tk_, ob = uk // (int(obj.max()) + 2), uk % (int(obj.max()) + 2) - 1
    order = np.lexsort((-cnt, tk_))
    first = order[np.r_[True, tk_[order][1:] != tk_[order][:-1]]] if len(order) else order
    row = np.full(T, -1)
    row[tk_[first]] = [row_of.get(int(o), -1) for o in ob[first]]
    row[~wood] = -1
    has = row >= 0
    radius = np.full(T, np.nan)
    radius[has] = rb[row[has]]
    offset = np.full((T, 3), np.nan)
    a, d = p0[row[has]], p1[row[has]] - p0[row[has]]
    u = np.clip(np.einsum("ij,ij->i", tok.xyz[has] - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1)
    offset[has] = a + u[:, None] * d - tok.xyz[has]
    conf = np.minimum(tok.confidence, 1.0)
    return TokenSet(tm.seed, token_features(tok, floor, cls[keep], centres),
                    scale_score(tok.radius_m, tok.linearity, tok.range_m, conf, config.scale_order),
                    conf.astype(np.float32), wood.astype(np.float32), radius, offset)
