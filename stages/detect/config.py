"""Configuration of the detect stage: which detector, the paper's thresholds, and each backend's parameters."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, FiniteFloat, model_validator

from stages.config import OrderedRange, StageConfig

BackendName = Literal["color", "onnx"]

PROJECT_MODEL = Path(__file__).resolve().parent / "weights" / "apple_det_640x368.onnx"
"""the project's trained detector (``weights/MODEL_CARD.md``; Apache-2.0 code, trained here on CC BY 4.0 photos
and twin orchards), exported for 16:9 frames such as 1280x720 at gain 0.5: the ``onnx`` backend's model when
``detect.onnx.model_path`` is unset"""
PROJECT_MODEL_INPUT = (640, 368)
"""its network input, width and height [px]"""
PROJECT_MODEL_CONF = 0.39
"""its operating threshold: the best F1 on its real validation photos (``weights/training.json``)"""
PAPER_CONF = 0.55
"""the paper's tau_conf, the threshold of any other detector"""


class ColorConfig(StageConfig):
    """The classical colour/shape detector (no weights): blush mask, distance-transform split, scored shape.

    Tuned on the AppleBBCH81 training split (``../shared/data/apple_images_applebbch81_train``), never on
    its evaluation split. Redness is the normalised red-green difference ``q = (R - G) / (R + G + 1)``,
    measured relative to the image's foliage (the median ``q`` of green-dominant pixels), so a white-balance
    or exposure change shifts foliage and fruit together and the thresholds keep their meaning.
    """

    apple_diameter_px: float | None = Field(None, gt=0)
    """expected apple diameter in the full image [px]; unset: fx * fruit_diameter_m / canopy_distance_m from
    the run's camera, or fallback_diameter_px when there is no camera (image folders in eval-detect)"""
    fruit_diameter_m: float = Field(0.080, gt=0)
    """typical fruit diameter [m] (the paper's 8.0 cm reference fruit)"""
    canopy_distance_m: float = Field(1.75, gt=0)
    """camera-to-canopy distance [m]: half the paper site's 3.5 m row spacing (the camera drives between rows)"""
    fallback_diameter_px: float = Field(59.0, gt=0)
    """expected diameter when neither apple_diameter_px nor a camera is given [px]: the median sqrt(w h) of
    the 9,813 boxes of the AppleBBCH81 training split (``orchard eval-detect`` prints this statistic)"""
    work_diameter_px: float = Field(15.0, gt=0)
    """the image is resized so the expected apple spans this many pixels before detection [px]; AP50 on the
    training split is flat from 12 to 18 px and drops by 0.07 at 9 px, and the work grows with its square"""
    decode_upscale_max: float = Field(1.1, ge=1)
    """a JPEG frame is decoded straight at 1/2, 1/4 or 1/8 of its size (libjpeg's DCT scaling, a fraction of a
    full decode's cost) when that is at most this many times smaller than the working image, and the detector
    then works on the decoded image as it is [-] (1: only reductions that keep the working resolution). At
    1280x720 (29 px apples) the working image is 0.51 of the frame: 1.1 decodes at 1/2 and works at 0.50, the
    apple at 14.6 px (AP50 on the training split is flat from 12 px)"""
    max_scale: float = Field(3.0, gt=0)
    """the working image is at most this many times the frame's size [-]: frames whose apples are smaller
    than work_diameter_px are upsampled (on the twin's 256x160 tiny preset, 6 px apples, AP50 rises from
    0.20 to 0.27), up to this cap on the cost"""
    seed_redness: float = Field(0.30, gt=0)
    """redness above the foliage reference that marks a blush seed pixel [-] (hysteresis high threshold)"""
    grow_redness: float = Field(0.15, gt=0)
    """redness above the foliage reference of pixels joined to a seed's region [-] (hysteresis low threshold)"""
    reference_range: OrderedRange = (-0.15, 0.05)
    """the foliage redness reference is clamped to this range [-] (a frame full of fruit cannot raise it)"""
    reference_default: float = -0.05
    """foliage redness reference used when under 5 % of the pixels are green-dominant (sky, close-ups) [-]"""
    peak_separation: float = Field(1.0, gt=0)
    """a distance-transform peak closer than this many inscribed radii to a stronger peak is the same fruit"""
    disc_grow: float = Field(1.25, gt=0)
    """a fruit's box covers its blob within this many inscribed radii of its peak [-]: a touching
    neighbour or an attached branch adds at most a quarter radius"""
    ring_outer: float = Field(1.3, gt=1)
    """outer radius of the isolation ring around a fruit's disc, in disc radii [-]: an isolated fruit has an
    empty ring, a branch or a leaf-split blob continues through it"""
    box_scale: float = Field(1.1, gt=0)
    """boxes are scaled about their centre by this factor: the blush mask stops short of the darker rim that
    annotators include (median true/mask box size 1.11 on the training split) [-]"""
    min_diameter: float = Field(0.27, ge=0)
    """candidates smaller than this fraction of the expected diameter are dropped [-] (0.4 % of the
    training split's true boxes are smaller: fruit cut by the tile border)"""
    max_diameter: float = Field(3.0, gt=0)
    """candidates larger than this multiple of the expected diameter are dropped [-] (the training split's
    largest true box is 2.26 times its median)"""
    score_weights: tuple[FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat] = (
        4.0452, 7.7447, -3.1581, -6.5571, -1.8155, 3.8842, -3.5904)
    """logistic weights of the score: bias, then mean redness, disc fill, ring occupancy, aspect ratio,
    log(diameter / expected), its square; fitted with ``orchard eval-detect TRAIN --fit-score`` (logistic
    regression of IoU >= 0.5 hits, bias shifted so the F1-optimal threshold of the fit set is 0.55)"""


class OnnxConfig(StageConfig):
    """A YOLO v5 / v8 / v9 detector exported to ONNX: the project's own trained model unless ``model_path`` names
    another (nothing is downloaded)."""

    model_path: str | None = None
    """path of the .onnx file; unset: the project's trained detector :data:`PROJECT_MODEL` (its 640x368 input
    is then the default input size)"""
    runtime: Literal["opencv", "onnxruntime"] = "onnxruntime"
    """inference engine: onnxruntime (CPU) or OpenCV DNN (cv2.dnn.readNetFromONNX). onnxruntime by default: on
    the project's model it needs 0.75x OpenCV DNN's CPU per frame, one thread each (AMD EPYC: the demo's 1,492
    frames 18.6 s against 25.0 s; 1280x720 at 2 workers 92.9 against 72.6 frames/s, ``bench.detect_track``),
    and the two runtimes' boxes agree within 1e-4 px and their scores within 1e-6"""
    yolo_version: Literal["auto", "v5", "v8", "v9"] = "auto"
    """output layout: v5 (1, N, 5 + nc) with objectness; v8/v9 (1, 4 + nc, N) without; auto: from the shape"""
    class_id: int = Field(0, ge=0)
    """class index of apples in the model (0 for a one-class apple model, 47 for COCO-80 models)"""
    num_classes: int | None = Field(None, ge=1)
    """number of classes of the model; unset: inferred from the output shape"""
    input_size: int = Field(640, ge=32)
    """side of the square letterboxed network input [px] (paper: 640); its width when input_height is set"""
    input_height: int | None = Field(None, ge=32)
    """height of a rectangular network input [px] (a model exported for one frame shape, e.g. the project's
    apple_det_512x320.onnx for the twin's 512x320 frames: no padding to compute); unset: square"""
    pad_value: int = Field(114, ge=0, le=255)
    """grey level of the letterbox padding (the YOLO convention)"""
    decode_upscale_max: float | None = Field(None, ge=1)
    """unset: every frame is decoded in full and the letterbox resizes it (bilinear, as the network was trained);
    set: a JPEG frame is decoded straight at 1/2, 1/4 or 1/8 of its size (libjpeg's DCT scaling) when that is at
    most this many times smaller than its letterboxed size in the network input [-]. At 1 a 1280x720 frame into
    the 640x368 input is decoded at 1/2 (640x360, the letterbox's own size: no resize). It saves CPU for some
    accuracy, since the DCT's low-pass is not the bilinear resampling the network learned from. The project's
    model on 1280x720 frames (one thread of an AMD EPYC): 3.3 ms for a full decode and 0.5 ms for the halving,
    2.0 ms for the 1/2 decode; AP50 at 1 on a twin orchard never trained on (seed 1005, 361 frames) 0.536 ->
    0.523 (precision 0.598 -> 0.573 at 0.39), on the 1,178 real training tiles at 320 px 0.888 -> 0.887"""
    threads: int = Field(1, ge=1)
    """onnxruntime intra-op threads per task (tasks already run in parallel on the Dask workers); OpenCV DNN
    uses OpenCV's process-wide thread pool instead"""

    @model_validator(mode="before")
    @classmethod
    def _project_model_input(cls, data: Any) -> Any:
        """Without ``model_path`` the input is the project model's 640x368; another size names another export."""
        if not isinstance(data, dict) or data.get("model_path") is not None:
            return data
        w, h = PROJECT_MODEL_INPUT
        size = (data.get("input_size", w), data.get("input_height", h))
        if size != (w, h):
            raise ValueError(f"input {size[0]} x {size[1]} px needs model_path: the project's model "
                             f"{PROJECT_MODEL.name} takes {w} x {h} (the other exports are in {PROJECT_MODEL.parent})")
        return {**data, "input_size": w, "input_height": h}

    @property
    def model_file(self) -> Path:
        """The model file this config runs: ``model_path`` (user home expanded), else :data:`PROJECT_MODEL`."""
        return Path(self.model_path).expanduser() if self.model_path else PROJECT_MODEL


class DetectConfig(StageConfig):
    """Detect: frames -> apple boxes (x1, y1, x2, y2, score) per frame, after threshold and NMS."""

    backend: BackendName = "onnx"
    """detector: 'onnx' (a YOLO-style network exported to ONNX, by default the project's trained model) or
    'color' (the classical colour/shape detector, which needs no weights)"""
    conf_threshold: float = Field(PAPER_CONF, ge=0, le=1)
    """detections with a lower score are dropped; unset: 0.39 for the project's trained model (its validation
    best F1), else the paper's tau_conf = 0.55"""
    nms_iou: float = Field(0.45, gt=0, le=1)
    """non-maximum suppression IoU threshold (paper: tau_nms = 0.45)"""
    max_detections: int = Field(1000, ge=1)
    """at most this many detections per frame, best first [count]"""
    row_groups_per_task: int = Field(1, ge=1)
    """frames row groups (64 frames each by default) read and processed by one partition task [count]"""
    min_decodable_share: float = Field(0.5, ge=0, le=1)
    """the stage fails when a smaller share of the frames decodes to an image [-] (ingest flags the frames it
    can tell are broken; this catches the rest; with 0 only a run without any decodable frame fails)"""
    color: ColorConfig = ColorConfig()
    """parameters of the colour/shape backend"""
    onnx: OnnxConfig = OnnxConfig()
    """parameters of the ONNX (YOLO) backend"""

    @model_validator(mode="before")
    @classmethod
    def _operating_threshold(cls, data: Any) -> Any:
        """An unset ``conf_threshold`` is the project model's operating point when that model runs."""
        if not isinstance(data, dict) or "conf_threshold" in data:
            return data
        onnx = data.get("onnx") or {}
        model = onnx.model_path if isinstance(onnx, OnnxConfig) else onnx.get("model_path")
        project = data.get("backend", "onnx") == "onnx" and model is None
        return {**data, "conf_threshold": PROJECT_MODEL_CONF if project else PAPER_CONF}
