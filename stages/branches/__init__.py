"""Stage branches: branch capsules and their clearance to the vehicle's swept volume (paper 000)."""

from stages.branches.config import BranchesConfig
from stages.branches.stage import branches

__all__ = ["BranchesConfig", "branches"]
