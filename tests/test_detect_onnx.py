"""The ONNX backend is exact: a tiny exported model's known boxes come back within 1 px after letterbox + NMS.

The model and its frame are tests/worlds/onnx.py (the ``onnx_world`` fixture, one per frame size).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from schemas.errors import ConfigError, InputNotFoundError
from stages.common.boxes import iou_matrix
from stages.detect.backends import make_detector
from stages.detect.config import DetectConfig, OnnxConfig

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

from tests.worlds.onnx import APPLE, NC, TRUE  # noqa: E402  (after the import skips: the world needs torch)


def _config(path, runtime, version, **kw):
    return DetectConfig(backend="onnx", onnx=OnnxConfig(model_path=str(path), runtime=runtime, yolo_version=version,
                                                        class_id=APPLE), **kw)


@pytest.mark.parametrize("runtime", ["opencv", "onnxruntime"])
@pytest.mark.parametrize("layout,version", [("v5", "v5"), ("v8", "v8"), ("v8", "v9"), ("v5", "auto"), ("v8", "auto")])
def test_known_boxes_come_back_within_one_pixel(onnx_world, runtime, layout, version):
    if runtime == "onnxruntime":
        pytest.importorskip("onnxruntime")
    frame, models = onnx_world
    d = make_detector(_config(models[layout], runtime, version)).detect(frame)
    want = np.array([b for b, _ in TRUE], float)
    assert len(d) == len(TRUE), f"kept {d.boxes.round(1).tolist()}"
    # best first: scores are the class-score scales (objectness 1 for v5) times a red value of 1.0
    np.testing.assert_allclose(d.scores, [s for _, s in TRUE], atol=1e-5)
    np.testing.assert_allclose(d.boxes, want, atol=1.0)


def test_a_jpeg_frame_is_decoded_as_small_as_the_network_input_takes_it(onnx_world):
    """With ``onnx.decode_upscale_max`` 1, 1280x720 into the 640 px input is decoded at 1/2 (the letterbox's
    own 640x360), 1000x563 (gain 0.64) in full; the boxes found in the reduced decode come back in frame
    pixels, as from the whole frame."""
    import cv2

    from stages.detect.stage import decode_for

    pytest.importorskip("onnxruntime")
    frame, models = onnx_world
    h, w = frame.shape[:2]
    cfg = _config(models["v8"], "onnxruntime", "v8")
    assert make_detector(cfg).reduction_for(w, h) == 1  # by default every frame is decoded in full
    det = make_detector(cfg.model_copy(update={"onnx": cfg.onnx.model_copy(update={"decode_upscale_max": 1.0})}))
    r = 2 if (w, h) == (1280, 720) else 1
    assert det.reduction_for(w, h) == r
    ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 95])
    image, size = decode_for(det, "jpeg", w, h, jpeg.tobytes(), None)
    assert image.shape[:2] == (-(-h // r), -(-w // r)) and size == (w, h)
    d = det.detect(image, size)
    assert len(d) == len(TRUE), f"kept {d.boxes.round(1).tolist()}"
    # a reduced pixel covers r frame pixels: the boxes come back on the frame's grid
    np.testing.assert_allclose(d.boxes, np.array([b for b, _ in TRUE], float), atol=1.0)


def test_the_decode_reduction_keeps_the_network_input_resolution():
    """The project's 640x368 model: with ``decode_upscale_max`` 1 a frame decodes smaller only by factors that keep
    it at least the letterbox's size, and by more when the network may see it upsampled."""
    pytest.importorskip("onnxruntime")
    det = make_detector(DetectConfig(onnx=OnnxConfig(decode_upscale_max=1.0)))
    assert [det.reduction_for(w, h) for w, h in ((512, 320), (1280, 720), (1279, 720), (2560, 1440), (5120, 2880),
                                                  (10240, 5760))] == [1, 2, 1, 4, 8, 8]
    loose = make_detector(DetectConfig(onnx=OnnxConfig(decode_upscale_max=2.0)))
    # 1024x640 has gain 0.575: halved, the network would see it upsampled 1.15 times
    assert [det.reduction_for(1024, 640)] + [loose.reduction_for(w, h) for w, h in ((1024, 640), (1280, 720))] == \
        [1, 2, 4]


def test_detection_cap_keeps_the_best(onnx_world):
    frame, models = onnx_world
    d = make_detector(_config(models["v8"], "opencv", "v8", max_detections=2)).detect(frame)
    np.testing.assert_allclose(d.boxes, np.array([b for b, _ in TRUE[:2]], float), atol=1.0)


def test_nms_threshold_is_the_configured_one(onnx_world):
    frame, models = onnx_world
    # at IoU 0.3 the fourth box (IoU 0.389 with the third, lower score) is suppressed too
    d = make_detector(_config(models["v8"], "opencv", "v8", nms_iou=0.3)).detect(frame)
    assert len(d) == 3
    assert iou_matrix(d.boxes, np.array([TRUE[3][0]], float)).max() < 0.5


def test_config_errors_name_the_field(onnx_world, tmp_path):
    _, models = onnx_world
    with pytest.raises(ValueError, match="320 x 368 px needs model_path"):
        OnnxConfig(input_size=320)  # the project's model takes 640x368: another input names another export
    with pytest.raises(InputNotFoundError, match="missing.onnx"):
        make_detector(_config(tmp_path / "missing.onnx", "opencv", "auto"))
    frame = np.zeros((720, 1280, 3), np.uint8)
    bad = DetectConfig(backend="onnx", onnx=OnnxConfig(model_path=str(models["v8"]), class_id=NC))
    with pytest.raises(ConfigError, match="class_id"):
        make_detector(bad).detect(frame)
    wrong_nc = DetectConfig(backend="onnx", onnx=OnnxConfig(model_path=str(models["v8"]), num_classes=80))
    with pytest.raises(ConfigError, match="num_classes"):
        make_detector(wrong_nc).detect(frame)


def test_eval_detect_with_an_onnx_model(onnx_world, tmp_path, capsys):
    """``orchard eval-detect --model``: the fake model's boxes score P = R = AP = 1 against YOLO labels."""
    import json

    import cv2

    from pipeline.cli import main

    frame, models = onnx_world
    h, w = frame.shape[:2]
    (tmp_path / "images").mkdir()
    (tmp_path / "labels").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "f0.png"), frame)
    lines = [f"{APPLE} {(x1 + x2) / 2 / w} {(y1 + y2) / 2 / h} {(x2 - x1) / w} {(y2 - y1) / h}"
             for (x1, y1, x2, y2), _ in TRUE]
    (tmp_path / "labels" / "f0.txt").write_text("\n".join(lines) + "\n")
    out_json = tmp_path / "m.json"
    capsys.readouterr()
    rc = main(["eval-detect", str(tmp_path), "--model", str(models["v5"]), "--class-id", str(APPLE),
               "--runtime", "onnxruntime", "--json", str(out_json)])
    assert rc == 0, capsys.readouterr().err
    m = json.loads(out_json.read_text())
    assert (m["tp"], m["fp"], m["fn"]) == (len(TRUE), 0, 0)
    assert m["ap"] == pytest.approx(1.0)


class YoloLike(torch.nn.Module):
    """A randomly initialised network with the op set of a YOLOv8 export: Conv, SiLU, MaxPool, Resize, Concat,
    Split, a DFL (Softmax over 16 bins, weighted sum), Sigmoid, Reshape and Transpose; output (1, 4 + nc, N)."""

    def __init__(self, nc=2, bins=16):
        super().__init__()
        torch.manual_seed(0)
        self.stem = torch.nn.Conv2d(3, 8, 3, stride=8, padding=1)
        self.down = torch.nn.Conv2d(8, 16, 3, stride=2, padding=1)
        self.pool = torch.nn.MaxPool2d(5, stride=1, padding=2)
        self.head = torch.nn.Conv2d(24, 4 * bins + nc, 1)
        self.nc, self.bins = nc, bins
        self.register_buffer("proj", torch.arange(bins, dtype=torch.float32))
        g = (torch.arange(80, dtype=torch.float32) + 0.5) * 8.0  # anchor centres of the stride-8 grid
        self.register_buffer("anchor", torch.stack([g.repeat(80), g.repeat_interleave(80)])[None])

    def forward(self, x):
        a = torch.nn.functional.silu(self.stem(x))                     # (1, 8, 80, 80)
        b = self.pool(torch.nn.functional.silu(self.down(a)))          # (1, 16, 40, 40)
        up = torch.nn.functional.interpolate(b, scale_factor=2.0, mode="nearest")
        y = self.head(torch.cat([a, up], 1)).flatten(2)                # (1, 64 + nc, 6400)
        box, cls = y.split([4 * self.bins, self.nc], 1)
        dist = (box.view(1, 4, self.bins, -1).softmax(2) * self.proj.view(1, 1, -1, 1)).sum(2)  # (1, 4, N)
        xy = self.anchor + 4.0 * (dist[:, 2:] - dist[:, :2])
        wh = 8.0 * (dist[:, :2] + dist[:, 2:]) + 16.0
        return torch.cat([xy, wh, cls.sigmoid()], 1)


def test_opencv_and_onnxruntime_agree_on_a_yolo_like_graph(tmp_path):
    """OpenCV 5 DNN parses the op set of real YOLOv8 exports and matches onnxruntime on it."""
    pytest.importorskip("onnxruntime")
    path = tmp_path / "yolo_like.onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(YoloLike().eval(), (torch.zeros(1, 3, 640, 640),), str(path), dynamo=False,
                          input_names=["images"], output_names=["output0"], opset_version=17)
    from stages.detect.onnx import OpenCvRunner, OrtRunner

    blob = np.random.default_rng(0).uniform(0, 1, (1, 3, 640, 640)).astype(np.float32)
    with torch.no_grad():
        want = YoloLike().eval()(torch.from_numpy(blob)).numpy()
    a, b = OpenCvRunner(str(path), 1)(blob), OrtRunner(str(path), 1)(blob)
    assert a.shape == b.shape == want.shape == (1, 4 + 2, 6400)
    np.testing.assert_allclose(a, want, atol=1e-3)
    np.testing.assert_allclose(b, want, atol=1e-3)
    frame = np.random.default_rng(1).integers(0, 255, (480, 640, 3), np.uint8)
    dets = [make_detector(DetectConfig(backend="onnx", conf_threshold=0.5, onnx=OnnxConfig(
        model_path=str(path), runtime=rt, class_id=1))).detect(frame) for rt in ("opencv", "onnxruntime")]
    assert len(dets[0]) == len(dets[1]) >= 10  # anchors all over the grid survive NMS
    np.testing.assert_allclose(dets[0].boxes, dets[1].boxes, atol=0.05)
    np.testing.assert_allclose(dets[0].scores, dets[1].scores, atol=1e-4)


def test_the_default_detector_is_the_projects_trained_model():
    """With no detect settings a run detects with the committed model at its own input and threshold, and the
    colour detector is one field away (issue 12: the trained model is the default for field runs)."""
    from stages.detect.config import PAPER_CONF, PROJECT_MODEL, PROJECT_MODEL_CONF

    d = DetectConfig()
    assert (d.backend, d.onnx.model_file, d.onnx.input_size, d.onnx.input_height) == ("onnx", PROJECT_MODEL, 640, 368)
    assert d.conf_threshold == PROJECT_MODEL_CONF
    assert make_detector(d).where == str(PROJECT_MODEL)
    # the operating point follows the model: another model or the colour detector keep the paper's 0.55
    assert DetectConfig(backend="color").conf_threshold == PAPER_CONF
    assert DetectConfig(onnx={"model_path": "other.onnx"}).conf_threshold == PAPER_CONF
    assert DetectConfig(onnx={"model_path": "other.onnx"}).onnx.input_height is None
    assert DetectConfig(conf_threshold=0.5).conf_threshold == 0.5
