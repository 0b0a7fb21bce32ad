"""What every refine solver takes and returns, so the stage can swap them by name."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import gtsam

from stages.refine.config import RefineConfig
from stages.refine.graph import Graph


@dataclass
class SolveResult:
    """The optimised values and how the solver got there.

    ``initial_error`` / ``final_error``: GTSAM's total graph error (half the sum of squared whitened,
    robustified residuals) at the initial and final values; ``history``: that error after each iteration
    or update; ``iterations``: LM iterations or iSAM2 updates; ``converged``: the relative decrease fell
    below ``relative_error_tol`` before ``max_iterations``.
    """

    values: gtsam.Values
    initial_error: float
    final_error: float
    iterations: int
    converged: bool
    history: list[float] = field(default_factory=list)
    phases: dict[str, float] = field(default_factory=dict)
    """solver-specific figures (isam2-incremental: error and wall time of its per-frame pass)"""


class Solver(Protocol):
    """Optimise a :class:`Graph` from its initial values."""

    def __call__(self, graph: Graph, config: RefineConfig) -> SolveResult: ...


def relative_decrease(before: float, after: float) -> float:
    """``(before - after) / before``; 0 when ``before`` is 0 (nothing left to decrease)."""
    return (before - after) / before if before > 0 else 0.0
