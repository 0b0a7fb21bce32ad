"""Stage detect: camera frames -> apple boxes per frame (colour or ONNX/YOLO backend).

The stage function lives in ``stages.detect.stage``; importing this package stays light (configs only) so
the engine can check freshness without loading the stage's heavy dependencies.
"""

from stages.detect.config import DetectConfig


def __getattr__(name: str):
    # PEP 562: ``from stages.detect import detect`` (and its helpers) import the stage module on first use
    import importlib

    stage = importlib.import_module("stages.detect.stage")
    try:
        return getattr(stage, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


__all__ = ["DetectConfig", "detect"]
