"""Evaluation sets of ``eval-detect``: a twin folder's bag through the reader passed in, and labelled folders."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from schemas import sensors as ss
from stages.detect.datasets import read_image
from stages.detect.evaluation_set import is_twin, load_evaluation_set

H, W = 40, 60
BOXES = {0: [(10.0, 5.0, 14.0, 8.0)], 1: [], 2: [(20.0, 10.0, 10.0, 10.0), (40.0, 20.0, 6.0, 6.0)],
         3: [(1.0, 2.0, 3.0, 4.0)], 4: []}
"""MOT truth per frame id: boxes ``x, y, w, h`` [px]"""


def _jpeg(value: int) -> bytes:
    return cv2.imencode(".jpg", np.full((H, W, 3), value, np.uint8))[1].tobytes()


def _frames(ids) -> pa.Table:
    return ss.FRAMES.table({"frame_id": list(ids), "stamp_ns": [10 * i for i in ids], "encoding": ["jpeg"] * len(ids),
                            "width_px": [W] * len(ids), "height_px": [H] * len(ids),
                            "image": [_jpeg(40 * i) for i in ids], "path": [None] * len(ids)})


CAMERA = ss.CAMERA.table({"camera_frame": ["cam"], "width_px": [W], "height_px": [H], "fx_px": [50.0],
                          "fy_px": [50.0], "cx_px": [29.5], "cy_px": [19.5], "distortion_model": ["none"],
                          "distortion": [[]]})


@pytest.fixture
def twin(tmp_path):
    """A twin folder as ``orchard sim`` lays it out: truth/scene.json naming the bag, truth/mot/gt/gt.txt."""
    root = tmp_path / "twin"
    (root / "truth" / "mot" / "gt").mkdir(parents=True)
    (root / "truth" / "scene.json").write_text(json.dumps({"bag": "orchard.bag"}))
    rows = [f"{f + 1},{k + 1},{x},{y},{w},{h},1,1,1.0" for f, bs in BOXES.items() for k, (x, y, w, h) in enumerate(bs)]
    (root / "truth" / "mot" / "gt" / "gt.txt").write_text("\n".join(rows) + "\n")
    return root


def _reader(calls: list):
    """A stand-in for ingest's camera reader: two frames chunks, then the camera and other outputs."""
    def read(bag):
        calls.append(bag)
        yield "frames", _frames([0, 1, 2])
        yield "frames", _frames([3, 4])
        yield "camera", CAMERA
        yield "gnss", ss.GNSS.empty()
        yield "ingest_report", {}
    return read


def _never(bag):
    raise AssertionError(f"a labelled folder needs no bag reader (asked for {bag})")


def test_a_twin_folder_reads_its_bag_through_the_reader(twin, tmp_path):
    calls: list = []
    work = tmp_path / "work"
    work.mkdir()
    data = load_evaluation_set(twin, read_camera=_reader(calls), workdir=work)
    assert is_twin(twin) and calls == [twin / "orchard.bag"]
    assert data.camera.equals(CAMERA)
    # one row group per frames chunk read, every frame of the bag an item with the MOT boxes of frame id + 1
    assert pq.ParquetFile(work / "frames.parquet").metadata.num_row_groups == 2
    assert [x.name for x in data.items] == [f"{f + 1:06d}" for f in BOXES]
    for item, (f, boxes) in zip(data.items, BOXES.items(), strict=True):
        xywh = np.asarray(boxes, np.float64).reshape(-1, 4)
        np.testing.assert_array_equal(item.boxes, np.c_[xywh[:, :2], xywh[:, :2] + xywh[:, 2:]])
        image, _ = read_image(item)
        # JPEG of a flat grey image: the decoded mean is within 1 grey level of the value written
        assert image.shape == (H, W, 3) and abs(image.mean() - 40 * f) < 1


def test_stride_then_limit(twin, tmp_path):
    data = load_evaluation_set(twin, stride=2, limit=2, read_camera=_reader([]), workdir=tmp_path)
    # frames 0, 2, 4 by stride 2; the first two of them
    assert [x.name for x in data.items] == ["000001", "000003"]
    assert len(load_evaluation_set(twin, stride=2, limit=0, read_camera=_reader([]), workdir=tmp_path).items) == 3


def test_a_labelled_folder_needs_no_reader(tmp_path):
    root = tmp_path / "yolo"
    (root / "images").mkdir(parents=True)
    for name in ("b", "a"):
        cv2.imwrite(str(root / "images" / f"{name}.png"), np.zeros((H, W, 3), np.uint8))
    (root / "images" / "a.txt").write_text("0 0.5 0.5 0.2 0.4\n")
    data = load_evaluation_set(root, read_camera=_never, workdir=tmp_path)
    assert not is_twin(root) and data.camera is None
    assert [x.name for x in data.items] == ["a.png", "b.png"]
    np.testing.assert_allclose(data.items[0].boxes_px(W, H), [[0.4 * W, 0.3 * H, 0.6 * W, 0.7 * H]])
