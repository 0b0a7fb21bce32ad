"""Loading a user-supplied ONNX model for inference by OpenCV DNN or onnxruntime, with one-line errors.

The rules of the ONNX detector (:mod:`stages.detect.onnx`): nothing is shipped or downloaded, the path must
name an existing file, a model either runtime cannot load is a StageError naming the file, and onnxruntime
runs on the CPU with a fixed number of intra-op threads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas.errors import ConfigError, InputNotFoundError, StageError


class OnnxRunner:
    """``runner(blob) -> first output`` of a loaded model; ``where`` names the file, ``last_shape`` the shape
    of the last output."""

    def __init__(self, path: Path, runtime: str, threads: int):
        self.where = str(path)
        self.last_shape: tuple[int, ...] = ()
        if runtime == "opencv":
            import cv2

            try:
                self._net = cv2.dnn.readNetFromONNX(str(path))
            except cv2.error as exc:
                raise StageError(f"{path}: OpenCV DNN cannot load the ONNX model: {str(exc).strip()}") from None
            self._session = None
        else:
            try:
                import onnxruntime as ort
            except ImportError:
                raise ConfigError("runtime 'onnxruntime' needs the onnxruntime package (pip install onnxruntime, "
                                  "or use runtime: opencv)") from None
            opts = ort.SessionOptions()
            opts.intra_op_num_threads = threads
            opts.inter_op_num_threads = 1
            try:
                self._session = ort.InferenceSession(str(path), sess_options=opts,
                                                     providers=["CPUExecutionProvider"])
            except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own untyped errors for bad models
                raise StageError(f"{path}: onnxruntime cannot load the ONNX model: {exc}") from None
            self._input = self._session.get_inputs()[0].name

    def __call__(self, blob: np.ndarray) -> np.ndarray:
        if self._session is None:
            self._net.setInput(blob)
            out = np.asarray(self._net.forward())
        else:
            out = np.asarray(self._session.run(None, {self._input: blob})[0])
        self.last_shape = out.shape
        return out


def load_runner(model_path: str | None, runtime: str, threads: int, key: str) -> OnnxRunner:
    """The model at ``model_path``; ``key`` names the config field in the errors."""
    if not model_path:
        raise ConfigError(f"{key}.model_path is not set (path of a .onnx file)")
    path = Path(model_path).expanduser()
    if not path.is_file():
        raise InputNotFoundError(f"{key}.model_path: model file {path} not found")
    if runtime not in ("opencv", "onnxruntime"):
        raise ConfigError(f"{key}.runtime {runtime!r}: use opencv or onnxruntime")
    return OnnxRunner(path, runtime, threads)
