"""The tiny twin end to end: ingest reads its bag, and the truth beside it matches what the bag shows."""

from __future__ import annotations

import collections
import configparser
import csv
import json

import cv2
import numpy as np
import pyarrow as pa
import pytest

from schemas.ground_truth import SceneClass, read_scene, read_truth, truth_path
from schemas.types import Intrinsics, quat_to_matrix
from sim import generate, preset
from sim.mesh import icosphere
from stages.ingest import IngestConfig, ingest

pytestmark = pytest.mark.slow  # the tiny twin generated and ingested


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim-tiny")
    res = generate(preset("tiny"), out, seed=0, workers=1)
    tables = collections.defaultdict(list)
    for name, chunk in ingest(sources=[res.bag], config=IngestConfig()):
        tables[name].append(chunk)
    got = {k: (v[0] if k == "ingest_report" else pa.concat_tables(v)) for k, v in tables.items()}
    return res, got


def _pose(cams: dict, i: int) -> tuple[np.ndarray, np.ndarray]:
    q = np.array([[cams[k][i] for k in ("qx", "qy", "qz", "qw")]])
    return quat_to_matrix(q)[0], np.array([cams["x_m"][i], cams["y_m"][i], cams["z_m"][i]])


def test_ingest_reads_every_topic(twin):
    res, got = twin
    scene = read_scene(res.truth)
    p = preset("tiny")
    n = scene["camera"]["frames"]
    assert got["frames"].num_rows == n
    assert got["poses_fused"].num_rows == n and got["raw_vio"].num_rows == n
    rep = got["ingest_report"]
    assert rep["frames"]["with_pose"] == n and rep["frames"]["max_abs_pose_dt_ms"] == 0.0
    duration = (scene["end_stamp_ns"] - scene["start_stamp_ns"]) / 1e9
    assert rep["topics"]["image"]["rate_hz"] == pytest.approx(p.camera.fps, rel=1e-3)
    assert rep["topics"]["imu"]["rate_hz"] == pytest.approx(p.imu.rate_hz, rel=1e-3)
    assert rep["topics"]["lidar"]["rate_hz"] == pytest.approx(p.lidar.rate_hz, rel=1e-3)
    # GNSS at 5 Hz except during dropouts
    gnss_truth = read_truth(res.truth, "gnss")
    assert got["gnss"].num_rows == gnss_truth.num_rows
    assert got["gnss"].num_rows <= duration * p.gnss.rate_hz + 1
    assert got["imu"].num_rows == pytest.approx(duration * p.imu.rate_hz, abs=2)
    # frame stamps are the truth's camera stamps, and the fused pose of each frame carries its exact stamp
    cams = read_truth(res.truth, "camera_poses")
    assert got["frames"].column("stamp_ns").to_pylist() == cams.column("stamp_ns").to_pylist()
    assert got["poses_fused"].column("stamp_ns").to_pylist() == cams.column("stamp_ns").to_pylist()
    cam = got["camera"].to_pylist()[0]
    sc = scene["camera"]
    assert (cam["width_px"], cam["height_px"]) == (sc["width_px"], sc["height_px"]) == (p.camera.width_px,
                                                                                         p.camera.height_px)
    assert cam["fx_px"] == pytest.approx(sc["fx_px"]) and cam["cx_px"] == pytest.approx(sc["cx_px"])
    assert cam["camera_frame"] == "camera_left_optical" and cam["distortion_model"] == "plumb_bob"
    assert set(got["frames"].column("encoding").to_pylist()) == {"jpeg"}
    assert got["lidar"].num_rows == int(read_truth(res.truth, "lidar_scans").column("n_points").to_numpy().sum())


def test_gnss_antenna_is_camera_plus_lever_arm(twin):
    res, got = twin
    scene = read_scene(res.truth)
    cams = read_truth(res.truth, "camera_poses").to_pydict()
    g = read_truth(res.truth, "gnss").to_pydict()
    cam_stamps = np.array(cams["stamp_ns"])
    lever = np.array(scene["lever_arm_m"])
    checked = 0
    for k, st in enumerate(g["stamp_ns"]):
        i = int(np.searchsorted(cam_stamps, st))
        if i < len(cam_stamps) and cam_stamps[i] == st:  # fixes that coincide with a frame
            R, t = _pose(cams, i)
            expect = t + R @ lever
            assert np.allclose([g["true_x_m"][k], g["true_y_m"][k], g["true_z_m"][k]], expect, atol=1e-6)
            checked += 1
    assert checked >= 10
    # the fixes in the bag are truth + the recorded error, in WGS84 around the scene origin
    import pymap3d

    o = scene["origin"]
    lat = got["gnss"].column("latitude_deg").to_numpy()
    lon = got["gnss"].column("longitude_deg").to_numpy()
    alt = got["gnss"].column("altitude_m").to_numpy()
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, o["latitude_deg"], o["longitude_deg"], o["altitude_m"])
    meas = np.stack([e, n, u], 1)
    truth = np.stack([np.array(g["true_x_m"]) + g["error_e_m"], np.array(g["true_y_m"]) + g["error_n_m"],
                      np.array(g["true_z_m"]) + g["error_u_m"]], 1)
    assert np.abs(meas - truth).max() < 1e-4
    status = got["gnss"].column("status").to_numpy()
    assert set(status.tolist()) <= {2, preset("tiny").gnss.degraded_status}


def test_true_apple_centres_land_on_apple_pixels(twin):
    """Fully visible apples, projected with the true poses and the bag's CameraInfo, hit apple-coloured pixels.

    Fuji skin is red (R/G about 3 after gamma) with yellow patches (linear R/G 1.13); leaves are green
    (R/G < 1). Points two and a half radii beside each apple land mostly on leaves, sky or soil instead.
    """
    res, got = twin
    cam = Intrinsics.from_camera_table(got["camera"])
    apples = read_truth(res.truth, "apples").to_pydict()
    C = np.stack([apples["x_m"], apples["y_m"], apples["z_m"]], 1)
    rad = np.asarray(apples["radius_mm"]) / 1000.0
    cams = read_truth(res.truth, "camera_poses").to_pydict()
    boxes = read_truth(res.truth, "boxes")
    fid = boxes.column("frame_id").to_numpy()
    vis = boxes.column("visibility").to_numpy()
    aid = boxes.column("apple_id").to_numpy()
    frames = got["frames"]
    on, beside = [], []
    for f in range(0, frames.num_rows, 3):
        img = cv2.imdecode(np.frombuffer(frames.column("image")[f].as_py(), np.uint8), cv2.IMREAD_COLOR)
        R, t = _pose(cams, f)
        for a in aid[(fid == f) & (vis >= 0.9)]:
            Xc = R.T @ (C[a] - t)
            u, v = cam.fx * Xc[0] / Xc[2] + cam.cx, cam.fy * Xc[1] / Xc[2] + cam.cy
            r_px = cam.fx * rad[a] / Xc[2]
            if r_px < 2.5:
                continue
            b, g, r = img[int(round(v)), int(round(u))].astype(float)
            on.append(r / max(g, 1.0) > 1.0)
            uo = int(round(u + 2.5 * r_px))
            if 0 <= uo < cam.width:
                b, g, r = img[int(round(v)), uo].astype(float)
                beside.append(r / max(g, 1.0) > 1.0)
    assert len(on) >= 100
    assert np.mean(on) >= 0.9
    assert np.mean(on) - np.mean(beside) >= 0.3


def test_boxes_are_consistent(twin):
    res, _ = twin
    b = read_truth(res.truth, "boxes").to_pydict()
    lab = np.asarray(b["labelled"])
    rule = read_scene(res.truth)["truth"]
    vis = np.asarray(b["visibility"])
    vpx = np.asarray(b["visible_px"])
    assert (vis[lab] >= rule["min_visibility"]).all() and (vpx[lab] >= rule["min_visible_px"]).all()
    assert ((vis >= 0) & (vis <= 1)).all()
    x1 = np.array([np.nan if v is None else v for v in b["x1_px"]])
    x2 = np.array([np.nan if v is None else v for v in b["x2_px"]])
    y1 = np.array([np.nan if v is None else v for v in b["y1_px"]])
    y2 = np.array([np.nan if v is None else v for v in b["y2_px"]])
    assert np.isnan(x1[vpx == 0]).all() and np.isfinite(x1[vpx > 0]).all()
    # a visible box lies within the whole sphere's box grown by the half pixel of the pixel-edge convention
    fx1, fx2 = np.asarray(b["full_x1_px"]), np.asarray(b["full_x2_px"])
    m = vpx > 0
    assert (x1[m] >= fx1[m] - 0.5 - 1e-3).all() and (x2[m] <= fx2[m] + 0.5 + 1e-3).all()
    # nearly unoccluded apples: the projected centre is inside the visible box
    full = m & (vis >= 0.95)
    u, v = np.asarray(b["u_px"]), np.asarray(b["v_px"])
    assert full.sum() >= 50
    inside = (u[full] > x1[full]) & (u[full] < x2[full]) & (v[full] > y1[full]) & (v[full] < y2[full])
    assert inside.all()
    # the visible pixel count never exceeds the box area
    assert (vpx[m] <= (x2[m] - x1[m]) * (y2[m] - y1[m]) + 1e-3).all()


def test_lidar_points_lie_on_their_objects(twin):
    res, got = twin
    p = preset("tiny").lidar
    scans = read_truth(res.truth, "lidar_scans").to_pydict()
    labels = read_truth(res.truth, "lidar_labels")
    apples = read_truth(res.truth, "apples").to_pydict()
    branches = read_truth(res.truth, "branches").to_pydict()
    lid = got["lidar"]
    assert lid.num_rows == labels.num_rows
    sid = lid.column("scan_id").to_numpy()
    assert (labels.column("scan_id").to_numpy() == sid).all()
    xyz = np.stack([lid.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1).astype(float)
    q = np.stack([scans[k] for k in ("qx", "qy", "qz", "qw")], 1)
    R = quat_to_matrix(q)
    t = np.stack([scans["x_m"], scans["y_m"], scans["z_m"]], 1)
    world = np.einsum("nij,nj->ni", R[sid], xyz) + t[sid]
    cls = labels.column("class_id").to_numpy()
    obj = labels.column("object_id").to_numpy()
    # Gaussian range noise: 5 sigma is exceeded by one point in 1.7 million
    tol = 5 * p.range_noise_m + 1e-3
    # the sphere mesh is inscribed: its faces lie between the face inradius and the radius
    V, F = icosphere(2)
    inr = np.abs(np.einsum("nc,nc->n", np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), V[F[:, 0]]))
    inr /= np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    fruit = cls == SceneClass.FRUIT
    assert fruit.sum() >= 50
    C = np.stack([apples["x_m"], apples["y_m"], apples["z_m"]], 1)[obj[fruit]]
    r = np.asarray(apples["radius_mm"])[obj[fruit]] / 1000.0
    d = np.linalg.norm(world[fruit] - C, axis=1)
    assert (d <= r + tol).all()
    assert (d >= r * inr.min() - tol).all()
    assert abs(np.median(d - r)) < p.range_noise_m
    wood = (cls == SceneClass.BRANCH) | (cls == SceneClass.TRUNK)
    assert wood.sum() >= 50
    a = np.stack([branches[f"start_{c}_m"] for c in "xyz"], 1)[obj[wood]]
    b = np.stack([branches[f"end_{c}_m"] for c in "xyz"], 1)[obj[wood]]
    ab = b - a
    s = np.clip(np.einsum("nc,nc->n", world[wood] - a, ab) / np.einsum("nc,nc->n", ab, ab), 0, 1)
    radial = np.linalg.norm(world[wood] - (a + s[:, None] * ab), axis=1)
    rad = np.asarray(branches["radius_start_m"])[obj[wood]] * (1 - s) + np.asarray(branches["radius_end_m"])[
        obj[wood]] * s
    kinds = np.asarray(branches["kind"])[obj[wood]]
    assert set(kinds[cls[wood] == SceneClass.TRUNK]) == {"trunk"}
    assert (radial <= rad + tol).all()


def test_mot_files_and_harvest(twin):
    res, _ = twin
    scene = read_scene(res.truth)
    ini = configparser.ConfigParser()
    ini.read(truth_path(res.truth, "mot_seqinfo"))
    seq = ini["Sequence"]
    assert int(seq["seqLength"]) == scene["camera"]["frames"]
    assert (int(seq["imWidth"]), int(seq["imHeight"])) == (scene["camera"]["width_px"], scene["camera"]["height_px"])
    assert float(seq["frameRate"]) == preset("tiny").camera.fps and seq["imExt"] == ".jpg"
    rows = np.loadtxt(truth_path(res.truth, "mot_gt"), delimiter=",")
    b = read_truth(res.truth, "boxes").to_pydict()
    lab = np.asarray(b["labelled"])
    assert len(rows) == lab.sum()
    assert rows[:, 0].min() >= 1 and rows[:, 0].max() <= scene["camera"]["frames"]
    assert (rows[:, 6] == 1).all() and (rows[:, 7] == 1).all()
    frame = np.asarray(b["frame_id"])[lab] + 1
    ident = np.asarray(b["apple_id"])[lab] + 1
    assert (rows[:, 0] == frame).all() and (rows[:, 1] == ident).all()
    x1 = np.asarray([v for v, k in zip(b["x1_px"], lab) if k])
    assert np.allclose(rows[:, 2], x1, atol=0.006)
    # harvest.csv: per-row totals of the apples table; fruit rows carry nearly all of it
    apples = read_truth(res.truth, "apples").to_pydict()
    with open(truth_path(res.truth, "harvest")) as fh:
        h = list(csv.DictReader(fh))
    assert sum(int(r["apples"]) for r in h) == len(apples["apple_id"])
    assert sum(float(r["kg"]) for r in h) == pytest.approx(sum(apples["mass_kg"]), abs=0.05 * len(h))
    fuji = [r for r in h if r["cultivar"] == "Fuji"]
    assert sum(int(r["apples"]) for r in fuji) >= 0.95 * len(apples["apple_id"])
    summary = json.loads(truth_path(res.truth, "summary").read_text())
    nv = np.asarray(apples["n_frames_visible"])
    assert summary["visibility"]["share_never_visible"] == pytest.approx((nv == 0).mean())
    assert (nv == np.bincount(np.asarray(b["apple_id"])[lab], minlength=len(nv))).all()
