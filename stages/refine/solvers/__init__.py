"""The refine solvers, chosen by ``RefineConfig.solver`` through :data:`SOLVERS`."""

from __future__ import annotations

from stages.common.registry import Registry
from stages.refine.solvers.base import SolveResult, Solver
from stages.refine.solvers.isam2_batch import solve_isam2_batch
from stages.refine.solvers.isam2_fixed_lag import solve_isam2_fixed_lag
from stages.refine.solvers.isam2_incremental import solve_isam2_incremental
from stages.refine.solvers.lm import solve_lm

SOLVERS: Registry[Solver] = Registry("refine.solver", "solver", {
    "lm": solve_lm,
    "isam2-batch": solve_isam2_batch,
    "isam2-incremental": solve_isam2_incremental,
    "isam2-fixed-lag": solve_isam2_fixed_lag,
})
"""Solver function per config value (``refine.solver``); :meth:`~stages.common.registry.Registry.lookup` raises
for others."""

__all__ = ["SOLVERS", "SolveResult", "Solver"]
