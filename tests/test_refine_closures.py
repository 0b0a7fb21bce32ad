"""A wrong loop closure does not make a run worse (issue 11, item 6): a pair of landmarks from two different
rows, injected on purpose among the refine graph's landmark closures, is rejected by the closures' Cauchy
loss and leaves the refined poses where they were.

The world (tests.worlds.refine.two_row_world): two passes of 60 frames, each along its own row of 30 apples,
3.5 m apart; fused centres 5 cm off the truth, GNSS priors 2 cm. The corrupted closure ties a landmark of
row 1 to the landmark of row 2 nearest to it along the rows, 3.5 m away.
"""

from __future__ import annotations

import numpy as np
import pytest

from stages.refine import RefineConfig
from stages.refine.covariance import landmark_covariances
from stages.refine.graph import Closures, paper_graph
from stages.refine.problem import build_problem
from stages.refine.solvers import SOLVERS
from stages.refine.state import extract
from tests.worlds.refine import two_row_world

# the demo's landmark prior (data/runs/demo.yaml); a tight convergence test, so that two solves of nearly the
# same graph differ by their graphs and not by where LM happened to stop
CFG = RefineConfig(landmark_prior_sigma_m=1.0, relative_error_tol=1e-12)
K_CAUCHY = CFG.association.cross_side.closure_loss_k


@pytest.fixture(scope="module")
def solved():
    w = two_row_world()
    p, _ = build_problem(w.frame_poses, w.camera, w.landmarks_init, w.observations, inliers_only=False)
    graph = paper_graph(p, CFG)
    result = SOLVERS.lookup(CFG.solver)(graph, CFG)
    return w, p, extract(result.values, p.n_frames, p.n_landmarks), landmark_covariances(graph, result.values)


def _corrupted_pair(w, p) -> tuple[int, int]:
    """Landmark rows (a, b): a the first landmark of row 1, b the landmark of row 2 nearest to it along x."""
    row = w.row[p.landmark_id]
    a = int(np.flatnonzero(row == 0)[0])
    others = np.flatnonzero(row == 1)
    b = int(others[np.argmin(np.abs(w.X[p.landmark_id[others], 0] - w.X[p.landmark_id[a], 0]))])
    return a, b


def _solve_with(p, closures: Closures):
    result = SOLVERS.lookup(CFG.solver)(paper_graph(p, CFG, closures), CFG)
    return extract(result.values, p.n_frames, p.n_landmarks)


def _ape_m(w, state) -> float:
    return float(np.sqrt(np.mean(np.sum((state.t - w.C) ** 2, 1))))


def test_a_closure_between_two_rows_is_rejected(solved):
    w, p, clean, cov = solved
    a, b = _corrupted_pair(w, p)
    gap = float(np.linalg.norm(clean.X[a] - clean.X[b]))
    c = cov[a] + cov[b]
    closure = Closures(np.array([[a, b]]), c[None], K_CAUCHY)
    corrupted = _solve_with(p, closure)
    # the closure's whitened residual r = gap / sigma (sigma: the summed marginals' largest axis, 8 cm here) is
    # far beyond the loss's threshold k = 2.4 (r > 10 k); Cauchy's pull at r is r / (1 + (r / k)^2) < k^2 / r sigmas, a force that moves the two
    # landmarks (and, through them, the poses, by less) by at most sigma * k^2 / r = k^2 sigma^2 / gap
    sigma = float(np.sqrt(np.linalg.eigvalsh(c).max()))
    bound = K_CAUCHY ** 2 * sigma ** 2 / gap
    assert gap / sigma > 10 * K_CAUCHY
    assert abs(_ape_m(w, corrupted) - _ape_m(w, clean)) <= bound
    assert np.abs(corrupted.t - clean.t).max() <= bound
    # the two landmarks stay in their rows
    assert np.linalg.norm(corrupted.X[a] - corrupted.X[b]) >= gap - bound


def test_the_same_closure_without_the_robust_loss_drags_the_rows(solved):
    # the control: were the closure trusted (a Cauchy threshold far above its residual: least squares), it would
    # pull the two rows' landmarks metres towards each other and the poses with them, far beyond the bound above
    w, p, clean, cov = solved
    a, b = _corrupted_pair(w, p)
    gap = float(np.linalg.norm(clean.X[a] - clean.X[b]))
    c = cov[a] + cov[b]
    trusted = _solve_with(p, Closures(np.array([[a, b]]), c[None], 1e9))
    sigma = float(np.sqrt(np.linalg.eigvalsh(c).max()))
    assert np.linalg.norm(trusted.X[a] - trusted.X[b]) < 0.5 * gap
    assert _ape_m(w, trusted) - _ape_m(w, clean) > 10 * K_CAUCHY ** 2 * sigma ** 2 / gap
