"""Stage placerec: LiDAR keyframes, place descriptors (Scan Context, SCDCE-3D), a FAISS index, cross-run queries.

The stage function lives in ``stages.placerec.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading faiss or torch.
"""

from stages.placerec.config import PlacerecConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.placerec import placerec`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.placerec.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["PlacerecConfig", "placerec"]
