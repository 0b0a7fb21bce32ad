"""Backend ``onnx``: a YOLO v5 / v8 / v9 model exported to ONNX, run by OpenCV DNN or onnxruntime.

Per frame (decoded in full, or straight at 1/2, 1/4 or 1/8 with ``onnx.decode_upscale_max``): letterbox
to ``input_size`` (keep the aspect ratio, pad with grey 114), BGR -> RGB,
scale to ``[0, 1]``, NCHW float32; run the model; decode the first output
(:mod:`stages.detect.yolo_decode`); score threshold, NMS at IoU 0.45 and the cap of 1000
detections in network pixels; map the boxes back to frame pixels. Unless ``detect.onnx.model_path``
names another file, the model is the project's own trained detector (``stages/detect/weights``,
``MODEL_CARD.md``); nothing is downloaded. Another model is a file the user exported (for example with
``yolo export format=onnx``; Ultralytics weights are AGPL and never a default of this project).
"""

from __future__ import annotations

import logging

import numpy as np

from schemas.errors import ConfigError, InputNotFoundError, StageError
from stages.common.images import coarsest_reduction
from stages.detect.boxes import Detections, finalize, to_frame
from stages.detect.config import DetectConfig
from stages.detect.letterbox import Letterbox, letterbox
from stages.detect.yolo_decode import decode_yolo

log = logging.getLogger(__name__)


class OpenCvRunner:
    """Inference with ``cv2.dnn.readNetFromONNX`` (the process-wide OpenCV thread pool)."""

    def __init__(self, path: str, threads: int):
        import cv2

        try:
            self.net = cv2.dnn.readNetFromONNX(path)
        except cv2.error as exc:
            raise StageError(f"{path}: OpenCV DNN cannot load the ONNX model: {str(exc).strip()}") from None
        self.where = path

    def __call__(self, blob: np.ndarray) -> np.ndarray:
        import cv2

        self.net.setInput(blob)
        try:
            return np.asarray(self.net.forward())
        except cv2.error as exc:
            raise input_error(self.where, blob, exc) from None


class OrtRunner:
    """Inference with an onnxruntime CPU session of ``threads`` intra-op threads."""

    def __init__(self, path: str, threads: int):
        try:
            import onnxruntime as ort
        except ImportError:
            raise ConfigError("detect.onnx.runtime is 'onnxruntime' but the onnxruntime package is not installed "
                              "(pip install onnxruntime, or use runtime: opencv)") from None
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own untyped errors for bad models
            raise StageError(f"{path}: onnxruntime cannot load the ONNX model: {exc}") from None
        self.input = self.session.get_inputs()[0].name
        self.where = path

    def __call__(self, blob: np.ndarray) -> np.ndarray:
        try:
            return np.asarray(self.session.run(None, {self.input: blob})[0])
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own untyped errors for a wrong input
            raise input_error(self.where, blob, exc) from None


def input_error(path: str, blob: np.ndarray, exc: Exception) -> StageError:
    """The one-line error of a model that fails on the letterboxed input (mostly: a fixed-size model run at
    another ``detect.onnx.input_size``)."""
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return StageError(f"{path}: the model fails on a {tuple(blob.shape)} input; are detect.onnx.input_size "
                      f"{blob.shape[-1]} px (and input_height {blob.shape[-2]} px) its input? ({first})")


RUNTIMES = {"opencv": OpenCvRunner, "onnxruntime": OrtRunner}
"""inference engines by ``detect.onnx.runtime``"""


def to_blob(canvas: np.ndarray) -> np.ndarray:
    """A letterboxed BGR uint8 ``(H, W, 3)`` image as the network input: RGB, ``[0, 1]``, ``(1, 3, H, W)`` float32."""
    rgb = canvas[..., ::-1].transpose(2, 0, 1)
    return np.ascontiguousarray(rgb, dtype=np.float32)[None] / np.float32(255.0)


_ANNOUNCED: set[tuple] = set()
"""the detector set-ups this process has logged (each detect task loads the model again)"""


class OnnxDetector:
    """YOLO-ONNX apple detector; ``detect(image_bgr, frame_size) -> Detections`` in frame pixels."""

    def __init__(self, config: DetectConfig):
        self.config = config
        oc = config.onnx
        path = oc.model_file
        if not path.is_file():
            raise InputNotFoundError(f"detect.onnx.model_path: model file {path} not found (or not a regular file)")
        self.where = str(path)
        self.run = RUNTIMES[oc.runtime](str(path), oc.threads)
        # every detect task loads its own network (an OpenCV net is not safe across threads): said once per model
        what = (path.name, oc.runtime, oc.input_size, oc.input_height or oc.input_size, oc.class_id)
        log.log(logging.DEBUG if what in _ANNOUNCED else logging.INFO,
                "onnx detector: %s on %s, input %d x %d px, class %d", *what)
        _ANNOUNCED.add(what)

    def reduction_for(self, width: int, height: int) -> int:
        """The largest JPEG reduction that leaves the frame at most ``onnx.decode_upscale_max`` times smaller
        than its letterboxed size in the network input (1: in full, always when that is unset)."""
        oc = self.config.onnx
        if oc.decode_upscale_max is None:
            return 1
        gain = Letterbox.fit(width, height, oc.input_size, oc.input_height).gain
        return coarsest_reduction(gain, oc.decode_upscale_max)

    def detect(self, image: np.ndarray, frame_size: tuple[int, int] | None = None) -> Detections:
        oc, cfg = self.config.onnx, self.config
        canvas, lb = letterbox(image, oc.input_size, oc.pad_value, oc.input_height)
        out = self.run(to_blob(canvas))
        boxes, scores = decode_yolo(out, version=oc.yolo_version, class_id=oc.class_id, num_classes=oc.num_classes,
                                    conf_threshold=cfg.conf_threshold, where=self.where)
        kept = finalize(Detections(boxes, scores), cfg.conf_threshold, cfg.nms_iou, cfg.max_detections)
        return Detections(to_frame(lb.to_source(kept.boxes), (lb.width, lb.height), frame_size), kept.scores)
