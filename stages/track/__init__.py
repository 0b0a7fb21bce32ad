"""Stage track: detections -> apple tracks (points tracker or box-tracker baselines).

The stage function lives in ``stages.track.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.track.config import TrackConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.track import track`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.track.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["TrackConfig", "track"]
