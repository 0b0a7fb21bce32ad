"""Levenberg-Marquardt on the whole graph (GTSAM), with the configured ordering and linear solver."""

from __future__ import annotations

import gtsam

from stages.refine.config import RefineConfig
from stages.refine.graph import Graph
from stages.refine.ordering import elimination_ordering
from stages.refine.solvers.base import SolveResult

_LINEAR = {"multifrontal-cholesky": "MULTIFRONTAL_CHOLESKY", "multifrontal-qr": "MULTIFRONTAL_QR",
           "sequential-cholesky": "SEQUENTIAL_CHOLESKY"}


def solve_lm(graph: Graph, config: RefineConfig) -> SolveResult:
    """Iterate LM until the relative error decrease is below ``relative_error_tol``."""
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(config.max_iterations)
    params.setRelativeErrorTol(config.relative_error_tol)
    params.setAbsoluteErrorTol(0.0)
    params.setLinearSolverType(_LINEAR[config.linear_solver])
    params.setOrdering(elimination_ordering(graph, config.ordering))
    history: list[float] = []
    params.iterationHook = lambda it, before, after: history.append(float(after))
    initial = graph.graph.error(graph.initial)
    opt = gtsam.LevenbergMarquardtOptimizer(graph.graph, graph.initial, params)
    values = opt.optimize()
    final = graph.graph.error(values)
    iters = int(opt.iterations())
    return SolveResult(values, float(initial), float(final), iters, iters < config.max_iterations, history)
