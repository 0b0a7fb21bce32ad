"""Same preset and seed give byte-identical outputs (whatever the worker count); another seed another orchard."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from schemas.ground_truth import read_truth
from sim import generate, preset, with_overrides

pytestmark = pytest.mark.slow  # full bags generated three times (two seeds, one and two workers)

SHORT = with_overrides(preset("tiny"), max_duration_s=3.0)


def _hashes(path: Path) -> dict[str, str]:
    files = [path] if path.is_file() else sorted(q for q in path.rglob("*") if q.is_file())
    return {str(f.relative_to(path.parent)): hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("sim-det")
    a = generate(SHORT, base / "a", seed=0, workers=1)
    b = generate(SHORT, base / "b", seed=0, workers=2)
    c = generate(SHORT, base / "c", seed=1, workers=1)
    return a, b, c


def test_same_seed_same_bytes_any_worker_count(runs):
    a, b, _ = runs
    assert _hashes(a.bag) == _hashes(b.bag)
    ha, hb = _hashes(a.truth), _hashes(b.truth)
    assert set(ha) == set(hb) and len(ha) >= 14
    assert ha == hb


def test_other_seed_other_orchard(runs):
    a, _, c = runs
    assert _hashes(a.bag) != _hashes(c.bag)
    pa_, pc = read_truth(a.truth, "apples"), read_truth(c.truth, "apples")
    xa = np.stack([pa_.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")], 1)
    xc = np.stack([pc.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")], 1)
    n = min(len(xa), len(xc))
    # no apple of one orchard sits where the same-numbered apple of the other does
    assert np.median(np.linalg.norm(xa[:n] - xc[:n], axis=1)) > 0.05
    ta, tc = read_truth(a.truth, "trees"), read_truth(c.truth, "trees")
    assert ta.column("n_apples").to_pylist() != tc.column("n_apples").to_pylist()
    # the block layout (rows, tree positions to within their planting jitter) is the preset's in both
    assert ta.num_rows == tc.num_rows
    d = np.hypot(ta.column("x_m").to_numpy() - tc.column("x_m").to_numpy(),
                 ta.column("y_m").to_numpy() - tc.column("y_m").to_numpy())
    assert d.max() < 0.3


def test_existing_output_is_refused_and_left_alone(runs):
    a, _, _ = runs
    before = _hashes(a.bag)
    from schemas.errors import ConfigError

    with pytest.raises(ConfigError, match="already exists"):
        generate(SHORT, a.bag.parent, seed=0, workers=1)
    assert _hashes(a.bag) == before
