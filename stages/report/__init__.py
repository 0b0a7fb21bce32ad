"""Stage report: the self-contained HTML report of a run.

The stage function lives in ``stages.report.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.report.config import ReportConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.report import report`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.report.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["ReportConfig", "report"]
