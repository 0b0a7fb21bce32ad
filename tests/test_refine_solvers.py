"""Every solver recovers the truth of a consistent small world from perturbed initial values."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from schemas.errors import ConfigError
from stages.refine.config import RefineConfig
from stages.refine.covariance import landmark_covariances
from stages.refine.graph import landmark_key, paper_graph
from stages.refine.solvers import SOLVERS
from stages.refine.state import extract
from tests.worlds.refine import perturb, true_problem
from tests.worlds.triangulate import row_world


@pytest.fixture(scope="module")
def world():
    w = row_world(n_frames=30, n_apples=15)
    p = true_problem(w)
    return w, p


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_solver_recovers_the_truth(world, solver):
    w, p = world
    cfg = RefineConfig(solver=solver)
    g = perturb(paper_graph(p, cfg), p, pos_m=0.03, rot_deg=0.5, point_m=0.03)
    res = SOLVERS.lookup(solver)(g, cfg)
    s = extract(res.values, p.n_frames, p.n_landmarks)
    assert res.converged
    assert res.final_error < 1e-6 * res.initial_error
    # every factor is exact at the truth, so the optimum is the truth. LM iterates to it; iSAM2 keeps the
    # linearisation of variables whose last step was below its relinearisation threshold (0.01), which
    # leaves an error second order in that step: (3 cm)^2-scale steps times curvature, micrometres here
    assert np.abs(s.t - w.C).max() < 1e-5
    assert np.abs(s.X - w.X).max() < 1e-5
    ang = np.arccos(np.clip((np.einsum("nji,nji->n", s.R, w.R) - 1) / 2, -1, 1))
    assert ang.max() < 1e-6


def test_solvers_reach_the_same_optimum_on_a_noisy_problem(world):
    w, p = world
    rng = np.random.default_rng(7)
    noisy = type(p)(**{**p.__dict__, "uv": p.uv + rng.normal(0, 2.0, p.uv.shape),
                       "prior": p.prior + rng.normal(0, 0.05, p.prior.shape)})
    finals = {}
    for solver in SOLVERS:
        cfg = RefineConfig(solver=solver)
        g = perturb(paper_graph(noisy, cfg), noisy, pos_m=0.02, rot_deg=0.3, point_m=0.02, seed=3)
        res = SOLVERS.lookup(solver)(g, cfg)
        finals[solver] = (res.final_error, extract(res.values, p.n_frames, p.n_landmarks))
    ref_err, ref = finals["lm"]
    for solver, (err, s) in finals.items():
        # converged to relative error changes below 1e-5: final errors agree to that order
        assert err == pytest.approx(ref_err, rel=1e-4), solver
        assert np.abs(s.X - ref.X).max() < 1e-3, solver


def test_lm_orderings_and_linear_solvers_agree(world):
    w, p = world
    base = None
    for kw in ({}, {"ordering": "landmarks-first"}, {"linear_solver": "multifrontal-qr"},
               {"linear_solver": "sequential-cholesky"}):
        cfg = RefineConfig(**kw)
        g = perturb(paper_graph(p, cfg), p, pos_m=0.03, rot_deg=0.5, point_m=0.03)
        s = extract(SOLVERS.lookup("lm")(g, cfg).values, p.n_frames, p.n_landmarks)
        base = s if base is None else base
        assert np.abs(s.X - base.X).max() < 1e-6, kw


def test_landmark_covariances_equal_gtsam_marginals(world):
    w, p = world
    rng = np.random.default_rng(2)
    noisy = type(p)(**{**p.__dict__, "uv": p.uv + rng.normal(0, 1.0, p.uv.shape)})
    cfg = RefineConfig()
    g = paper_graph(noisy, cfg)
    values = SOLVERS.lookup("lm")(g, cfg).values
    mine = landmark_covariances(g, values)
    m = gtsam.Marginals(g.graph, values)
    ref = np.stack([m.marginalCovariance(landmark_key(j)) for j in range(p.n_landmarks)])
    np.testing.assert_allclose(mine, ref, rtol=1e-8, atol=1e-14)
    # and they are proper covariances, tighter than the 5 cm landmark prior alone
    assert (np.linalg.eigvalsh(mine) > 0).all()
    assert (np.trace(mine, axis1=1, axis2=2) < 3 * cfg.landmark_prior_sigma_m ** 2).all()


def test_unknown_solver_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown solver 'ceres'"):
        SOLVERS.lookup("ceres")
