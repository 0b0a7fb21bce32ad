"""Stage triangulate: tracks -> 3D apple landmarks (DLT + RANSAC + gates + de-duplication).

The stage function lives in ``stages.triangulate.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.triangulate.config import TriangulateConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.triangulate import triangulate`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.triangulate.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["TriangulateConfig", "triangulate"]
