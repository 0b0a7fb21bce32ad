"""Stage branches: branch capsules and their clearance to the vehicle's swept volume (paper 000).

The stage function lives in ``stages.branches.stage``; importing this package stays light (config only) so
the engine can check freshness without loading SciPy and the stage's other dependencies.
"""

from stages.branches.config import BranchesConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.branches import branches`` imports the stage module on first use
    import importlib

    stage = importlib.import_module("stages.branches.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["BranchesConfig", "branches"]
