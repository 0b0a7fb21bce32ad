"""The refine solvers, chosen by ``RefineConfig.solver`` through :data:`SOLVERS`."""

from __future__ import annotations

from schemas.errors import ConfigError
from stages.refine.solvers.base import SolveResult, Solver
from stages.refine.solvers.isam2_batch import solve_isam2_batch
from stages.refine.solvers.isam2_incremental import solve_isam2_incremental
from stages.refine.solvers.lm import solve_lm

SOLVERS: dict[str, Solver] = {
    "lm": solve_lm,
    "isam2-batch": solve_isam2_batch,
    "isam2-incremental": solve_isam2_incremental,
}
"""Solver function per config value."""


def get_solver(name: str) -> Solver:
    """The solver registered as ``name``; a :class:`ConfigError` lists the known names otherwise."""
    try:
        return SOLVERS[name]
    except KeyError:
        raise ConfigError(f"refine.solver: unknown solver {name!r}; known: {', '.join(SOLVERS)}") from None


__all__ = ["SOLVERS", "SolveResult", "Solver", "get_solver"]
