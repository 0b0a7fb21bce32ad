"""Stage refine: GTSAM factor-graph refinement of camera poses and apple landmarks.

The stage function lives in ``stages.refine.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.refine.config import RefineConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.refine import refine`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.refine.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["RefineConfig", "refine"]
