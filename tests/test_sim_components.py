"""The twin's parts against known truth: boxes from a z-buffer, meshes, layout, drive, sensors, sun."""

from __future__ import annotations

import math
from datetime import datetime, timezone

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import preset, with_overrides
from sim.appearance import value_noise
from sim.camera import CameraModel
from sim.gnss import simulate_gnss
from sim.imu import normal_gravity, simulate_imu
from sim.layout import OrchardFrame
from sim.mesh import icosphere, kites
from sim.params import CameraParams, TruthParams
from sim.posenoise import fused_poses, turn_activity
from sim.rng import stream
from sim.smooth import smooth_signal
from sim.stats import pose_errors
from sim.sun import sun_direction
from sim.transforms import make_T
from sim.visibility import frame_boxes
from sim.world import build_world


@pytest.fixture(scope="module")
def world():
    return build_world(preset("tiny"), 0)


def _sphere_mask(cam: CameraModel, c: np.ndarray, r: float) -> np.ndarray:
    """Pixels whose centre ray hits the sphere (camera frame), row-major."""
    d = cam.rays.astype(float)
    proj = d @ c
    miss2 = c @ c - proj ** 2 / np.einsum("nc,nc->n", d, d)
    return (miss2 <= r * r) & (proj > 0)


def test_boxes_and_visibility_of_a_known_sphere():
    cam = CameraModel(200, 100, 100.0, 100.0, 99.5, 49.5)
    c, r = np.array([0.1, -0.05, 2.0]), 0.25
    mask = _sphere_mask(cam, c, r)
    buf = np.where(mask, 0, -1)
    # an occluder hides every pixel column left of the projected centre
    u0 = cam.fx * c[0] / c[2] + cam.cx
    cols = np.arange(cam.width * cam.height) % cam.width
    buf_half = np.where(cols < round(u0), -1, buf)
    rule = TruthParams(min_visibility=0.3, min_visible_px=10, min_box_side_px=2)
    T = make_T(np.eye(3), np.zeros(3))
    full = frame_boxes(buf, cam, T, c[None], np.array([r]), np.array([0]), rule)
    half = frame_boxes(buf_half, cam, T, c[None], np.array([r]), np.array([0]), rule)
    assert full.visible_px[0] == mask.sum() == full.total_px[0] and full.visibility[0] == 1.0
    # exact extent of the projected sphere: tangent planes through the camera centre
    ang = math.atan2(c[0], c[2]) + math.asin(r / math.hypot(c[0], c[2]))
    assert full.full_box[0, 2] == pytest.approx(cam.fx * math.tan(ang) + cam.cx, abs=1e-4)
    assert full.uv[0] == pytest.approx([u0, cam.fy * c[1] / c[2] + cam.cy])
    # the visible box covers the outer edges of the extreme pixels: within half a pixel of the silhouette
    assert abs(full.vis_box[0, 0] - full.full_box[0, 0]) <= 1.0 and abs(full.vis_box[0, 2] - full.full_box[0, 2]) <= 1.0
    assert half.total_px[0] == full.total_px[0]
    assert half.visibility[0] == pytest.approx(np.sum(buf_half == 0) / mask.sum())
    assert 0.4 < half.visibility[0] < 0.6 and half.labelled[0]
    assert half.vis_box[0, 0] == pytest.approx(round(u0) - 0.5)
    # truncation by the image border counts as invisible, like occlusion
    edge = np.array([-2.2, 0.0, 2.0])
    m2 = _sphere_mask(cam, edge, r)
    t = frame_boxes(np.where(m2, 0, -1), cam, T, edge[None], np.array([r]), np.array([0]), rule)
    # the unclipped count: the same pixel grid extended 300 px beyond every border
    big = CameraModel(cam.width + 600, cam.height + 600, cam.fx, cam.fy, cam.cx + 300, cam.cy + 300)
    total = _sphere_mask(big, edge, r).sum()
    assert t.total_px[0] == total and t.visible_px[0] == m2.sum() < total
    assert t.visibility[0] == pytest.approx(m2.sum() / total)


def test_mesh_primitives():
    for level in (0, 1, 2):
        V, F = icosphere(level)
        assert len(F) == 20 * 4 ** level and np.allclose(np.linalg.norm(V, axis=1), 1.0)
    a, b = np.array([0.05]), np.array([0.02])
    V, F, owner = kites(np.zeros((1, 3)), np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]), a, b)
    tri = V[F].astype(float)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert area == pytest.approx(1.8 * a[0] * b[0], rel=1e-5) and (owner == 0).all()


@settings(max_examples=50, deadline=None)
@given(st.floats(-180, 180), st.floats(-500, 500), st.floats(-500, 500))
def test_orchard_frame_round_trip(az, u, v):
    fr = OrchardFrame(az)
    x, y = fr.to_enu(u, v)
    uu, vv = fr.from_enu(x, y)
    assert uu == pytest.approx(u, abs=1e-9) and vv == pytest.approx(v, abs=1e-9)
    assert np.cross(np.append(fr.along, 0), np.append(fr.across, 0))[2] == pytest.approx(1.0)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1e4, 1e4), min_size=1, max_size=20), st.integers(0, 1000))
def test_value_noise_is_bounded(xs, seed):
    x = np.asarray(xs)
    n = value_noise(x, x[::-1], seed)
    assert ((n >= 0) & (n <= 1)).all()


def test_smooth_signal_has_its_standard_deviation():
    s = smooth_signal(stream(0, "test"), [0.5, 2.0], (1.0, 10.0), terms=10)
    x = s(np.linspace(0, 5000, 200_000))
    assert np.mean(x, 0) == pytest.approx([0, 0], abs=0.05)
    # the variance of a sum of sinusoids with amplitudes a is sum a^2 / 2
    assert np.std(x, 0) == pytest.approx([0.5, 2.0], rel=0.03)


def test_orchard_is_plausible():
    w = build_world(preset("demo"), 5)
    o, p = w.orchard, preset("demo").orchard
    a = o.apples
    d = 2 * a.radius
    # Fuji-like sizes: clipped normal, mean within 4 standard errors
    assert abs(d.mean() - p.apple_diameter_mean_m) < 4 * p.apple_diameter_sd_m / np.sqrt(a.n)
    assert d.std() == pytest.approx(p.apple_diameter_sd_m, rel=0.15)
    assert a.density.mean() == pytest.approx(p.apple_density_kg_m3, rel=0.01)
    assert a.density.mean() == pytest.approx(0.200 / (4 / 3 * math.pi * 0.04 ** 3), rel=0.01)
    from scipy.spatial import cKDTree

    pairs = cKDTree(a.centre).query_pairs(0.11, output_type="ndarray")
    gap = np.linalg.norm(a.centre[pairs[:, 0]] - a.centre[pairs[:, 1]], axis=1) - a.radius[pairs].sum(1)
    assert (gap >= 0).all()
    fruit = o.rows.fruit[a.row_index]
    assert fruit.mean() > 0.98 and o.rows.n == 2 * p.fruit_rows + 1
    expected = p.fruit_rows * p.trees_per_row * p.apples_per_tree
    assert 0.7 * expected < fruit.sum() < 1.3 * expected
    # the paper's two-tree gap in the last fruit row: consecutive fruitless trees there
    last = o.rows.last_fruit_index
    t = o.trees
    idx = np.flatnonzero(t.row_index == last)
    empty = t.fruitless[idx]
    assert any(empty[i] and empty[i + 1] for i in range(len(empty) - 1))
    assert not np.isin(a.tree, idx[empty]).any()
    # apples stay inside their canopy wall (may poke half a radius out of its face)
    hw = o.rows.half_width(a.row_index, a.centre[:, 2] - o.terrain.height(a.centre[:, 0], a.centre[:, 1]))
    assert (np.abs(a.depth_m) <= hw + 0.6 * a.radius + 0.05).all()
    # branches span the paper's diameters (6-94 mm)
    dia = 2 * np.concatenate([o.branches.r0, o.branches.r1])
    assert dia.min() >= 0.006 - 1e-12 and dia.max() <= 0.094 + 1e-12


def test_drive_scans_both_sides_of_every_fruit_row(world):
    tr, o, p = world.traj, world.orchard, world.params
    t = np.arange(0, tr.duration_s, 0.05)
    rows = tr.scanned_row(t)
    T = tr.camera(t)
    u, v = o.frame.from_enu(T[:, 0, 3], T[:, 1, 3])
    for r in np.flatnonzero(o.rows.fruit):
        on = rows == r
        side = np.sign(v[on] - o.rows.v_m[r])
        assert (side > 0).sum() > 50 and (side < 0).sum() > 50
        dist = np.abs(v[on] - o.rows.v_m[r])
        # the camera keeps its distance to the row plane up to the driver's wander
        assert np.abs(dist - p.traversal.camera_to_row_m).max() < 5 * p.traversal.lateral_wander_m + 0.05
        # and looks at the row: the optical axis points across the corridor towards it
        axis_v = o.frame.vec_from_enu(T[on, :3, 2])[:, 1]
        assert (np.sign(axis_v) == -side).all()
    dt = np.diff(t)
    speed = np.linalg.norm(np.diff(tr.vehicle(t)[:, :3, 3], axis=0), axis=1) / dt
    straight = (rows[1:] >= 0) & (np.abs(np.degrees(tr.yaw_rate(t[1:]))) < 2)
    assert np.median(speed[straight]) == pytest.approx(p.traversal.speed_m_s, rel=0.03)


def test_imu_integrates_to_the_true_motion(world):
    p = world.params
    short = world.traj
    imu = simulate_imu(short, p.imu, p.site, world.start_ns, 0)
    t = (imu.stamp_ns - world.start_ns) / 1e9
    g = normal_gravity(p.site.latitude_deg, p.site.altitude_m)
    T = short.imu(t)
    k0, k1 = 400, 600  # one second of samples on the first corridor
    dt = 1.0 / p.imu.rate_hz
    # rotate body-frame specific force to ENU with the true attitude, remove gravity, integrate twice
    a_w = np.einsum("nij,nj->ni", T[k0:k1, :3, :3], imu.accel[k0:k1]) - np.array([0, 0, g])
    p0 = T[k0, :3, 3]
    v0 = (short.imu([t[k0] + 1e-3])[0, :3, 3] - short.imu([t[k0] - 1e-3])[0, :3, 3]) / 2e-3
    vel = v0 + np.cumsum(a_w, 0) * dt
    pos = p0 + np.cumsum(vel, 0) * dt
    drift_bound = 0.5 * 4 * p.imu.accel_bias_m_s2 * 1.0 ** 2 + 0.01
    assert np.linalg.norm(pos[-1] - T[k1, :3, 3]) < drift_bound
    # gyro: integrated rates against the true relative rotation
    from scipy.spatial.transform import Rotation

    R = Rotation.identity()
    for w in imu.gyro[k0:k1]:
        R = R * Rotation.from_rotvec(w * dt)
    rel = Rotation.from_matrix(T[k0, :3, :3].T @ T[k1, :3, :3])
    err = np.degrees((R.inv() * rel).magnitude())
    assert err < np.degrees(4 * p.imu.gyro_bias_rad_s * 1.0) + 0.2
    # the rig accelerates by about 1 m/s^2 (mast sway, bounce, turns): |f| = g to within a few per cent
    assert np.linalg.norm(imu.accel, axis=1).mean() == pytest.approx(g, rel=0.03)


def test_gnss_noise_model(world):
    p = world.params.gnss
    fixes = simulate_gnss(world.traj, world.lever_arm, p, world.params.site, world.start_ns, 0)
    stamps = fixes.stamp_ns - world.start_ns
    period = 1e9 / p.rate_hz
    assert np.allclose(stamps / period, np.round(stamps / period))
    rtk = ~fixes.degraded
    assert (fixes.status[rtk] == 2).all() and (fixes.status[~rtk] == p.degraded_status).all()
    e = fixes.err_enu[rtk]
    # RTK error: white noise plus the slow wander, per axis
    sh = math.hypot(p.rtk_sigma_m[0], p.rtk_walk_m)
    assert np.std(e[:, 0]) == pytest.approx(sh, rel=0.5) and np.abs(e[:, :2]).max() < 6 * sh
    assert (fixes.cov[rtk, 0] == pytest.approx(p.reported_sigma_m[0] ** 2))


def test_fused_pose_errors_follow_their_model(world):
    tr, p = world.traj, world.params.fused
    stamps = world.frame_stamps
    T = tr.camera(world.t(stamps))
    f = fused_poses(tr, T, stamps, world.start_ns, p, 0)
    dt, dr = pose_errors(T, f.T)
    assert 0.05 < dt.mean() < 1.0 and 0.5 < dr.mean() < 8.0
    a = turn_activity(tr, world.t(stamps), p)
    assert a.max() > 0.5 and a.min() < 0.05
    # errors are scaled up by turns: same seed, no turn gain, smaller errors where activity is high
    calm = fused_poses(tr, T, stamps, world.start_ns, p.model_copy(update={"turn_gain": 0.0}), 0)
    dt0, dr0 = pose_errors(T, calm.T)
    hot = a > 0.5
    assert dr[hot].mean() > dr0[hot].mean()


def test_sun_position_at_the_equinox():
    # 2025-03-20, about the March equinox: the noon sun stands 90 - |latitude| high, due north (southern site)
    lat, lon = -28.51, -50.88
    day = datetime(2025, 3, 20, tzinfo=timezone.utc).timestamp()
    best = max((sun_direction(int((day + m * 60) * 1e9), lat, lon)[2], m) for m in range(11 * 60, 19 * 60))
    el, minute = best
    assert el == pytest.approx(90 - abs(lat), abs=1.0)
    _, az, _ = sun_direction(int((day + minute * 60) * 1e9), lat, lon)
    assert min(az, 360 - az) < 3.0
    # local solar noon is about 4 minutes per degree of longitude after 12:00 UTC
    assert minute / 60 == pytest.approx(12 - lon / 15, abs=0.25)


def test_overrides_keep_the_field_of_view():
    base = preset("demo")
    hd = with_overrides(base, width_px=1280, height_px=720, fps=30, max_duration_s=12)
    a, b = CameraModel.from_params(base.camera), CameraModel.from_params(hd.camera)
    assert b.fx / a.fx == pytest.approx(1280 / base.camera.width_px)
    assert hd.camera.fps == 30 and hd.traversal.max_duration_s == 12 and hd.orchard == base.orchard
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        CameraParams(width_px=640, colour="red")


def test_every_parameter_is_documented():
    import sim.params as P
    from stages.simulate.config import SimConfig

    models = [c for c in vars(P).values() if isinstance(c, type) and issubclass(c, P.SimModel) and c is not P.SimModel]
    from tests.conftest import field_docs

    undocumented = [f"{m.__name__}.{f}" for m in models + [SimConfig] for f, info in m.model_fields.items()
                    if not (info.description or field_docs(m).get(f))]
    assert len(models) >= 10 and undocumented == []


def test_presets_have_their_scale():
    from sim.layout import make_rows
    from sim.terrain import Terrain
    from sim.trajectory import build_trajectory
    from sim.world import sample_stamps

    def frames(name: str) -> int:
        p = preset(name)
        rows = make_rows(p.orchard, stream(0, "orchard.rows"))
        frame = OrchardFrame(p.orchard.row_azimuth_deg)
        tr = build_trajectory(rows, frame, Terrain.from_params(p.site, stream(0, "terrain")), p.traversal, p.rig, 0)
        return len(sample_stamps(0, p.camera.fps, tr.duration_s))

    paper = preset("paper")
    assert (paper.camera.width_px, paper.camera.height_px, paper.camera.fps) == (1920, 1200, 30.0)
    # the paper: ~29,000 frames and ~10,000 apples on four fruit rows
    assert 25_000 < frames("paper") < 31_000
    o = paper.orchard
    assert o.fruit_rows == 4 and 9_000 < o.fruit_rows * o.trees_per_row * o.apples_per_tree < 11_000
    d = preset("demo").orchard
    assert d.fruit_rows == 4 and 1_000 < d.fruit_rows * d.trees_per_row * d.apples_per_tree < 3_000
    assert 1_000 < frames("demo") < 4_000 and frames("tiny") < 400
