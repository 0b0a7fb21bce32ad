"""Stage semantic: the labelled LiDAR map, fruit clusters, canopy metrics and occupancy grid (paper 004).

The stage function lives in ``stages.semantic.stage``; importing this package stays light (config only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.semantic.config import SemanticConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.semantic import semantic`` imports the stage module on first use
    import importlib

    stage = importlib.import_module("stages.semantic.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["SemanticConfig", "semantic"]
