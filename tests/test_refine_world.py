"""Tests of the refinement worlds themselves (tests/worlds/refine.py): the requested fused error, zero residuals
at the truth."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from stages.refine.config import RefineConfig
from stages.refine.graph import paper_graph
from tests.worlds.refine import perturbed_world, true_problem
from tests.worlds.triangulate import row_world


def test_fused_poses_carry_the_requested_error():
    w = perturbed_world(drift_m=0.08, rot_deg=1.0, jitter_m=0.0, jitter_deg=0.0)
    err = np.linalg.norm(w.C_fused - w.C, axis=1)
    assert 0.0 < err.max() <= 0.08 * np.sqrt(3)
    ang = np.degrees(Rotation.from_matrix(np.einsum("nji,njk->nik", w.R, w.R_fused)).magnitude())
    assert 0.0 < ang.max() <= 1.0 * np.sqrt(3) + 1e-9
    j = perturbed_world(drift_m=0.0, rot_deg=0.0, jitter_m=0.02, jitter_deg=0.35)
    np.testing.assert_allclose((j.C_fused - j.C).std(0), 0.02, rtol=1e-9)


def test_true_problem_has_zero_residuals_at_the_truth():
    w = row_world(n_frames=20, n_apples=8)
    p = true_problem(w)
    g = paper_graph(p, RefineConfig())
    assert g.graph.error(g.initial) < 1e-12
