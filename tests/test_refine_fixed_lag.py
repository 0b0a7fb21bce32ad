"""isam2-fixed-lag on a world longer than its lag: variables really leave the window, a variable needed
again after the lag stays in it, and the result is LM's optimum where the lag loses nothing."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from stages.refine.config import RefineConfig
from stages.refine.graph import landmark_key, paper_graph
from stages.refine.solvers import SOLVERS
from stages.refine.solvers.isam2_fixed_lag import last_use
from stages.refine.state import extract
from tests.worlds.refine import perturb, true_problem
from tests.worlds.triangulate import row_world

# 120 frames 10 cm apart: each apple is seen over 22-27 frames, so a 40-frame lag (updates of 2 frames)
# marginalises the start of the run while it goes on
LAG = {"isam2_lag_frames": 40, "isam2_lag_update_frames": 2}
DEPTH_M = 1.8  # the nearest apple's depth in row_world (wall at 2 m, apples within 0.2 m of it)


@pytest.fixture(scope="module")
def world():
    w = row_world(n_frames=120, n_apples=40, step_m=0.1)
    return w, true_problem(w)


def _late_prior(p, w, j: int) -> dict:
    """A prior at landmark ``j``'s true point arriving with the last frame, long after its track ended."""
    noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.05)
    return {"late": ([gtsam.PriorFactorPoint3(landmark_key(j), w.X[j], noise)], np.array([p.n_frames - 1]))}


def test_fixed_lag_recovers_the_truth_to_second_order_while_marginalising(world):
    w, p = world
    cfg = RefineConfig(solver="isam2-fixed-lag", **LAG)
    first = int(np.argmin([p.obs_frame[p.obs_landmark == j].max() for j in range(p.n_landmarks)]))
    errors = {}
    for e0 in (0.03, 0.003):
        g = perturb(paper_graph(p, cfg, extra=_late_prior(p, w, first)), p, pos_m=e0, rot_deg=e0 * 15,
                    point_m=e0)
        # the landmark first to leave is needed again by the last frame's prior: it must stay in the window
        assert last_use(g)[landmark_key(first)] == p.n_frames - 1
        res = SOLVERS.lookup("isam2-fixed-lag")(g, cfg)
        assert res.converged
        # the window never held the whole run (160 variables): the lag did marginalise
        assert res.phases["window_max_variables"] < (p.n_frames + p.n_landmarks) / 2
        s = extract(res.values, p.n_frames, p.n_landmarks)
        errors[e0] = max(np.abs(s.t - w.C).max(), np.abs(s.X - w.X).max())
        # every factor is exact at the truth, but a marginal factor keeps the Jacobians of its factors at
        # the linearisation points of the moment (up to the initial error e0 away), so the optimum it
        # leaves is off the truth by second order in e0: the projection's curvature is 1/depth, bound
        # e0^2 / depth
        assert errors[e0] < e0 ** 2 / DEPTH_M, e0
    # ... and second order it is: a tenth of the initial error leaves well under a tenth of the bias
    # (1/100 if exactly quadratic; 1/30 separates it from first order's 1/10)
    assert errors[0.003] < errors[0.03] / 30


def test_fixed_lag_cost_gap_to_lm_shrinks_with_the_lag(world):
    _, p = world
    rng = np.random.default_rng(7)
    noisy = type(p)(**{**p.__dict__, "uv": p.uv + rng.normal(0, 2.0, p.uv.shape),
                       "prior": p.prior + rng.normal(0, 0.05, p.prior.shape)})

    def final_error(solver: str, **kw) -> float:
        cfg = RefineConfig(solver=solver, **kw)
        g = perturb(paper_graph(noisy, cfg), noisy, pos_m=0.02, rot_deg=0.3, point_m=0.02, seed=3)
        return SOLVERS.lookup(solver)(g, cfg).final_error

    lm = final_error("lm")
    gaps = [(final_error("isam2-fixed-lag", isam2_lag_frames=lag, isam2_lag_update_frames=2) - lm) / lm
            for lag in (30, 60, 90, p.n_frames)]
    # both converged to relative changes below 1e-5, so costs compare to 1e-4 (as in test_refine_solvers)
    tol = 1e-4
    # what a variable leaves behind are the measurements more than a lag after its last factor: the cost
    # is above LM's optimum, by less the longer the lag, ...
    assert all(g > -tol for g in gaps)
    assert gaps[0] > gaps[1] > gaps[2]
    # ... and a lag as long as the run marginalises nothing: LM's optimum
    assert abs(gaps[3]) < tol
