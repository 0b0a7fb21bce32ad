"""iSAM2 as a fixed-lag smoother: per-frame updates, with the variables no factor needs any more
marginalised out after a lag, so that the Bayes tree holds a window instead of the whole run.

Why a window: a full iSAM2 keeps, in every clique of its Bayes tree, the dense factor on the clique's
separator that elimination passed up (``(s + 1)^2`` doubles for ``s`` separator dimensions), which a batch
solver frees as soon as the parent is eliminated. On the paper-scale benchmark (COLAMD, the same fill as
LM's) the conditionals take 170 MB but the separator factors 3.8 GB (``python -m bench.isam2_memory``).
Marginalising bounds the number of cliques, hence that memory, by the lag.

What it trades: a marginalised variable keeps the estimate it had when it left the window, and the
factors it shared with the window stay linearised at that point (a dense marginal factor). Everything
it could still learn from measurements more than a lag later is lost; with a lag much longer than the
span over which the graph correlates poses (a landmark's track, and the between chain against the ENU
priors) that should be little. Measured (bench/refine.py --paper-graph, final cost against LM's): 3e-6
above it at quarter scale, but 1.46 % at paper scale with the default 600-frame lag and still 1.25 % with
1500 frames, so at paper scale most of the gap is not the lag's. Nor is it the linearisation points
of the marginal factors: a second pass started from the first pass's estimate ended at the same cost
(36460.76 against 36460.86). Its cause is not yet known.
"""

from __future__ import annotations

import heapq
import time
from collections import OrderedDict

import gtsam
import numpy as np

from stages.refine.config import RefineConfig
from stages.refine.graph import Graph, landmark_key, pose_key
from stages.refine.solvers.base import SolveResult, relative_decrease


def last_use(graph: Graph) -> dict[int, int]:
    """The arrival frame of the last factor on each variable: until then the variable must stay in the
    window (a landmark seen again on a later pass, a pose tied to a later one by a closure)."""
    last: dict[int, int] = {}
    for k, frame in enumerate(graph.arrival.tolist()):
        keys = graph.graph.at(k).keys()
        for key in keys:
            if last.get(key, -1) < frame:
                last[key] = frame
    return last


def _smoother(config: RefineConfig) -> gtsam.IncrementalFixedLagSmoother:
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(config.isam2_lag_relinearize_threshold)
    params.relinearizeSkip = config.isam2_lag_relinearize_skip
    # back-substitute every delta, however small (GTSAM's default skips those below 0.001): the window is
    # bounded, so this is cheap, and a variable's estimate when it leaves is final
    params.setOptimizationParams(gtsam.ISAM2GaussNewtonParams(0.0))
    params.findUnusedFactorSlots = True  # reuse the slots of the factors removed with marginalised variables
    return gtsam.IncrementalFixedLagSmoother(float(config.isam2_lag_frames), params)


def solve_isam2_fixed_lag(graph: Graph, config: RefineConfig) -> SolveResult:
    """One smoother update per ``isam2_lag_update_frames`` frames with the factors and variables those
    frames bring (1: per frame, as isam2-incremental). Each variable is stamped with the frame it enters, and stamped again before it
    would expire while a later factor still needs it (:func:`last_use`); the smoother marginalises a
    variable once its stamp is more than ``isam2_lag_frames`` old, and the estimate it had just before is
    final. After the last frame the remaining window is updated until the error settles
    (``relative_error_tol``, at most ``max_iterations`` updates); ``phases`` records the online pass."""
    t0 = time.perf_counter()
    final, smoother, window, updates = _online_pass(graph, config)
    phases = {"online_s": time.perf_counter() - t0, "online_updates": updates, "window_max_variables": window}
    result = _settle(smoother, graph, final, updates, config)
    result.phases = phases
    return result


def _online_pass(graph: Graph, config: RefineConfig) -> tuple[gtsam.Values, gtsam.IncrementalFixedLagSmoother,
                                                               int, int]:
    """The online updates: the estimates of the variables marginalised on the way, the smoother holding
    the rest, the largest number of variables the window held, and the number of updates."""
    lag = config.isam2_lag_frames
    cut = np.searchsorted(graph.arrival, np.arange(graph.n_frames + 1), side="left")
    new_lm = np.argsort(graph.landmark_arrival, kind="stable")
    lm_cut = np.searchsorted(graph.landmark_arrival[new_lm], np.arange(graph.n_frames + 1), side="left")
    last = last_use(graph)
    smoother = _smoother(config)
    stamp: OrderedDict[int, int] = OrderedDict()  # key -> its stamp, oldest first (stamps only grow)
    renew: list[tuple[int, int]] = []  # heap of (frame, key): renew the key's stamp at that frame
    final, window = gtsam.Values(), 0
    step = config.isam2_lag_update_frames
    for i0 in range(0, graph.n_frames, step):
        i1 = min(i0 + step, graph.n_frames)
        i = i1 - 1  # the update's frame: every key it brings or renews is stamped with it
        factors = gtsam.NonlinearFactorGraph()
        for k in range(int(cut[i0]), int(cut[i1])):
            factors.add(graph.graph.at(k))
        values = gtsam.Values()
        keys = []
        for f in range(i0, i1):
            values.insert(pose_key(f), graph.initial.atPose3(pose_key(f)))
            keys.append(pose_key(f))
        for j in new_lm[lm_cut[i0]:lm_cut[i1]].tolist():
            values.insert(landmark_key(j), graph.initial.atPoint3(landmark_key(j)))
            keys.append(landmark_key(j))
        while renew and renew[0][0] <= i:
            keys.append(heapq.heappop(renew)[1])
        for key in keys:
            stamp[key] = i
            stamp.move_to_end(key)
            if last.get(key, i) > i:
                heapq.heappush(renew, (min(last[key], i + lag), key))
        window = max(window, len(stamp))
        # the smoother marginalises the keys stamped before i - lag in this update: their estimates are final
        leaving = []
        while stamp and next(iter(stamp.values())) < i - lag:
            leaving.append(stamp.popitem(last=False)[0])
        if leaving:
            final.insert_or_assign(smoother.calculateEstimate(leaving))
        smoother.update(factors, values, {key: float(i) for key in keys})
    return final, smoother, window, -(-graph.n_frames // step)


def _settle(smoother: gtsam.IncrementalFixedLagSmoother, graph: Graph, final: gtsam.Values, updates: int,
            config: RefineConfig) -> SolveResult:
    """Updates without new factors (each relinearises the window's variables that moved by more than the
    threshold) until the whole run's error changes by less than ``relative_error_tol``; the lowest-error
    estimate is returned."""
    history: list[float] = []
    best, converged = None, False
    for _ in range(config.max_iterations):
        final.insert_or_assign(smoother.calculateEstimate())
        e = float(graph.graph.error(final))
        if best is None or e < best[1]:
            best = (gtsam.Values(final), e)
        if history and abs(relative_decrease(history[-1], e)) < config.relative_error_tol:
            history.append(e)
            converged = True
            break
        history.append(e)
        smoother.update()
        updates += 1
    return SolveResult(best[0], float(graph.graph.error(graph.initial)), best[1], updates, converged, history)
