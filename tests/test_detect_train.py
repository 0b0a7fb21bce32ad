"""The trained detector's pieces: targets, the crop warp, the validation split, and an ONNX export that the
``onnx`` backend reads exactly as torch computes it."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

from stages.detect.train.augment import AugmentSettings, keep_visible, warp_crop
from stages.detect.train.data import Sample, photo_of, split_groups
from stages.detect.train.model import STRIDE, AppleNet, Arch, YoloLayout
from stages.detect.train.targets import crop_targets

SMALL = Arch(stem=4, s4=8, s8=8, s16=8, neck=8)


def test_targets_peak_at_each_centre_and_regress_the_box():
    boxes = np.array([[10.0, 12.0, 42.0, 40.0], [60.0, 60.0, 70.0, 74.0]])
    heat, box, weight = crop_targets(boxes, 96)
    for b in boxes:
        i, j = int((b[1] + b[3]) / 2 // STRIDE), int((b[0] + b[2]) / 2 // STRIDE)
        assert heat[i, j] == pytest.approx(1.0)
        np.testing.assert_allclose(box[:, i, j], b)
        assert weight[i, j] == pytest.approx(1.0)
    # away from every box there is neither a centre nor a box to regress
    assert heat[0, -1] < 1e-6 and weight[0, -1] == 0
    assert (heat < 1).sum() == heat.size - 2


def test_warp_crop_moves_boxes_with_the_pixels():
    """A white rectangle's box follows it through scale, offset and mirror: its white pixels span the box."""
    image = np.zeros((120, 160, 3), np.uint8)
    image[30:60, 40:100] = 255
    box = np.array([[40.0, 30.0, 100.0, 60.0]])
    settings = AugmentSettings(scale_range=(0.8, 1.25), hflip=0.5, min_visible=0.99)
    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(12):
        crop, b = warp_crop(image, box, 128, 1.0, rng, settings)
        if not len(b):
            continue
        seen += 1
        ys, xs = np.nonzero(crop[..., 0] > 127)
        # bilinear resampling moves an edge by at most one output pixel (the edge's half-covered pixel)
        np.testing.assert_allclose([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], b[0], atol=1.0)
    assert seen >= 3


def test_keep_visible_drops_mostly_cut_boxes():
    kept = keep_visible(np.array([[-5.0, 0, 15, 10], [-15.0, 0, 5, 10]]), 32, 0.5)
    np.testing.assert_allclose(kept, [[0, 0, 15, 10]])


def test_split_holds_out_whole_photos_and_orchards():
    img = np.zeros((4, 4, 3), np.uint8)
    names = [f"DSC_{p}_ab_{k}.jpg" for p in range(10) for k in range(3)]
    samples = [Sample(img, np.zeros((0, 4)), "real", photo_of(n)) for n in names]
    samples += [Sample(img, np.zeros((0, 4)), "twin", str(s)) for s in (1002, 1003, 1004) for _ in range(2)]
    train, val = split_groups(samples, 0.2, np.random.default_rng(0))
    assert {(s.source, s.group) for s in train}.isdisjoint({(s.source, s.group) for s in val})
    assert len({s.group for s in val if s.source == "real"}) == 2
    assert len({s.group for s in val if s.source == "twin"}) == 1
    assert photo_of("DSC_1047_17kv1r21k_10.jpg") == "DSC_1047_17kv1r21k"


def _random_bn(net: AppleNet) -> AppleNet:
    """Non-trivial BatchNorm statistics, so that folding them into the convolutions is actually tested."""
    g = torch.Generator().manual_seed(1)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.copy_(torch.rand(m.num_features, generator=g) * 0.2 - 0.1)
            m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.5)
            m.weight.data.copy_(torch.rand(m.num_features, generator=g) + 0.5)
    return net.eval()


@pytest.mark.parametrize("runtime", ["opencv", "onnxruntime"])
def test_export_matches_torch(tmp_path, runtime):
    """The exported YOLO-layout ONNX gives torch's boxes and scores in either runtime."""
    if runtime == "onnxruntime":
        pytest.importorskip("onnxruntime")
    from stages.common.onnxmodel import load_runner
    from stages.detect.train.export import export_onnx

    torch.manual_seed(0)
    net = _random_bn(AppleNet(SMALL))
    w, h = 96, 64
    path = tmp_path / "m.onnx"
    export_onnx(net, w, h, path)
    blob = np.random.default_rng(0).uniform(0, 1, (1, 3, h, w)).astype(np.float32)
    with torch.no_grad():
        want = YoloLayout(net, w, h).eval()(torch.from_numpy(blob)).numpy()
    got = load_runner(str(path), runtime, 1, "test")(blob)
    assert got.shape == want.shape == (1, 5, (w // STRIDE) * (h // STRIDE))
    # float32 through a dozen layers: relative error ~1e-5; boxes are up to a few hundred px, scores in [0, 1]
    np.testing.assert_allclose(got, want, rtol=1e-3, atol=1e-3)


def test_onnx_backend_returns_what_validation_scores(tmp_path):
    """The backend (letterbox at a rectangular input, OpenCV DNN, decode, NMS) returns the boxes and scores
    that training's validation computes with torch for the same image and network."""
    from stages.detect.backends import make_detector
    from stages.detect.config import DetectConfig, OnnxConfig
    from stages.detect.train.export import export_onnx
    from stages.detect.train.train import predict

    torch.manual_seed(0)
    net = _random_bn(AppleNet(SMALL))
    with torch.no_grad():
        net.heat.bias.fill_(0.0)  # scores around 0.5, so that many cells pass the threshold
    path = tmp_path / "m.onnx"
    export_onnx(net, 96, 64, path)
    image = np.random.default_rng(2).integers(0, 255, (100, 160, 3), np.uint8)   # letterboxed with padding
    cfg = DetectConfig(backend="onnx", conf_threshold=0.3, onnx=OnnxConfig(model_path=str(path), input_size=96,
                                                                            input_height=64))
    got = make_detector(cfg).detect(image)
    want = predict(net, image, (96, 64), conf=0.3, nms_iou=cfg.nms_iou)
    assert len(want) >= 5 and len(got) == len(want)
    # the two runtimes differ by float32 rounding (~1e-4 relative): far below a pixel and a score step
    np.testing.assert_allclose(got.boxes, want.boxes, atol=0.05)
    np.testing.assert_allclose(got.scores, want.scores, atol=1e-4)
