"""The detect stage end to end on a small FRAMES artifact: partitions, bad frames, empty runs, camera scale."""

from __future__ import annotations

import pickle
from concurrent.futures import ThreadPoolExecutor
from functools import partial

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from schemas import sensors as ss
from schemas.errors import InputDataError, InputNotFoundError
from schemas.perception import DETECTIONS
from schemas.table import TableRef
from stages.common.boxes import iou_matrix
from stages.detect import detect, detect_partition
from stages.detect.config import ColorConfig, DetectConfig, OnnxConfig
from tests.worlds.detect import canopy, truth

H, W = 240, 320
D = 40.0
APPLES = {0: [(80, 80, 20.0), (220, 150, 20.0)], 3: [(160, 120, 20.0)], 4: [(60, 180, 20.0)],
          6: [(100, 60, 20.0), (250, 70, 20.0), (170, 190, 20.0)]}
"""frame id -> apples (cx, cy, r) [px]; frames 1 and 5 are undecodable, frame 2 has no apple"""


def _frames(tmp_path, rows_per_group=3):
    rows = []
    for fid in range(7):
        img = canopy(H, W, APPLES.get(fid, []), seed=10 + fid, branch=False)
        row = {"frame_id": fid, "stamp_ns": 1_000_000_000 + fid * 33_333_333, "width_px": W, "height_px": H,
               "encoding": "jpeg", "image": None, "path": None}
        if fid == 1:
            row["image"] = b"\xff\xd8 truncated jpeg"
        elif fid == 3:
            f = tmp_path / "frame3.png"
            cv2.imwrite(str(f), img)
            row.update(encoding="png", path=str(f))
        elif fid == 4:
            row.update(encoding=f"raw:bgr8:{W * 3}", image=img.tobytes())
        elif fid == 5:
            row.update(path=str(tmp_path / "missing.jpg"))
        else:
            row["image"] = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
        rows.append(row)
    table = ss.FRAMES.table({k: [r[k] for r in rows] for k in ss.FRAMES.names})
    path = tmp_path / "frames.parquet"
    pq.write_table(table, path, row_group_size=rows_per_group)
    return TableRef(str(path), ss.FRAMES)


CFG = DetectConfig(backend="color", color=ColorConfig(apple_diameter_px=D))


def test_detect_reports_bad_and_empty_frames(tmp_path):
    ref = _frames(tmp_path)
    assert ref.num_row_groups == 3  # 7 frames in groups of 3: three partitions
    out = detect(ref, config=CFG)
    det, rep = out["detections"], out["detect_report"]
    DETECTIONS.validate(det)
    assert rep["tasks"] == 3 and rep["frames"] == 7 and rep["frames_decoded"] == 5
    assert rep["undecodable_frames"] == {"count": 2, "first_frame_ids": [1, 5]}
    assert rep["frames_without_detections"] == {"count": 1, "first_frame_ids": [2]}
    assert rep["apple_diameter_source"] == "config" and rep["apple_diameter_px"] == D
    fid = det.column("frame_id").to_numpy()
    assert rep["detections"] == len(fid) == sum(len(a) for a in APPLES.values())
    boxes = np.stack([det.column(c).to_numpy() for c in ("x1_px", "y1_px", "x2_px", "y2_px")], 1)
    scores = det.column("score").to_numpy()
    for f, apples in APPLES.items():
        sel = fid == f
        assert sel.sum() == len(apples), f"frame {f}"
        assert (iou_matrix(boxes[sel], truth(apples)).max(0) >= 0.5).all(), f"frame {f}"
        assert det.column("det_id").to_numpy()[sel].tolist() == list(range(len(apples)))
        assert (np.diff(scores[sel]) <= 0).all()  # best first
    assert (det.column("class_id").to_numpy() == 0).all()
    # detections per frame over the decoded frames: 2, 0, 1, 1, 3
    assert rep["detections_per_frame"] == {"mean": 7 / 5, "median": 1.0, "max": 3}


def test_partitions_give_the_same_answer_in_any_map(tmp_path):
    ref = _frames(tmp_path, rows_per_group=2)
    serial = detect(ref, config=CFG)

    def threads(fn, items):
        with ThreadPoolExecutor(2) as ex:
            return list(ex.map(fn, items))

    grouped = CFG.model_copy(update={"row_groups_per_task": 3})
    for cfg, pmap in ((CFG, threads), (grouped, threads)):
        par = detect(ref, config=cfg, pmap=pmap)
        assert par["detections"].equals(serial["detections"])
        assert par["detect_report"]["frames_without_detections"] == serial["detect_report"]["frames_without_detections"]
    assert detect(ref, config=grouped)["detect_report"]["tasks"] == 2  # 4 row groups, 3 per task
    # a partition task must survive pickling for Dask process / cluster workers
    task = pickle.loads(pickle.dumps(partial(detect_partition, ref, CFG)))
    assert task((0, 1))["frames"] == 2


def test_empty_run(tmp_path):
    path = tmp_path / "frames.parquet"
    pq.write_table(ss.FRAMES.empty(), path)
    out = detect(TableRef(str(path), ss.FRAMES), config=CFG)
    assert out["detections"].num_rows == 0
    DETECTIONS.validate(out["detections"])
    rep = out["detect_report"]
    assert rep["frames"] == 0 and rep["detections"] == 0
    assert rep["detections_per_frame"] is None and rep["score"] is None


def test_undecodable_frames_are_counted_and_too_many_fail(tmp_path):
    table = ss.FRAMES.table({"frame_id": [0, 1], "stamp_ns": [0, 1], "encoding": ["jpeg", "jpeg"],
                             "width_px": [W, W], "height_px": [H, H], "image": [b"junk", b""], "path": [None, None]})
    path = tmp_path / "frames.parquet"
    pq.write_table(table, path)
    ref = TableRef(str(path), ss.FRAMES)
    with pytest.raises(InputDataError, match=r"^0 of 2 frames decodable, below detect.min_decodable_share 0.5; "
                                             r"first: frame 0, encoding 'jpeg', 320x240 px"):
        detect(ref, config=CFG)
    # with the floor at 0 a run without any decodable frame still fails; the report counts them otherwise
    with pytest.raises(InputDataError, match="0 of 2 frames decodable"):
        detect(ref, config=CFG.model_copy(update={"min_decodable_share": 0.0}))


def test_expected_size_from_the_camera(tmp_path):
    ref = _frames(tmp_path)
    camera = ss.CAMERA.table({"camera_frame": ["cam"], "width_px": [W], "height_px": [H], "fx_px": [875.0],
                              "fy_px": [875.0], "cx_px": [160.0], "cy_px": [120.0], "distortion_model": ["none"],
                              "distortion": [[]]})
    out = detect(ref, camera, config=DetectConfig(backend="color"))
    rep = out["detect_report"]
    # fx * fruit diameter / canopy distance = 875 * 0.080 / 1.75 = 40 px, the apples' diameter
    assert rep["apple_diameter_source"] == "camera"
    assert rep["apple_diameter_px"] == pytest.approx(875 * 0.080 / 1.75)
    assert rep["detections"] == sum(len(a) for a in APPLES.values())
    assert detect(ref, config=DetectConfig(backend="color"))["detect_report"]["apple_diameter_source"] == "fallback"


def test_missing_model_is_a_config_error_not_a_bad_frame(tmp_path):
    ref = _frames(tmp_path)
    cfg = DetectConfig(backend="onnx", onnx=OnnxConfig(model_path=str(tmp_path / "nope.onnx")))
    with pytest.raises(InputNotFoundError, match="nope.onnx"):
        detect(ref, config=cfg)
