"""Stage ingest: a recording (ROS bag or folder) -> sensor tables and an ingest report.

The stage function lives in ``stages.ingest.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.ingest.config import IngestConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.ingest import ingest`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.ingest.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["IngestConfig", "ingest"]
