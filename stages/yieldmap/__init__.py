"""Stage yield: radius, mass and intervals per apple; grid, row and tree totals.

The package is named ``yieldmap`` because ``yield`` is a Python keyword; the stage and its run-config
section are called ``yield``.

The stage function lives in ``stages.yieldmap.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.yieldmap.config import YieldConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.yieldmap import yield_map`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.yieldmap.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["YieldConfig", "yield_map"]
