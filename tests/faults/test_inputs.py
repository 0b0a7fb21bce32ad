"""Unusable recordings and values fail in one line and leave the good run's artifacts and deliverables as they were
(issue 17, items 2, 4, 5 and 13).

The ``tiny`` run completes once per module (good deliverables in reports/tiny/); each case copies that project,
breaks its recording (the twin's bag rewritten with broken images, or exported as a folder with a broken
poses.csv, tests/worlds/recordings.py) or its config, reruns, and compares every file before and after.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import ROOT, Project
from tests.worlds.recordings import (
    TOPICS,
    bag_run,
    export_folder,
    folder_run,
    read_csv,
    rewrite_bag,
    write_csv,
)

FRAMES = 228
"""frames of the tiny twin (sim preset tiny: 22.8 s at 10 fps)"""
STAGES = ["simulate", "ingest", "georef", "detect", "track", "triangulate", "refine", "yieldmap", "export", "report"]


@dataclass
class Tiny:
    """A copy of the good tiny project, the twin's bag and its folder export (outside the project)."""

    p: Project
    twin_bag: Path
    twin_folder: Path

    @property
    def raw(self) -> Path:
        return self.p.root / "data" / "raw" / "tiny"

    def state(self, stages=STAGES) -> dict[str, bytes]:
        """Every file of ``stages``' artifacts and every deliverable, by path."""
        arts = {k: v for k, v in self.p.snapshot("tiny").items() if k.split("/")[0] in stages}
        reports = self.p.root / "reports" / "tiny"
        return {**arts, **{f"reports/{f.name}": f.read_bytes() for f in sorted(reports.iterdir())}}

    def bag(self, run_extra: str = "", **rewrite) -> None:
        """Run ``tiny`` on the twin's bag rewritten by :func:`rewrite_bag` with ``rewrite``."""
        rewrite_bag(self.twin_bag, self.raw / "tiny.bag", **rewrite)
        self.p.write_run("tiny", bag_run(extra=run_extra, image_topic=rewrite.get("image_topic", TOPICS["image"])))

    def folder(self, run_extra: str = "") -> Path:
        """Run ``tiny`` on a copy of the twin's folder export; returns the copy (to break)."""
        rec = self.raw / "rec"
        shutil.copytree(self.twin_folder, rec)
        self.p.write_run("tiny", folder_run(extra=run_extra))
        return rec

    def report(self, stage: str, name: str) -> dict:
        return json.loads((self.p.stage_dir("tiny", stage) / f"{name}.json").read_text())


@pytest.fixture(scope="module")
def good_tiny(tmp_path_factory) -> Path:
    """A project where ``orchard run tiny`` has completed, beside a copy of its bag and its folder export."""
    from pipeline.cli import main

    base = tmp_path_factory.mktemp("tiny-good")
    root = base / "proj"
    (root / "data" / "runs").mkdir(parents=True)
    shutil.copy(ROOT / "data" / "runs" / "tiny.yaml", root / "data" / "runs" / "tiny.yaml")
    assert main(["-q", "run", "tiny", "--root", str(root)]) == 0
    (bag,) = (root / "data" / "artifacts" / "tiny" / "simulate").rglob("*.bag")
    shutil.copy(bag, base / "twin.bag")
    export_folder(bag, base / "twin-folder")
    return root


@pytest.fixture
def tiny(good_tiny, tmp_path, capsys) -> Tiny:
    root = tmp_path / "proj"
    shutil.copytree(good_tiny, root, symlinks=True)
    return Tiny(Project(root, capsys), good_tiny.parent / "twin.bag", good_tiny.parent / "twin-folder")


def one_line_error(rc: int, err: str) -> str:
    """The CLI's one error line (exit 1, no traceback); log lines (HH:MM:SS ...) are left out."""
    assert rc == 1, err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if not ln[:2].isdigit()]
    assert len(lines) == 1 and lines[0].startswith("orchard: error: "), err
    return lines[0]


def fails_cleanly(t: Tiny, fragments: tuple[str, ...], args=("run", "tiny"), kept=STAGES) -> str:
    """Run ``args``: one error line holding every fragment, and ``kept`` stages' artifacts and the deliverables
    byte-identical."""
    before = t.state(kept)
    line = one_line_error(*t.p.cli(*args)[::2])
    for f in fragments:
        assert f in line, (f, line)
    after = t.state(kept)
    assert after.keys() == before.keys()
    assert [k for k in before if before[k] != after[k]] == []
    return line


def _png_with_broken_data(jpeg: bytes) -> bytes:
    """The frame as a PNG whose header (signature, IHDR) is intact and whose image data is zeroed."""
    png = cv2.imencode(".png", cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR))[1].tobytes()
    return png[:41] + bytes(len(png) - 41)  # 8 signature + 25 IHDR chunk; the IDAT chunk starts at 33


FIRST_FRAME = "first: frame 0 at stamp 1741975200000000000 ns"
USABLE = f"/camera/left/image_rect/compressed: 0 of {FRAMES} frames usable, below ingest.min_usable_frame_share 0.5"


# --- item 2: nothing usable fails, and the good deliverables stay -------------------------------------------

@pytest.mark.fault(item=2, case="bag whose images are random bytes -> ingest fails: 0 of 228 frames usable")
def test_random_bytes_images(tiny):
    rng = np.random.default_rng(0)
    tiny.bag(image=lambda i, d: rng.integers(0, 256, len(d), dtype=np.uint8).tobytes())
    fails_cleanly(tiny, (USABLE, FIRST_FRAME, "unreadable image header"))


@pytest.mark.fault(item=2, case="bag whose JPEGs are cut in half -> ingest fails naming 'Premature end of JPEG file'")
def test_truncated_jpegs(tiny):
    tiny.bag(image=lambda i, d: d[: len(d) // 2])
    fails_cleanly(tiny, (USABLE, FIRST_FRAME, "'Premature end of JPEG file (no end-of-image marker)'"))


@pytest.mark.fault(item=2, case="bag whose images are empty -> ingest fails: 0 of 228 frames usable, 'empty image data'")
def test_empty_images(tiny):
    tiny.bag(image=lambda i, d: b"")
    fails_cleanly(tiny, (USABLE, FIRST_FRAME, "'empty image data'"))


@pytest.mark.fault(item=2, case="raw images in 32FC1 -> ingest fails naming the unsupported encoding")
def test_float_images(tiny):
    # a float depth image, 16 x 10 px (4 bytes a pixel)
    tiny.bag(image=lambda i, d: ("32FC1", 16, 10, 64, bytes(640)), image_topic="/camera/left/depth")
    fails_cleanly(tiny, (f"/camera/left/depth: 0 of {FRAMES} frames usable", FIRST_FRAME, "encoding '32FC1'"))


@pytest.mark.fault(item=2, case="raw images in an unknown encoding -> ingest fails naming it")
def test_unknown_encoding(tiny):
    tiny.bag(image=lambda i, d: ("yuv_strange", 16, 10, 32, bytes(320)), image_topic="/camera/left/raw")
    fails_cleanly(tiny, (f"/camera/left/raw: 0 of {FRAMES} frames usable", "encoding 'yuv_strange'"))


@pytest.mark.fault(item=2, case="images of another size than CameraInfo's -> ingest fails naming both sizes")
def test_size_differs_from_camera_info(tiny):
    tiny.bag(camera_size=(512, 320))  # the twin's frames are 256 x 160 px
    fails_cleanly(tiny, (USABLE, "'image 256x160 px, CameraInfo 512x320 px'"))


@pytest.mark.fault(item=2, case="PNGs with an intact header and broken data -> detect fails: 0 of 228 frames decodable")
def test_undecodable_frames_fail_detect(tiny):
    tiny.bag(image=lambda i, d: _png_with_broken_data(d))
    line = fails_cleanly(tiny, ("stage detect: 0 of 228 frames decodable, below detect.min_decodable_share 0.5",
                                "first: frame 0, encoding 'png', 256x160 px"), kept=STAGES[3:])
    assert line.count("stage detect") == 1


@pytest.mark.fault(item=2, case="19 of 228 JPEGs cut short -> the run passes, ingest and detect count them")
def test_partly_damaged_jpegs_are_counted(tiny):
    damaged = set(range(0, FRAMES, 12))  # frames 0, 12, ..., 216: 19 of 228
    tiny.bag(image=lambda i, d: d[: len(d) - 200] if i in damaged else d)
    assert tiny.p.cli("run", "tiny")[0] == 0
    image = tiny.report("ingest", "ingest_report")["topics"]["image"]
    assert image["flagged"] == {"damaged_jpeg": len(damaged)} and image["dropped"] == {}
    assert [f["index"] for f in image["first_flagged"]] == sorted(damaged)[:10]
    assert tiny.report("ingest", "ingest_report")["frames"]["usable"] == FRAMES - len(damaged)
    detect = tiny.report("detect", "detect_report")
    assert detect["undecodable_frames"]["count"] == len(damaged)  # OpenCV 5 refuses a JPEG without its end


@pytest.mark.fault(item=2, case="header-only poses.csv -> ingest fails: 0 of 0 pose rows usable")
def test_header_only_poses(tiny):
    rec = tiny.folder()
    header, _ = read_csv(rec / "poses.csv")
    write_csv(rec / "poses.csv", header, [])
    fails_cleanly(tiny, (f"{rec / 'poses.csv'}: 0 of 0 pose rows usable", "ingest.min_usable_pose_share 0.5"))


@pytest.mark.fault(item=2, case="all-NaN poses.csv -> ingest fails: 0 of 228 pose rows usable (228 NaN)")
def test_all_nan_poses(tiny):
    rec = tiny.folder()
    header, rows = read_csv(rec / "poses.csv")
    write_csv(rec / "poses.csv", header, [[r[0]] + ["nan"] * 7 for r in rows])
    fails_cleanly(tiny, (f"{rec / 'poses.csv'}: 0 of {FRAMES} pose rows usable", f"{FRAMES} nan_or_invalid_pose"))


@pytest.mark.fault(item=2, case="pose stamps 100 s off the frames' -> ingest fails: 0 of 228 frames have a pose")
def test_poses_from_another_clock(tiny):
    rec = tiny.folder()
    header, rows = read_csv(rec / "poses.csv")
    write_csv(rec / "poses.csv", header, [[str(int(r[0]) + 10**11)] + r[1:] for r in rows])
    fails_cleanly(tiny, (f"0 of {FRAMES} frames have a pose within ingest.pose_tolerance_ns 80000000 ns",
                         "below ingest.min_frames_with_pose_share 0.5"))


@pytest.mark.fault(item=2, case="negative ingest.pose_tolerance_ns -> config error naming the field")
def test_negative_pose_tolerance(tiny):
    text = (ROOT / "data" / "runs" / "tiny.yaml").read_text()
    tiny.p.write_run("tiny", text.replace("ingest:\n", "ingest:\n  pose_tolerance_ns: -5\n"))
    fails_cleanly(tiny, ("data/runs/tiny.yaml: ingest.pose_tolerance_ns", "greater than or equal to 0", "-5"))


@pytest.mark.fault(item=2, case="NaN in detect.color.score_weights -> config error naming the field")
def test_nan_score_weights(tiny):
    text = (ROOT / "data" / "runs" / "tiny.yaml").read_text()
    tiny.p.write_run("tiny", text + "detect:\n  color:\n    score_weights: [.nan, 7.7, -3.2, -6.6, -1.8, 3.9, -3.6]\n")
    fails_cleanly(tiny, ("data/runs/tiny.yaml: detect.color.score_weights", "finite"))


@pytest.mark.fault(item=2, case="report stage fails after export ran -> deliverables stay those of the passed run")
def test_deliverables_only_from_a_passed_run(tiny, monkeypatch):
    import stages.report.stage as report_stage
    from schemas.errors import StageError

    def broken(*args, **kwargs):
        raise StageError("deliberate failure after export")

    monkeypatch.setattr(report_stage, "report", broken)
    fails_cleanly(tiny, ("stage report: deliberate failure after export",),
                  args=("run", "tiny", "--only", "export,report", "--force"), kept=STAGES[:8])


# --- item 4: duplicate pose stamps ------------------------------------------------------------------------------

@pytest.mark.fault(item=4, case="two poses.csv rows with one stamp and other values -> ingest fails naming file, stamp, values")
def test_conflicting_duplicate_poses(tiny):
    rec = tiny.folder()
    header, rows = read_csv(rec / "poses.csv")
    other = [rows[10][0], repr(float(rows[10][1]) + 0.5)] + rows[10][2:]
    write_csv(rec / "poses.csv", header, rows[:11] + [other] + rows[11:])
    fails_cleanly(tiny, (f"{rec / 'poses.csv'}: 2 pose rows have stamp {rows[10][0]} ns with different values",
                         f"({float(rows[10][1]):.6g}, ", f"({float(other[1]):.6g}, "))


@pytest.mark.fault(item=4, case="identical repeated poses.csv rows -> dropped and counted, poses_fused unchanged")
def test_identical_duplicate_poses(tiny):
    rec = tiny.folder()
    assert tiny.p.cli("run", "tiny", "--until", "ingest")[0] == 0
    clean = (tiny.p.stage_dir("tiny", "ingest") / "poses_fused.parquet").read_bytes()
    header, rows = read_csv(rec / "poses.csv")
    write_csv(rec / "poses.csv", header, rows + rows[5:10])
    assert tiny.p.cli("run", "tiny", "--until", "ingest")[0] == 0
    assert (tiny.p.stage_dir("tiny", "ingest") / "poses_fused.parquet").read_bytes() == clean
    assert tiny.report("ingest", "ingest_report")["topics"]["poses"]["dropped"] == {"duplicate_stamp": 5}


# --- item 5: stamps out of order --------------------------------------------------------------------------------

@pytest.mark.fault(item=5, case="shuffled poses.csv rows -> sorted and counted, poses_fused byte-identical")
def test_shuffled_pose_rows(tiny):
    rec = tiny.folder()
    assert tiny.p.cli("run", "tiny", "--until", "ingest")[0] == 0
    clean = (tiny.p.stage_dir("tiny", "ingest") / "poses_fused.parquet").read_bytes()
    header, rows = read_csv(rec / "poses.csv")
    order = np.random.default_rng(1).permutation(len(rows))
    write_csv(rec / "poses.csv", header, [rows[i] for i in order])
    assert tiny.p.cli("run", "tiny", "--until", "ingest")[0] == 0
    assert (tiny.p.stage_dir("tiny", "ingest") / "poses_fused.parquet").read_bytes() == clean
    # a row is counted when it comes right after one with a later stamp
    late = int((order[1:] < order[:-1]).sum())
    assert tiny.report("ingest", "ingest_report")["topics"]["poses"]["reordered"] == late > 0


def _reverse_pose_stamps(rec: Path) -> None:
    """The poses keep their rows, but the stamp column runs backwards (the last pose gets the first stamp)."""
    header, rows = read_csv(rec / "poses.csv")
    write_csv(rec / "poses.csv", header, [[s[0]] + r[1:] for s, r in zip(rows[::-1], rows)])


@pytest.mark.fault(item=5, case="reversed pose stamps -> georef fails: residual above the bound from the GNSS noise")
def test_reversed_pose_stamps(tiny):
    rec = tiny.folder()
    _reverse_pose_stamps(rec)
    bound = ("m = georef.residual_bound_factor 4 x sqrt(GNSS sigma 0.500 m (georef.unreported_gnss_sigma_m: the "
             "fixes report no covariance)^2 + georef.pose_sigma_m 0.15 m^2)")
    fails_cleanly(tiny, ("stage georef: alignment residual_horizontal_rms_m ", " m over ", "exceeds the bound ",
                         bound), kept=STAGES[2:])
    assert tiny.report("ingest", "ingest_report")["topics"]["poses"]["reordered"] == FRAMES - 1


@pytest.mark.fault(item=5, case="reversed pose stamps with georef.on_large_residual: warn -> georef passes, flags it")
def test_reversed_pose_stamps_warn(tiny):
    rec = tiny.folder("  on_large_residual: warn\n")
    _reverse_pose_stamps(rec)
    assert tiny.p.cli("run", "tiny", "--until", "georef")[0] == 0
    bound = tiny.report("georef", "georef")["alignment"]["bound"]
    assert bound["exceeded"] is True


@pytest.mark.fault(item=5, case="the good twin as a folder -> ingest floors and the georef bound do not trip")
def test_good_folder_passes_the_checks(tiny):
    tiny.folder()
    assert tiny.p.cli("run", "tiny", "--until", "georef")[0] == 0
    ing = tiny.report("ingest", "ingest_report")
    assert ing["frames"]["usable"] == ing["frames"]["with_pose"] == FRAMES
    assert all(not t["flagged"] and not t["dropped"] and not t["reordered"] for t in ing["topics"].values())
    a = tiny.report("georef", "georef")["alignment"]
    assert a["bound"]["exceeded"] is False and a["residual_horizontal_rms_m"] < a["bound"]["bound_m"]


# --- item 13: the ingest report tells what happened -------------------------------------------------------------

@pytest.mark.fault(item=13, case="BMP and WebP frames -> none reported dropped or flagged, detect decodes all")
def test_bmp_and_webp_frames_are_not_reported_dropped(tiny):
    def reencode(i: int, jpeg: bytes) -> bytes:
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        return cv2.imencode(".bmp" if i % 2 else ".webp", img)[1].tobytes()

    tiny.bag(image=reencode)
    assert tiny.p.cli("run", "tiny", "--until", "detect")[0] == 0
    rep = tiny.report("ingest", "ingest_report")
    image = rep["topics"]["image"]
    assert image["dropped"] == {} and image["flagged"] == {}
    assert image["messages"] == image["kept"] == rep["frames"]["usable"] == FRAMES
    frames = pq.read_table(tiny.p.stage_dir("tiny", "ingest") / "frames.parquet",
                           columns=["encoding", "width_px", "height_px"])
    assert sorted(set(frames["encoding"].to_pylist())) == ["bmp", "webp"]
    assert set(frames["width_px"].to_pylist()) == {256} and set(frames["height_px"].to_pylist()) == {160}
    assert tiny.report("detect", "detect_report")["frames_decoded"] == FRAMES
