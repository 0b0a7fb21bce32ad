"""iSAM2 in batch mode: one update with every factor and value, then extra updates until converged."""

from __future__ import annotations

from stages.refine.config import RefineConfig
from stages.refine.graph import Graph
from stages.refine.solvers.base import SolveResult
from stages.refine.solvers.isam2 import batch_isam2, converge


def solve_isam2_batch(graph: Graph, config: RefineConfig) -> SolveResult:
    """A single update eliminates the whole graph once (one Gauss-Newton step from the initial values);
    at orchard scale that step alone does not converge, so updates continue until the error settles."""
    isam, updates = batch_isam2(graph, graph.initial, config)
    return converge(isam, graph, config, updates=updates)
