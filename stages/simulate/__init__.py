"""Stage sim: generates the synthetic twin's bag and ground truth (the sim package).

The stage function lives in ``stages.simulate.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.simulate.config import SimConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.simulate import simulate`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.simulate.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["SimConfig", "simulate"]
