"""Issue 17, item 6: values that cannot be true are refused where they enter (the config, a recording, the
command line), one line naming the field and the value, before anything is written."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.faults.conftest import Done, one_line

# (case text, YAML appended to run husky's config (which ends inside its georef section), fragments of the line)
CONFIG_CASES = [
    ("georef.origin_latitude_deg: 999 -> refused, the latitude range named",
     "  origin_latitude_deg: 999\n", ("georef.origin_latitude_deg", "less than or equal to 90", "999")),
    ("georef.origin_longitude_deg: -200 -> refused",
     "  origin_longitude_deg: -200\n", ("georef.origin_longitude_deg", "greater than or equal to -180")),
    ("georef.crs_epsg: 4326 (geographic) -> refused: a projected CRS is needed",
     "  crs_epsg: 4326\n", ("georef.crs_epsg", "EPSG:4326", "not a projected CRS")),
    ("georef.crs_epsg: 999999 (no such CRS) -> refused",
     "  crs_epsg: 999999\n", ("georef.crs_epsg", "not a known coordinate reference system")),
    ("georef.lever_arm_m with NaN -> refused as not finite",
     "  lever_arm_m: [0.0, .nan, 0.0]\n", ("georef.lever_arm_m.1", "finite")),
    ("georef.lever_arm_m with Inf -> refused as not finite",
     "  lever_arm_m: [.inf, 0.0, 0.0]\n", ("georef.lever_arm_m.0", "finite")),
    ("georef.outlier_mad_k: .nan -> refused", "  outlier_mad_k: .nan\n", ("georef.outlier_mad_k", "finite")),
    ("georef.max_pair_gap_s: .nan -> refused", "  max_pair_gap_s: .nan\n", ("georef.max_pair_gap_s", "finite")),
    ("georef.max_pair_gap_s: 0 -> refused (no pair could form)", "  max_pair_gap_s: 0\n",
     ("georef.max_pair_gap_s", "greater than 0")),
    ("refine sigma .inf -> refused as not finite", "refine:\n  enu_translation_sigma_m: .inf\n",
     ("refine.enu_translation_sigma_m", "finite")),
    ("refine sigma -.inf -> refused", "refine:\n  reprojection_sigma_px: -.inf\n",
     ("refine.reprojection_sigma_px",)),
    ("export.colormap unknown -> refused naming colour maps", "export:\n  colormap: NoSuchRamp\n",
     ("export.colormap", "unknown matplotlib colour map 'NoSuchRamp'")),
    ("yieldmap.size.plausible_radius_mm reversed -> refused as reversed (not 'no usable size view')",
     "yieldmap:\n  size:\n    plausible_radius_mm: [60, 20]\n",
     ("yieldmap.size.plausible_radius_mm", "reversed")),
    ("detect.color.reference_range reversed -> refused", "detect:\n  color:\n    reference_range: [0.05, -0.15]\n",
     ("detect.color.reference_range", "reversed")),
    ("track.motion_prior min_depth_m > max_depth_m -> refused", "track:\n  motion_prior:\n    min_depth_m: 6.0\n",
     ("track.motion_prior", "min_depth_m 6.0 must be below max_depth_m 5.0")),
    ("yieldmap density range reversed -> refused", "yieldmap:\n  density:\n    min_kg_m3: 900\n",
     ("yieldmap.density", "reversed")),
    ("simulate.fps: .inf -> refused", "simulate:\n  fps: .inf\n", ("simulate.fps", "finite")),
]


@pytest.mark.parametrize("text,extra,fragments", [
    pytest.param(t, e, f, id=t.split(" ->")[0], marks=pytest.mark.fault(item=6, case=t)) for t, e, f in CONFIG_CASES])
def test_impossible_config_value_is_refused(done: Done, text, extra, fragments):
    done.husky(extra=extra)
    line = one_line(*done.p.cli("run", "husky")[::2])
    assert "data/runs/husky.yaml" in line
    for f in fragments:
        assert f in line, (f, line)
    assert done.unchanged()


# --- field classes: each shared type refuses what it must and keeps what it must -------------------------------

def _field_models():
    from pydantic import BaseModel

    from stages.config import (
        FiniteFloat,
        LatitudeDeg,
        LongitudeDeg,
        OrderedRange,
        PositiveFiniteFloat,
        ProjectedEpsg,
        StageConfig,
    )

    class M(BaseModel):
        finite: FiniteFloat = 0.0
        positive: PositiveFiniteFloat = 1.0
        lat: LatitudeDeg = 0.0
        lon: LongitudeDeg = 0.0
        span: OrderedRange = (0.0, 1.0)
        epsg: ProjectedEpsg = 32722

    class S(StageConfig):
        x: float = 0.0
        pair: tuple[float, float] = (0.0, 0.0)
        opt: float | None = None

    return M, S


# field class -> (model, field, refused values, accepted values: the edges are true values)
FIELD_CLASSES = {
    "FiniteFloat": ("M", "finite", [math.nan, math.inf, -math.inf], [-1e300, 0.0, 1e300]),
    "PositiveFiniteFloat": ("M", "positive", [0.0, -1e-9, math.inf, math.nan], [1e-300, 1e300]),
    "LatitudeDeg": ("M", "lat", [90.0001, -91.0, 999.0, math.nan], [-90.0, 0.0, 90.0]),
    "LongitudeDeg": ("M", "lon", [180.5, -180.0001, math.inf], [-180.0, 180.0]),
    "OrderedRange": ("M", "span", [(2.0, 1.0), (1.0, 1.0), (0.0, math.nan), (-math.inf, 0.0)], [(-1.0, 1e-9)]),
    "ProjectedEpsg": ("M", "epsg", [4326, 4979, 0, -32722, 999999], [32722, 3857, 31982]),
    "StageConfig float": ("S", "x", [math.nan, math.inf], [-1.5, 2.0]),
    "StageConfig tuple of floats": ("S", "pair", [(0.0, -math.inf), (math.nan, 0.0)], [(1.0, -1.0)]),
    "StageConfig optional float": ("S", "opt", [math.inf, math.nan], [None, 0.25]),
}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.fault(
    item=6, case=f"field class {n}: impossible values refused, true edge values kept")) for n in FIELD_CLASSES])
def test_field_class(name):
    from pydantic import ValidationError

    models = dict(zip("MS", _field_models()))
    model, field, refused, accepted = FIELD_CLASSES[name]
    for value in refused:
        with pytest.raises(ValidationError):
            models[model](**{field: value})
    for value in accepted:
        got = getattr(models[model](**{field: value}), field)
        assert got == (tuple(value) if isinstance(value, tuple) else value)


# --- recordings --------------------------------------------------------------------------------------------------

def _gnss_bag(path, latitudes) -> None:
    """A ROS 1 bag with one NavSatFix per latitude on /fix, 0.2 s apart."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    NavSatFix, NavSatStatus = ts.types["sensor_msgs/msg/NavSatFix"], ts.types["sensor_msgs/msg/NavSatStatus"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with Writer(path) as w:
        c = w.add_connection("/fix", NavSatFix.__msgtype__, typestore=ts)
        for i, lat in enumerate(latitudes):
            t = 1_700_000_000_000_000_000 + i * 200_000_000
            msg = NavSatFix(Header(i, Time(t // 10**9, t % 10**9), "gps"), NavSatStatus(0, 1), lat, -51.0, 700.0,
                            np.zeros(9), 0)
            w.write(c, t, ts.serialize_ros1(msg, NavSatFix.__msgtype__))


@pytest.mark.fault(item=6, case="bag GNSS latitude 999 -> refused at ingest naming file, topic, field, value")
def test_bag_latitude_999_is_refused_at_ingest(done: Done):
    _gnss_bag(done.p.root / "data" / "raw" / "husky" / "bad.bag", [-28.5, -28.5, 999.0, -28.5])
    done.p.write_run("husky", "ingest:\n  source:\n    kind: bag\n    paths: [bad.bag]\n    topics: {gnss: /fix}\n")
    line = one_line(*done.p.cli("run", "husky")[::2])
    for f in ("stage ingest", "bad.bag", "topic /fix", "NavSatFix", "latitude = 999.0 deg", "[-90, 90]"):
        assert f in line, (f, line)
    assert done.unchanged()


FOLDER_RUN = "ingest:\n  source:\n    kind: folder\n    root: rec\n"


def _folder(root, *, intrinsics="256 256 128 80 256 160\n", pose_rows=None, gnss_rows=None, frame_names=None):
    """A folder recording: three 256x160 JPEG frames (the intrinsics' size), intrinsics, three poses at the
    frames' stamps and three GNSS fixes (all overridable)."""
    import cv2

    t0 = 1_700_000_000_000_000_000
    stamps = [t0 + i * 100_000_000 for i in range(3)]
    (root / "frames").mkdir(parents=True)
    jpg = cv2.imencode(".jpg", np.zeros((160, 256, 3), np.uint8))[1]
    for name in frame_names or [f"{s}.jpg" for s in stamps]:
        (root / "frames" / name).write_bytes(jpg.tobytes())
    (root / "intrinsics.txt").write_text(intrinsics)
    rows = pose_rows or [f"{s},{i * 0.1},0,0,0,0,0,1" for i, s in enumerate(stamps)]
    (root / "poses.csv").write_text("timestamp_ns,tx,ty,tz,qx,qy,qz,qw\n" + "\n".join(rows) + "\n")
    rows = gnss_rows or [f"{s},-28.5,-51.0,700.0,0" for s in stamps]
    (root / "gnss.csv").write_text("timestamp_ns,latitude,longitude,altitude,status\n" + "\n".join(rows) + "\n")


FOLDER_CASES = [
    ("folder gnss.csv latitude 999 -> refused naming file:row, field and value",
     {"gnss_rows": ["1700000000000000000,999,-51.0,700.0,0"]}, ("gnss.csv:2", "latitude = 999.0 deg")),
    ("folder gnss.csv altitude inf -> refused", {"gnss_rows": ["1700000000000000000,-28.5,-51.0,inf,0"]},
     ("gnss.csv:2", "altitude = inf m")),
    ("folder gnss.csv status nan -> refused (not a NavSatStatus)",
     {"gnss_rows": ["1700000000000000000,-28.5,-51.0,700,nan"]}, ("gnss.csv:2", "'status'", "NavSatStatus")),
    ("folder intrinsics with NaN fx -> refused", {"intrinsics": "nan 256 128 80 256 160\n"},
     ("intrinsics.txt", "intrinsics fx = nan px")),
    ("folder intrinsics with Inf cy -> refused", {"intrinsics": "256 256 128 inf 256 160\n"},
     ("intrinsics.txt", "intrinsics cy = inf px")),
    ("folder intrinsics width 0 -> refused", {"intrinsics": "256 256 128 80 0 160\n"},
     ("intrinsics.txt", "intrinsics width = 0.0 px")),
    ("folder intrinsics width inf -> refused (no overflow traceback)", {"intrinsics": "256 256 128 80 inf 160\n"},
     ("intrinsics.txt", "intrinsics width = inf px")),
]


@pytest.mark.parametrize("text,kwargs,fragments", [
    pytest.param(t, k, f, id=t.split(" ->")[0], marks=pytest.mark.fault(item=6, case=t)) for t, k, f in FOLDER_CASES])
def test_impossible_folder_value_is_refused_at_ingest(project, text, kwargs, fragments):
    root = project.root / "data" / "raw" / "folder"
    _folder(root / "good")
    project.write_run("folder", FOLDER_RUN.replace("rec", "good"))
    rc, _, err = project.cli("run", "folder", "--only", "ingest")
    assert rc == 0, err
    before = project.snapshot("folder")
    _folder(root / "rec", **kwargs)
    project.write_run("folder", FOLDER_RUN)
    line = one_line(*project.cli("run", "folder", "--only", "ingest")[::2])
    for f in ("stage ingest", *fragments):
        assert f in line, (f, line)
    assert project.snapshot("folder") == before


CLI_CASES = [
    ("eval-detect --iou nan -> refused before any work", ["--iou", "nan"], ("--iou", "finite")),
    ("eval-detect --iou 1.5 -> refused", ["--iou", "1.5"], ("--iou", "within [0.0, 1.0]")),
    ("eval-detect --limit 0 -> refused (it evaluated everything)", ["--limit", "0"], ("--limit", "at least 1")),
    ("eval-detect --stride 0 -> refused", ["--stride", "0"], ("--stride", "at least 1")),
    ("eval-detect --conf nan -> refused by the detect config", ["--conf", "nan"], ("conf_threshold",)),
]


@pytest.mark.parametrize("text,args,fragments", [
    pytest.param(t, a, f, id=t.split(" ->")[0], marks=pytest.mark.fault(item=6, case=t)) for t, a, f in CLI_CASES])
def test_impossible_command_line_value_is_refused(project, text, args, fragments):
    from pipeline.cli import main

    (project.root / "set" / "images").mkdir(parents=True)
    rc = main(["eval-detect", str(project.root / "set"), *args])  # eval-detect takes no --root
    line = one_line(rc, project.capsys.readouterr().err)
    for f in fragments:
        assert f in line, (f, line)
    assert not (project.root / "data").exists()


@pytest.mark.parametrize("width,fx,fragment", [
    pytest.param(0, 256.0, "intrinsics width = 0 px", id="width-0",
                 marks=pytest.mark.fault(item=6, case="bag CameraInfo width 0 -> refused at ingest, topic named")),
    pytest.param(256, math.inf, "not a valid intrinsic matrix", id="fx-inf",
                 marks=pytest.mark.fault(item=6, case="bag CameraInfo K with Inf -> refused at ingest")),
])
def test_bag_camera_info_that_cannot_be_true(done: Done, width, fx, fragment):
    from types import SimpleNamespace

    from rosbags.rosbag1 import Writer

    from sim.bag import Messages

    m = Messages(ros1=True)
    cam = SimpleNamespace(K=np.array([[fx, 0, 128], [0, 256, 80], [0, 0, 1]]), fx=fx, fy=256.0, cx=128.0, cy=80.0,
                          width=width, height=160)
    bag = done.p.root / "data" / "raw" / "husky" / "cam.bag"
    with Writer(bag) as w:
        c = w.add_connection("/cam/info", "sensor_msgs/msg/CameraInfo", typestore=m.ts)
        w.write(c, 1_700_000_000_000_000_000, m.serialize(m.camera_info(1_700_000_000_000_000_000, cam),
                                                          "camera_info"))
    done.p.write_run("husky", "ingest:\n  source:\n    kind: bag\n    paths: [cam.bag]\n"
                              "    topics: {camera_info: /cam/info}\n")
    line = one_line(*done.p.cli("run", "husky")[::2])
    assert "stage ingest" in line and "cam.bag" in line and "/cam/info" in line and fragment in line, line
    assert done.unchanged()
