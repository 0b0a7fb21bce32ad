"""Stage export: GeoPackage, KML, GeoTIFF, PLY, CSV and MOT deliverables.

The stage function lives in ``stages.export.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.export.config import ExportConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.export import export`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.export.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["ExportConfig", "export"]
