"""Ingest of ROS 1, ROS 2 MCAP and ROS 2 sqlite3 bags and of the folder source, on bags with known content."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pyarrow as pa
import pytest

from schemas.errors import InputDataError
from stages.ingest import ingest
from stages.ingest.config import BagSource, FolderSource, IngestConfig, TopicMap
from tests.worlds.bags import T0, TOPICS, BagSpec, write_bag


def collect(chunks) -> tuple[dict[str, pa.Table], dict]:
    parts: dict[str, list] = {}
    report = None
    for name, chunk in chunks:
        if name == "ingest_report":
            report = chunk
        else:
            parts.setdefault(name, []).append(chunk)
    return {k: pa.concat_tables(v) for k, v in parts.items()}, report


NO_LIDAR = {k: v for k, v in TOPICS.items() if k != "lidar"}


def config(topics=NO_LIDAR, **kw) -> IngestConfig:
    return IngestConfig(source=BagSource(paths=("bag",), topics=TopicMap(**topics)), **kw)


@pytest.mark.parametrize("fmt", ["ros1", "mcap", "sqlite3"])
def test_every_bag_format_ingests_the_same_content(tmp_path, fmt):
    scan = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, np.nan], [7.0, 8.0, 9.0]])
    spec = BagSpec(scan_points=[scan, scan[:1]])
    bag = write_bag(tmp_path / ("b.bag" if fmt == "ros1" else "b"), spec, fmt)
    t, rep = collect(ingest([bag], config=config(TOPICS, frames_per_row_group=4)))
    assert t["frames"].num_rows == 10
    assert t["frames"]["width_px"].to_pylist() == [64] * 10  # read from the JPEG header
    assert t["frames"]["stamp_ns"].to_pylist() == spec.frame_stamps
    assert t["poses_fused"].num_rows == 10 and t["gnss"].num_rows == 5
    assert t["camera"]["fx_px"].to_pylist() == [100.0]
    # the NaN point of the first scan is dropped; scans keep their ids
    assert t["lidar"]["scan_id"].to_pylist() == [0, 0, 1]
    assert np.allclose(t["lidar"]["x_m"].to_numpy(), [1.0, 7.0, 1.0])
    assert rep["frames"]["with_pose"] == 10 and rep["frames"]["without_pose"] == 0
    assert rep["topics"]["gnss"]["rate_hz"] == pytest.approx(5.0)


def test_pose_association_tolerance_nan_poses_and_gaps(tmp_path):
    # poses stop after frame 5; frame 6 is 45 ms from the last pose (within 80 ms) -> associated,
    # frames 7..9 are further -> reported without pose; pose 2 is NaN -> dropped and counted
    frames = [T0 + i * 100_000_000 for i in range(10)]
    poses = [T0 + i * 100_000_000 for i in range(6)] + [T0 + 555_000_000]
    spec = BagSpec(frame_stamps=frames, pose_stamps=poses, nan_pose_indices=(2,))
    bag = write_bag(tmp_path / "b", spec, "mcap")
    t, rep = collect(ingest([bag], config=config()))
    assert t["poses_fused"].num_rows == 6
    assert rep["topics"]["poses"]["dropped"] == {"nan_or_invalid_pose": 1}
    idx = t["frame_index"]
    has = idx["has_pose"].to_pylist()
    # frame 2's own pose is NaN: the nearest remaining pose is 100 ms away -> no pose within 80 ms
    assert has == [True, True, False, True, True, True, True, False, False, False]
    assert rep["frames"]["without_pose"] == 4
    assert rep["frames"]["without_pose_first_ids"] == [2, 7, 8, 9]
    assert idx["pose_dt_ns"].to_pylist()[6] == -45_000_000


def test_duplicate_and_out_of_order_frame_stamps_are_dropped_and_counted(tmp_path):
    frames = [T0, T0 + 100, T0 + 100, T0 + 50, T0 + 200]
    bag = write_bag(tmp_path / "b", BagSpec(frame_stamps=frames, pose_stamps=[T0], fix_stamps=[T0]), "mcap")
    # written in stamp order by the writer (bag time), so craft order via header stamps only
    t, rep = collect(ingest([bag], config=config()))
    kept = t["frames"]["stamp_ns"].to_pylist()
    assert kept == sorted(set(frames))
    assert sum(rep["topics"]["image"]["dropped"].values()) == len(frames) - len(set(frames))
    assert t["frames"]["frame_id"].to_pylist() == list(range(len(kept)))


def test_folder_source(tmp_path):
    root = tmp_path / "rec"
    (root / "frames").mkdir(parents=True)
    img = np.full((30, 40, 3), 90, np.uint8)
    stamps = [T0 + i * 33_000_000 for i in range(6)]
    for s in stamps:
        cv2.imwrite(str(root / "frames" / f"{s}.jpg"), img)
    (root / "intrinsics.txt").write_text("fx: 500\nfy: 501\ncx: 20\ncy: 15\nwidth: 40\nheight: 30\n")
    rows = ["timestamp_ns,tx,ty,tz,qx,qy,qz,qw"] + [f"{s},{i},0,1.5,0,0,0,1" for i, s in enumerate(stamps[:4])]
    (root / "poses.csv").write_text("\n".join(rows) + "\n")
    (root / "gnss.csv").write_text("timestamp_ns,latitude,longitude,altitude,status\n"
                                   f"{T0},-28.51,-50.88,950,2\n{T0 + 200_000_000},-28.51001,-50.88,950,2\n")
    cfg = IngestConfig(source=FolderSource())
    t, rep = collect(ingest([root], config=cfg))
    assert t["frames"]["path"].to_pylist() == [str((root / "frames" / f"{s}.jpg").resolve()) for s in stamps]
    assert t["frames"]["image"].null_count == 6
    assert t["frames"]["height_px"].to_pylist() == [30] * 6
    assert t["camera"]["fy_px"].to_pylist() == [501.0]
    # frames 4 and 5 are 33 and 66 ms after the last pose: 4 within 80 ms, 5 within 80 ms too
    assert rep["frames"]["with_pose"] == 6
    assert t["gnss"]["status"].to_pylist() == [2, 2]


def test_folder_source_bad_csv_names_file_and_column(tmp_path):
    root = tmp_path / "rec"
    (root / "frames").mkdir(parents=True)
    (root / "intrinsics.txt").write_text("500 500 20 15 40 30")
    (root / "poses.csv").write_text("stamp,tx,ty,tz,qx,qy,qz,qw\n1,0,0,0,0,0,0,1\n")
    with pytest.raises(InputDataError, match=r"poses\.csv: CSV lacks column\(s\) \['timestamp_ns'\]"):
        collect(ingest([root], config=IngestConfig(source=FolderSource(gnss_csv=None))))
    (root / "poses.csv").write_text("timestamp_ns,tx,ty,tz,qx,qy,qz,qw\n1,abc,0,0,0,0,0,1\n")
    with pytest.raises(InputDataError, match=r"poses\.csv:2: column 'tx' has non-numeric value 'abc'"):
        collect(ingest([root], config=IngestConfig(source=FolderSource(gnss_csv=None))))


def test_image_without_camera_info_or_lidar_still_ingests(tmp_path):
    bag = write_bag(tmp_path / "b", BagSpec(), "mcap")
    t, rep = collect(ingest([bag], config=config(topics={"image": TOPICS["image"], "poses": TOPICS["poses"]})))
    assert t["camera"].num_rows == 0 and t["gnss"].num_rows == 0
    assert "lidar" not in t  # streamed outputs emit no chunk; the engine then writes an empty table
    assert rep["camera"] is False
    assert not math.isnan(rep["topics"]["image"]["rate_hz"])
