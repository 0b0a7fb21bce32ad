"""Across dates on a small world with known answers: a row of fruit clusters seen on two dates.

Date B's map is date A's apples moved by a block yaw and shift (a GNSS disagreement), plus a smooth drift
along the row (each date's pose drift), plus independent noise; some apples dropped, some new, every radius
grown by the same amount. The comparison must re-identify every surviving apple and call the dropped ones
gone and the new ones new, and must not call anything gone where date B's drive never looked.
"""

from __future__ import annotations

import numpy as np
import pytest

from schemas.types import Intrinsics
from stages.changes import ChangesConfig, DateMap, apple_changes
from stages.changes.align import align
from stages.changes.config import AlignConfig
from stages.common.frames import RunFrames

K = Intrinsics(fx=400.0, fy=400.0, cx=256.0, cy=160.0, width=512, height=320)
FRAMES = RunFrames((-28.5, -50.9, 900.0), 32722)
NOISE_M = 0.005
"""per-axis scatter of one landmark on one date [m]"""
SPACING_M = 0.08
"""centre distance of touching apples in a cluster (two radii of 40 mm) [m]"""
GROWTH_MM = 3.0


def _row(rng) -> np.ndarray:
    """Clusters of three touching apples every 0.5 m along a 30 m row (x east), 1-2 m up, on the plane y = 0."""
    centres = np.c_[np.arange(0.0, 30.0, 0.5), np.zeros(60), rng.uniform(1.0, 2.0, 60)]
    offsets = SPACING_M * np.array([[0, 0, 0], [1, 0, 0], [0.5, 0, np.sqrt(3) / 2]])
    return (centres[:, None, :] + offsets[None]).reshape(-1, 3)


def _drive(x_from: float, x_to: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera poses 1.5 m south of the row looking north (optical z = +y, x = +x, y = -z), every 0.2 m."""
    xs = np.arange(x_from, x_to, 0.2)
    R = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # columns: optical x, y, z in ENU
    return np.repeat(R[None], len(xs), 0), np.c_[xs, np.full(len(xs), -1.5), np.full(len(xs), 1.5)]


def _date_map(xyz, radius, ids, drive) -> DateMap:
    n = len(xyz)
    return DateMap(ids, xyz, radius, np.full(n, 1.0), np.full(n, -1), np.full(n, -1), *drive, K)


def _world(seed: int, yaw_deg: float, shift, drift_m: float, b_drive=(0.0, 30.0)):
    rng = np.random.default_rng(seed)
    truth = _row(rng)
    n = len(truth)
    radius = rng.uniform(35.0, 45.0, n)
    dropped = rng.random(n) < 0.05
    new = _row(rng)[:: 9][:10] + np.array([0.0, 0.3, 0.0])  # new apples 0.3 m behind the row's plane
    a = truth + rng.normal(0, NOISE_M, truth.shape)
    keep = np.flatnonzero(~dropped)
    b_true = np.vstack([truth[keep], new])
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    drift = drift_m * np.c_[np.sin(b_true[:, 0] / 5.0), np.cos(b_true[:, 0] / 7.0), np.zeros(len(b_true))]
    centre = b_true.mean(0)
    b = (b_true - centre) @ Rz.T + centre + np.asarray(shift) + drift + rng.normal(0, NOISE_M, b_true.shape)
    b_radius = np.r_[radius[keep] + GROWTH_MM, rng.uniform(20.0, 25.0, len(new))]
    mapped = (b_true[:, 0] >= b_drive[0]) & (b_true[:, 0] < b_drive[1])  # date B maps only what it drove past
    keep, n_new = keep[mapped[: len(keep)]], int(mapped[len(keep):].sum())
    b, b_radius = b[mapped], b_radius[mapped]
    A = _date_map(a, radius, np.arange(n), _drive(-1.0, 31.0))
    R_b, c_b = _drive(*b_drive)  # date B's drive lives in date B's frame, moved like its map
    c_b = (c_b - centre) @ Rz.T + centre + np.asarray(shift)
    B = _date_map(b, b_radius, 1000 + np.arange(len(b)), (np.einsum("ij,fjk->fik", Rz, R_b), c_b))
    return A, B, keep, dropped, n_new


def _status(changes) -> np.ndarray:
    return np.asarray(changes.table.column("status").to_pylist(), object)


@pytest.mark.parametrize("yaw_deg, shift, drift_m", [(0.0, (0.0, 0.0, 0.0), 0.0), (0.4, (0.25, -0.2, 0.05), 0.04)])
def test_every_surviving_apple_is_re_identified_and_the_rest_are_gone_or_new(yaw_deg, shift, drift_m):
    A, B, keep, dropped, n_new = _world(1, yaw_deg, shift, drift_m)
    ch = apple_changes(A, B, FRAMES, ChangesConfig())
    st = _status(ch)
    t = ch.table
    ida, idb = t.column("apple_id_a").to_numpy(), t.column("apple_id_b").to_numpy()
    # the drift is smooth over 5-7 m and the block fit + local field remove it; what is left is the two dates'
    # independent noise, sqrt(2) * 5 mm per axis, far below half the 80 mm spacing: every pair must be right
    m = st == "matched"
    assert np.array_equal(np.sort(ida[m]), keep)
    assert np.array_equal(idb[m] - 1000, np.searchsorted(keep, ida[m]))
    assert np.array_equal(np.sort(ida[st == "gone"]), np.flatnonzero(dropped))
    assert (st == "new").sum() == n_new
    growth = t.column("growth_mm").to_numpy()[m]
    assert np.allclose(growth, GROWTH_MM)
    # residual distance: 3-D norm of a difference of two 5 mm-per-axis noises, sd sqrt(2) * 5 mm per axis; its
    # median is about sqrt(2) * 5 * 1.54 = 11 mm (chi with 3 dof); 20 mm leaves room for the fit's own error
    assert np.median(t.column("distance_m").to_numpy()[m]) < 0.02


def test_the_block_fit_recovers_the_gnss_disagreement():
    A, B, keep, *_ = _world(2, 0.4, (0.25, -0.2, 0.05), 0.0)
    al = align(A.xyz, B.xyz, AlignConfig())
    # the B map is (truth - c) Rz + c + shift; with no drift the fit must undo it within the noise's effect on
    # a fit over ~170 pairs: 5 mm / sqrt(170) ~ 0.4 mm in translation; 2 mm allows the prior's pull (sigma
    # 0.5 m, 1 deg, against ~170 pairs of ~4 mm scatter: a relative pull below 1e-4)
    assert np.degrees(al.yaw_rad) == pytest.approx(-0.4, abs=0.01)
    moved_kept = al.moved[: len(keep)]
    assert np.median(np.linalg.norm(moved_kept - A.xyz[keep], axis=1)) < 0.015


def test_apples_where_date_b_never_drove_are_unseen_not_gone():
    A, B, _keep, _dropped, _ = _world(3, 0.0, (0.0, 0.0, 0.0), 0.0, b_drive=(0.0, 15.0))
    ch = apple_changes(A, B, FRAMES, ChangesConfig())
    st = _status(ch)
    x = ch.table.column("x_m").to_numpy()
    ida = ch.table.column("apple_id_a").to_numpy()
    # the camera at x sees |dx| <= z * (W/2) / fx = 1.5 * 256 / 400 = 0.96 m to each side; 5 frames at 0.2 m
    # need the apple within ~0.56 m of the drive's end: beyond 15.6 m nothing of date B saw the place
    far = (x > 15.7) & (ida >= 0)
    assert far.any()
    assert set(st[far]) == {"unseen_on_b"}
    assert not np.any((st == "gone") & (x > 15.7))


def test_two_neighbouring_apples_are_never_both_matched_to_one():
    A, B, *_ = _world(4, 0.2, (0.1, 0.1, 0.0), 0.03)
    ch = apple_changes(A, B, FRAMES, ChangesConfig())
    idb = ch.table.column("apple_id_b").to_numpy()
    ida = ch.table.column("apple_id_a").to_numpy()
    assert len(np.unique(idb[idb >= 0])) == int((idb >= 0).sum())
    assert len(np.unique(ida[ida >= 0])) == int((ida >= 0).sum())


def test_the_command_names_a_missing_run_or_a_run_compared_with_itself_in_one_line(tmp_path, capsys):
    from pipeline.cli import main

    (tmp_path / "data" / "runs").mkdir(parents=True)
    (tmp_path / "data" / "runs" / "first.yaml").write_text("ingest:\n  source:\n    kind: synthetic\n")
    assert main(["changes", "first", "first", "--root", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "both 'first'" in err[0]
    assert main(["changes", "first", "later", "--root", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no georef.georef" in err[0] and "first" in err[0]


def _isolated(offsets_b: dict[int, tuple[float, float, float]], n: int = 30):
    """``n`` apples 0.5 m apart on date A, the same on date B (3 mm more radius) but for the moved ones."""
    a = np.c_[np.arange(n) * 0.5, np.zeros(n), np.full(n, 1.5)]
    b = a.copy()
    for k, off in offsets_b.items():
        b[k] += off
    r = np.full(n, 40.0)
    return a, b, r, r + GROWTH_MM


def _match(a, b, ra, rb, second):
    from stages.changes.config import MatchConfig
    from stages.changes.match import match

    cfg = MatchConfig(second_gate_sigmas=second)
    ones = lambda x: np.ones(len(x))
    return match(a, b, ra, rb, ones(a), ones(b), np.tile([0.0, 1.0], (len(a), 1)), cfg)


def test_the_second_pass_pairs_an_apple_that_one_date_placed_several_sigmas_off():
    # the other pairs coincide, so every axis sigma is min_position_sigma_m = 1 cm: the first pass reaches
    # 3.37 cm, the second 8 cm; apple 7 on date B lies 5 cm off (5 sigma, cost 25 < 64), apple 12 10 cm off
    a, b, ra, rb = _isolated({7: (0.03, 0.04, 0.0), 12: (0.0, 0.1, 0.0)})
    first = _match(a, b, ra, rb, None)
    assert 7 not in first.ia and 12 not in first.ia and len(first.ia) == 28
    both = _match(a, b, ra, rb, 8.0)
    pairs = dict(zip(both.ia.tolist(), both.ib.tolist()))
    assert pairs.get(7) == 7 and 12 not in pairs
    assert all(i == j for i, j in pairs.items())


def test_the_second_pass_never_takes_a_matched_apples_neighbour():
    # date A: P at 0 and X at 6 cm (X dropped on B); date B: P, and Y (new) at 13 cm. X's least-cost apple of
    # date B is P (6 cm), which is matched, so X and Y (7 cm apart, within 8 sigma) stay unmatched
    a, b, ra, rb = _isolated({})
    a = np.vstack([a, a[3] + [0.06, 0, 0]])
    b = np.vstack([b, b[3] + [0.13, 0, 0]])
    ra, rb = np.r_[ra, 40.0], np.r_[rb, 40.0 + GROWTH_MM]
    m = _match(a, b, ra, rb, 8.0)
    assert len(a) - 1 not in m.ia and len(b) - 1 not in m.ib
    assert len(m.ia) == len(a) - 1 and np.array_equal(m.ia, m.ib)
