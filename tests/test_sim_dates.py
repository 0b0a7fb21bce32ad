"""One orchard recorded on two dates: stable apple ids, grown fruit, a thinner canopy, other noise, the drive reversed.

The second date uses its own recording seed, so the drive and every sensor's noise differ while the orchard
seed keeps the trees and the fruit. A same-seed rerun of either date is byte-identical.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from schemas.ground_truth import read_truth, truth_path
from sim import generate, preset, with_overrides, with_recording
from sim.dates import kept_share
from sim.orchard import build_orchard
from sim.world import build_world

SHORT = with_overrides(preset("tiny"), max_duration_s=2.0)
LATER = {"seed": 7, "days_after": 30.0, "start_at_far_end": True, "reverse_rows": True}


def _hashes(path: Path) -> dict[str, str]:
    files = [path] if path.is_file() else sorted(q for q in path.rglob("*") if q.is_file())
    return {str(f.relative_to(path.parent)): hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


@pytest.fixture(scope="module")
def dates(tmp_path_factory):
    base = tmp_path_factory.mktemp("sim-dates")
    first = generate(SHORT, base / "first", seed=0, workers=1)
    later = generate(with_recording(SHORT, **LATER), base / "later", seed=0, workers=1)
    again = generate(with_recording(SHORT, **LATER), base / "again", seed=0, workers=1)
    return first, later, again


def _by_id(truth: Path) -> dict[int, dict]:
    t = read_truth(truth, "apples").to_pydict()
    return {a: {k: t[k][i] for k in t} for i, a in enumerate(t["apple_id"])}


def test_apple_ids_stable_and_fruit_grown(dates):
    first, later, _ = dates
    a, b = _by_id(first.truth), _by_id(later.truth)
    rec = with_recording(SHORT, **LATER).recording
    # every apple of the later date is one of the first date's (drops only remove), a few have dropped
    assert set(b) <= set(a)
    assert len(b) < len(a)
    grow_mm = 0.5 * rec.growth_mm_per_day * rec.days_after  # radius = half the diameter's growth
    for i, row in b.items():
        assert row["tree_id"] == a[i]["tree_id"] and row["cluster_id"] == a[i]["cluster_id"]
        assert np.allclose([row[k] for k in ("x_m", "y_m", "z_m")], [a[i][k] for k in ("x_m", "y_m", "z_m")])
        assert row["radius_mm"] == pytest.approx(a[i]["radius_mm"] + grow_mm, abs=1e-9)
        assert row["mass_kg"] > a[i]["mass_kg"]


def test_drop_and_leaf_loss_follow_the_daily_rates():
    rec = with_recording(SHORT, **LATER)
    o0, o1 = build_orchard(SHORT, 0), build_orchard(rec, 0)
    for n0, n1, rate in ((o0.apples.n, o1.apples.n, rec.recording.drop_per_day),
                         (len(o0.leaves.tree), len(o1.leaves.tree), rec.recording.leaf_loss_per_day)):
        p = kept_share(rate, rec.recording.days_after)
        # each object is kept independently with probability p: the count is binomial, within 4 sigma
        assert abs(n1 - n0 * p) <= 4 * np.sqrt(n0 * p * (1 - p)) + 1
    # the leaves kept are a subset of the first date's (same centres)
    kept = {tuple(c) for c in np.round(o1.leaves.centre, 9)}
    assert kept <= {tuple(c) for c in np.round(o0.leaves.centre, 9)}


def test_other_recording_seed_other_noise_and_later_sun(dates):
    first, later, _ = dates
    ga, gb = read_truth(first.truth, "gnss").to_pydict(), read_truth(later.truth, "gnss").to_pydict()
    n = min(len(ga["error_e_m"]), len(gb["error_e_m"]))
    assert not np.allclose(ga["error_e_m"][:n], gb["error_e_m"][:n])
    sa = json.loads(truth_path(first.truth, "scene").read_text())
    sb = json.loads(truth_path(later.truth, "scene").read_text())
    days = LATER["days_after"]
    assert sb["start_stamp_ns"] - sa["start_stamp_ns"] == round(days * 86_400e9)
    assert sb["sun"] != sa["sun"]
    assert "recording" not in sa and sb["recording"]["recording_seed"] == LATER["seed"]


def test_reversed_drive_starts_where_the_first_ended():
    wa, wb = build_world(preset("tiny"), 0), build_world(with_recording(preset("tiny"), **LATER), 0)
    end_a = wa.traj.vehicle([wa.traj.duration_s])[0]
    start_b = wb.traj.vehicle([0.0])[0]
    # both paths follow one plan backwards; they differ by the drivers' lateral wander (sd 5 cm each, so
    # 4 sigma of the difference is 4 * sqrt(2) * 5 cm ~ 0.28 m) and the bounce
    assert np.linalg.norm(end_a[:2, 3] - start_b[:2, 3]) < 4 * np.sqrt(2) * wa.params.traversal.lateral_wander_m
    # driving away from where the first drive arrived: opposite headings (forward axes within 15 deg of opposite)
    assert end_a[:3, 0] @ start_b[:3, 0] < -np.cos(np.radians(15))
    # the same path backwards: as long (the U-turns bulge beyond the row ends whichever way the drive turns);
    # the wander (5 cm over 10-40 m wavelengths) changes a path's length by far less than 1 %
    lengths = []
    for w in (wa, wb):
        xy = w.traj.vehicle(np.arange(0.0, w.traj.duration_s, 0.1))[:, :2, 3]
        lengths.append(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    assert abs(lengths[0] - lengths[1]) < 0.01 * lengths[0]


def test_same_seeds_same_bytes(dates):
    _, later, again = dates
    assert _hashes(later.bag) == _hashes(again.bag)
    assert _hashes(later.truth) == _hashes(again.truth)


def test_default_recording_is_the_plain_seed():
    assert with_recording(SHORT) is SHORT
    assert with_recording(SHORT, seed=None, days_after=None) is SHORT
    wa, wb = build_world(SHORT, 3), build_world(with_recording(SHORT, seed=3), 3)
    assert wa.recording_seed == wb.recording_seed == 3
    assert np.array_equal(wa.traj.vehicle([1.0]), wb.traj.vehicle([1.0]))


def test_lidar_only_keyframes_are_the_bags_scans(dates, tmp_path):
    """sim.scans casts the same scans as the bag (same seeds, same scan index), only fewer of them."""
    from sim.scans import keyframe_scans, load_scans, save_scans

    first, later, _ = dates
    for res, params in ((first, SHORT), (later, with_recording(SHORT, **LATER))):
        k = keyframe_scans(params, 0, spacing_m=0.5)
        n = dict(zip(*read_truth(res.truth, "lidar_scans").select(["scan_id", "n_points"]).to_pydict().values()))
        assert [len(p) for p in k.points] == [n[i] for i in k.scan_id.tolist()]
        step = np.linalg.norm(np.diff(k.T_world_lidar[:, :2, 3], axis=0), axis=1)
        # keyframes 0.5 m of travel apart, give or take one scan's travel (1.4 m/s / 10 Hz at most)
        assert np.all(np.abs(step - 0.5) <= params.traversal.speed_m_s / params.lidar.rate_hz + 1e-6)
    save_scans(k, tmp_path / "k.npz")
    back = load_scans(tmp_path / "k.npz")
    assert all(np.array_equal(a, b) for a, b in zip(k.points, back.points)) and np.array_equal(k.corridor, back.corridor)
