"""Shared iSAM2 machinery: parameters, and extra updates until the total error stops changing."""

from __future__ import annotations

import gtsam

from stages.refine.config import RefineConfig
from stages.refine.graph import Graph
from stages.refine.solvers.base import SolveResult, relative_decrease


def make_isam2(threshold: float, skip: int) -> gtsam.ISAM2:
    """An iSAM2 instance with Gauss-Newton steps, relinearising variables whose update exceeds
    ``threshold`` every ``skip`` updates."""
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(threshold)
    params.relinearizeSkip = skip
    return gtsam.ISAM2(params)


def batch_isam2(graph: Graph, values: gtsam.Values, config: RefineConfig) -> tuple[gtsam.ISAM2, int]:
    """iSAM2 holding every factor of ``graph`` linearised at ``values`` after one update."""
    isam = make_isam2(config.isam2_relinearize_threshold, config.isam2_relinearize_skip)
    isam.update(graph.graph, values)
    return isam, 1


def converge(isam: gtsam.ISAM2, graph: Graph, config: RefineConfig, updates: int) -> SolveResult:
    """Extra ``update()`` calls (relinearise, re-solve) after all factors are in, until one changes the
    graph error by less than ``relative_error_tol`` (either way: an undamped Gauss-Newton step may also
    raise it slightly) or ``max_iterations`` extra updates were made. The lowest-error estimate seen is
    returned. ``updates`` is the number of updates already made; the result counts them all.
    """
    initial = float(graph.graph.error(graph.initial))
    best = isam.calculateEstimate()
    prev = best_err = float(graph.graph.error(best))
    history, converged = [prev], False
    for _ in range(config.max_iterations):
        # check every variable against the threshold on each extra update, whatever relinearize_skip says
        isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), force_relinearize=True)
        updates += 1
        est = isam.calculateEstimate()
        e = float(graph.graph.error(est))
        history.append(e)
        if e < best_err:
            best, best_err = est, e
        if abs(relative_decrease(prev, e)) < config.relative_error_tol:
            converged = True
            break
        prev = e
    return SolveResult(best, initial, best_err, updates, converged, history)
