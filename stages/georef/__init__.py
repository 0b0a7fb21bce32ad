"""Stage georef: GNSS -> local ENU, trajectory alignment, per-pose ENU priors, projected CRS.

The stage function lives in ``stages.georef.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.georef.config import GeorefConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.georef import georef`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.georef.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["GeorefConfig", "georef"]
