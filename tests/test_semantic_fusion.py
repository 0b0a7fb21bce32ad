"""Semantic fusion (paper 004 Eq. 5-14) on small worlds with known truth, and its independence of frame order
and partitioning (a Hypothesis property)."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.semantic import UNLABELLED, MapClass
from schemas.types import Intrinsics
from stages.semantic.config import FusionConfig
from stages.semantic.consistency import grid_refine, knn_smooth
from stages.semantic.fusion import (
    ColumnIndex,
    Steps,
    accumulate,
    argmax_labels,
    frame_evidence,
    quantised_logodds,
    reduce,
    view,
)
from stages.semantic.masks import Masks

K = Intrinsics(fx=100.0, fy=100.0, cx=50.0, cy=40.0, width=100, height=80)
# camera at the origin looking north (ENU y): optical x = east, y = down, z = north
R_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
CFG = FusionConfig()


def _masks(cls: int, conf: float = 0.9) -> Masks:
    return Masks(np.full((K.height, K.width), cls, np.int8), np.full((K.height, K.width), conf, np.float32))


def _fuse(xyz: np.ndarray, masks: Masks, boxes: np.ndarray, scores: np.ndarray, steps: Steps) -> np.ndarray:
    index = ColumnIndex.build(xyz, 1.0)
    v = view(index, K, R_NORTH, np.zeros(3), CFG, steps.depth_check)
    i, c, inc = frame_evidence(v, masks, boxes, scores, K, CFG, steps)
    L, _ = reduce([accumulate([v.idx], [(v.idx[i], c, inc)], 1)], len(xyz))
    return L


def test_projection_keeps_points_in_front_and_inside_the_image():
    # a point behind the camera (north < 0) and one far outside the 100 x 80 px image get nothing
    xyz = np.array([[0.0, 2.0, 0.0], [0.0, -2.0, 0.0], [5.0, 1.0, 0.0]])
    L = _fuse(xyz, _masks(MapClass.LEAF), np.zeros((0, 4)), np.zeros(0), Steps(False, False))
    assert L[0, 1] == quantised_logodds(np.array([0.9]), CFG)[0]
    assert not L[1:].any()


def test_depth_check_hides_points_behind_a_nearer_one():
    # two points on one ray: the far one is 1 m behind, beyond the 0.08 m tolerance
    xyz = np.array([[0.0, 2.0, 0.0], [0.0, 3.0, 0.0]])
    seen = _fuse(xyz, _masks(MapClass.LEAF), np.zeros((0, 4)), np.zeros(0), Steps(False, False))
    hidden = _fuse(xyz, _masks(MapClass.LEAF), np.zeros((0, 4)), np.zeros(0), Steps(True, False))
    assert seen[1, 1] > 0 and hidden[1, 1] == 0 and hidden[0, 1] == seen[0, 1]


def test_box_constraint_keeps_fruit_evidence_near_the_box_depth():
    # a fruit at 2 m (five points round the box centre) and a background point 1 m behind it, 1 px off axis so
    # the depth check does not hide it: Z_center = 2 m, D3D = max(W3D, 0.5) = 0.5 m, so the background point
    # (|dZ| = 1 > 0.25) loses the box's fruit evidence only with the constraint
    fruit = np.array([[0.0, 2.0, 0.0], [0.02, 2.0, 0.0], [-0.02, 2.0, 0.0], [0.0, 2.0, 0.02], [0.0, 2.0, -0.02]])
    xyz = np.vstack([fruit, [[0.3, 3.0, 0.0]]])
    box = np.array([[30.0, 20.0, 70.0, 60.0]])  # 40 px at 2 m: W3D = 0.8 m, so the point at x = 0.3 is inside
    free = _fuse(xyz, _masks(MapClass.FRUIT), box, np.array([0.8]), Steps(True, False))
    gated = _fuse(xyz, _masks(MapClass.FRUIT), box, np.array([0.8]), Steps(True, True))
    inc = quantised_logodds(np.array([0.8]), CFG)[0]
    assert (free[:, 2] == inc).all()
    assert (gated[:5, 2] == inc).all() and gated[5, 2] == 0


def test_confidence_is_clamped_before_the_log_odds():
    q = quantised_logodds(np.array([0.1, 0.55, 0.99, 0.95]), CFG)
    assert q[0] == q[1] and q[2] == q[3]
    assert abs(q[3] * CFG.logodds_quantum - np.log(0.95 / 0.05)) <= CFG.logodds_quantum


def test_grid_refinement_labels_a_dominated_column_and_keeps_a_mixed_one():
    # column A: 9 leaf + 1 fruit (share 0.9 >= gamma 0.9) -> all leaf; column B: 5 leaf + 5 wood stays
    xy_a = np.c_[np.full(10, 0.5), np.full(10, 0.5), np.arange(10) * 0.1]
    xy_b = np.c_[np.full(10, 1.5), np.full(10, 0.5), np.arange(10) * 0.1]
    labels = np.r_[[MapClass.LEAF] * 9 + [MapClass.FRUIT], [MapClass.LEAF] * 5 + [MapClass.WOOD] * 5].astype(np.int8)
    out = grid_refine(np.vstack([xy_a, xy_b]), labels, (1.0,), 0.9, only_unlabelled=False)
    assert (out[:10] == MapClass.LEAF).all() and (out[10:] == labels[10:]).all()
    only = grid_refine(np.vstack([xy_a, xy_b]), np.r_[labels[:9], UNLABELLED, labels[10:]].astype(np.int8), (1.0,),
                       0.9, only_unlabelled=True)
    assert only[9] == MapClass.LEAF


def test_knn_smoothing_flips_an_isolated_label_only_above_the_majority():
    rng = np.random.default_rng(0)
    xyz = rng.normal(0, 0.05, (200, 3))
    labels = np.full(200, MapClass.LEAF, np.int8)
    labels[0] = MapClass.FRUIT
    out = knn_smooth(xyz, labels, k=10, majority=0.6)
    assert out[0] == MapClass.LEAF and (out[1:] == MapClass.LEAF).all()
    # a 50/50 neighbourhood (two interleaved classes) does not exceed 60 %: nothing changes
    half = np.where(np.arange(200) % 2 == 0, MapClass.LEAF, MapClass.WOOD).astype(np.int8)
    line = np.c_[np.arange(200) * 0.01, np.zeros(200), np.zeros(200)]
    assert (knn_smooth(line, half, k=10, majority=0.6) == half).all()


def _random_frames(seed: int, n_frames: int):
    """A cloud in front of cameras along a row, random masks and boxes per frame: ``(xyz, per-frame evidence)``."""
    rng = np.random.default_rng(seed)
    xyz = np.c_[rng.uniform(-1, 4, 400), rng.uniform(1.5, 3.0, 400), rng.uniform(-0.6, 0.6, 400)]
    index = ColumnIndex.build(xyz, 1.0)
    out = []
    for f in range(n_frames):
        centre = np.array([f * 0.3, 0.0, 0.0])
        masks = Masks(rng.integers(0, 4, (K.height, K.width)).astype(np.int8),
                      rng.uniform(0.3, 1.0, (K.height, K.width)).astype(np.float32))
        x1 = rng.uniform(0, 80, 3)
        y1 = rng.uniform(0, 60, 3)
        boxes = np.c_[x1, y1, x1 + rng.uniform(5, 20, 3), y1 + rng.uniform(5, 20, 3)]
        v = view(index, K, R_NORTH, centre, CFG, True)
        i, c, inc = frame_evidence(v, masks, boxes, rng.uniform(0.3, 1.0, 3), K, CFG, Steps())
        out.append((v.idx, (v.idx[i], c, inc)))
    return xyz, out


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 16), order_seed=st.integers(0, 2 ** 16),
       cuts=st.lists(st.integers(0, 12), max_size=4))
def test_labels_depend_neither_on_frame_order_nor_on_partitioning(seed, order_seed, cuts):
    xyz, frames = _random_frames(seed, 12)
    L0, n0 = reduce([accumulate([f[0] for f in frames], [f[1] for f in frames], len(frames))], len(xyz))
    perm = np.random.default_rng(order_seed).permutation(len(frames))
    bounds = [0, *sorted(set(cuts)), len(frames)]
    parts = [accumulate([frames[k][0] for k in perm[a:b]], [frames[k][1] for k in perm[a:b]], b - a)
             for a, b in itertools.pairwise(bounds)]
    L1, n1 = reduce(parts[::-1], len(xyz))
    assert (L0 == L1).all() and (n0 == n1).all()
    assert (argmax_labels(L0) == argmax_labels(L1)).all()


def _project_all(xyz: np.ndarray, R_wc: np.ndarray, centre: np.ndarray):
    """Eq. 5-6 in float64 for every point, no culling: the reference the stage's culled float32 view must match."""
    Xc = (xyz - centre) @ R_wc
    z = Xc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = K.fx * Xc[:, 0] / z + K.cx, K.fy * Xc[:, 1] / z + K.cy
    ok = (z > 0) & (z <= CFG.max_depth_m) & (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height)
    return ok, u, v


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16), yaw=st.floats(-np.pi, np.pi), pitch=st.floats(-0.4, 0.4),
       cell=st.sampled_from([0.3, 0.5, 1.0]))
def test_the_culled_float32_view_keeps_every_point_a_full_projection_sees(seed, yaw, pitch, cell):
    # any heading and a tilted camera, map 100 m from the ENU origin; the culling only skips columns outside the
    # frustum's XY shadow, so the points in the image are those of a float64 projection of the whole map. Float32
    # coordinates (relative to the map's corner, under 12 m here) carry ~12 m * 6e-8 = 7e-7 m of rounding, so u,v
    # differ by under fx * 7e-7 / z_min(0.05 m) ~ 1.4e-3 px; points that close to the image's edge may differ
    rng = np.random.default_rng(seed)
    centre = np.array([100.0, 50.0, 1.0])
    xyz = centre + np.c_[rng.uniform(-6, 6, 3000), rng.uniform(-6, 6, 3000), rng.uniform(-1.5, 1.5, 3000)]
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    fwd = np.array([cy * cp, sy * cp, sp])
    right = np.array([sy, -cy, 0.0])
    R_wc = np.stack([right, np.cross(fwd, right), fwd], 1)  # columns: optical x, y (down), z in ENU
    ok, u, v = _project_all(xyz, R_wc, centre)
    edge = ok & ((np.minimum(u, K.width - u) < 2e-3) | (np.minimum(v, K.height - v) < 2e-3))
    got = view(ColumnIndex.build(xyz, cell), K, R_wc, centre, CFG, False)
    want = np.flatnonzero(ok & ~edge)
    assert set(want) <= set(got.idx.tolist()) <= set(np.flatnonzero(ok).tolist())
    pos = np.searchsorted(np.sort(got.idx), want)
    srt = np.argsort(got.idx)
    assert np.allclose(got.uv[srt][pos], np.c_[u[want], v[want]], atol=2e-3)


def test_fruit_pixels_add_fruit_evidence_outside_boxes_only_when_asked():
    # one point on a fruit-coloured pixel and no detection: the paper's fusion gives it nothing, pixel_fruit
    # gives it the pixel's own log-odds (as a leaf pixel gives leaf)
    xyz = np.array([[0.0, 2.0, 0.0]])
    index = ColumnIndex.build(xyz, 1.0)
    for on in (False, True):
        cfg = FusionConfig(pixel_fruit=on)
        v = view(index, K, R_NORTH, np.zeros(3), cfg, True)
        i, c, inc = frame_evidence(v, _masks(MapClass.FRUIT, 0.8), np.zeros((0, 4)), np.zeros(0), K, cfg, Steps())
        L, _ = reduce([accumulate([v.idx], [(v.idx[i], c, inc)], 1)], 1)
        assert L[0, 2] == (quantised_logodds(np.array([0.8]), cfg)[0] if on else 0) and not L[0, :2].any()
