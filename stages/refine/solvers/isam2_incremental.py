"""iSAM2 in online mode: one update per frame with the factors and variables that frame brings."""

from __future__ import annotations

import time

import gtsam
import numpy as np

from stages.refine.config import RefineConfig
from stages.refine.graph import Graph, landmark_key, pose_key
from stages.refine.solvers.base import SolveResult
from stages.refine.solvers.isam2 import batch_isam2, converge, make_isam2


def solve_isam2_incremental(graph: Graph, config: RefineConfig) -> SolveResult:
    """Frame by frame (paper 3.9.3): the new pose, its between factor and ENU prior, its projection factors,
    and the landmarks first seen in it with their priors, relinearising loosely as an online system does.
    The last frame's estimate is then polished like isam2-batch (one update with every factor at that
    estimate, extra updates until converged); ``phases`` records the online pass."""
    t0 = time.perf_counter()
    cut = np.searchsorted(graph.arrival, np.arange(graph.n_frames + 1), side="left")
    new_lm = np.argsort(graph.landmark_arrival, kind="stable")
    lm_cut = np.searchsorted(graph.landmark_arrival[new_lm], np.arange(graph.n_frames + 1), side="left")
    isam = make_isam2(config.isam2_online_relinearize_threshold, config.isam2_online_relinearize_skip)
    for i in range(graph.n_frames):
        factors = gtsam.NonlinearFactorGraph()
        for k in range(int(cut[i]), int(cut[i + 1])):
            factors.add(graph.graph.at(k))
        values = gtsam.Values()
        values.insert(pose_key(i), graph.initial.atPose3(pose_key(i)))
        for j in new_lm[lm_cut[i]:lm_cut[i + 1]].tolist():
            values.insert(landmark_key(j), graph.initial.atPoint3(landmark_key(j)))
        isam.update(factors, values)
    online = isam.calculateEstimate()
    phases = {"online_error": float(graph.graph.error(online)), "online_updates": graph.n_frames,
              "online_s": time.perf_counter() - t0}
    polish, updates = batch_isam2(graph, online, config)
    result = converge(polish, graph, config, updates=graph.n_frames + updates)
    result.phases = phases
    return result
