"""Determinism of the branches stage: the same map gives byte-identical capsules, and so does the same map with
its points in any order (cells sum integer micrometres; Morton ties break by range, then coordinates)."""

from __future__ import annotations

import io

import numpy as np
import pyarrow.parquet as pq
from hypothesis import given, settings
from hypothesis import strategies as st

from stages.branches import BranchesConfig, branches
from tests.worlds import branches as wb

CFG = BranchesConfig()
# the three cylinders and a cloud of scattered "leaf" points around them, so that the capsules come from
# a map with clutter and near-ties
_RNG = np.random.default_rng(7)
WORLD = np.vstack([wb.world(per_m2=20_000), _RNG.uniform([0, 1.0, -1.3], [4, 1.8, -0.2], (3000, 3))])


def _capsule_bytes(xyz: np.ndarray, path) -> bytes:
    out = branches(wb.semantic_map(xyz, path), wb.drive(), config=CFG)
    buf = io.BytesIO()
    pq.write_table(out["branch_capsules"], buf)
    return buf.getvalue()


def test_the_same_map_gives_byte_identical_capsules(tmp_path):
    a = _capsule_bytes(WORLD, tmp_path / "a.parquet")
    assert a == _capsule_bytes(WORLD.copy(), tmp_path / "b.parquet")
    # and there are capsules to compare (the clutter may cut a cylinder; determinism does not care which)
    assert pq.read_table(io.BytesIO(a)).num_rows >= 1


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_a_permuted_point_order_gives_byte_identical_capsules(tmp_path_factory, seed):
    tmp = tmp_path_factory.mktemp("perm")
    perm = np.random.default_rng(seed).permutation(len(WORLD))
    assert _capsule_bytes(WORLD[perm], tmp / "p.parquet") == _capsule_bytes(WORLD, tmp / "w.parquet")
