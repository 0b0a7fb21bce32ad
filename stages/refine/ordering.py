"""Elimination orderings for the lm solver: GTSAM's COLAMD or METIS, or the Schur order of bundle adjustment.

Eliminating every landmark first turns the problem into the reduced camera system (poses only), banded
along the trajectory with the width of a track; the fill-reducing orderings may interleave poses and
landmarks instead.
"""

from __future__ import annotations

import gtsam

from stages.refine.graph import Graph, landmark_key


def elimination_ordering(graph: Graph, kind: str) -> gtsam.Ordering:
    """The ordering named by ``kind`` ('colamd', 'metis' or 'landmarks-first') for the variables of ``graph``."""
    if kind == "colamd":
        return gtsam.Ordering.ColamdNonlinearFactorGraph(graph.graph)
    if kind == "metis":
        return gtsam.Ordering.MetisNonlinearFactorGraph(graph.graph)
    landmarks = [landmark_key(j) for j in range(len(graph.landmark_arrival))]
    return gtsam.Ordering.ColamdConstrainedFirstNonlinearFactorGraph(graph.graph, landmarks)
