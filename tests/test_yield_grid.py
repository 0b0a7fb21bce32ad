"""The mass grid and the totals: invariants (Hypothesis) and cell geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from schemas.reports.base import report_json
from schemas.errors import ConfigError
from schemas.yieldmap import APPLES, GRID, ROWS, TREES
from stages.common.frames import RunFrames
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import GridConfig, UncertaintyConfig
from stages.yieldmap.grid import build_grid, cell_ids
from tests.worlds.yieldmap import make_world

WORLD = make_world(rows=2, trees_per_row=4, seed=11, box_sigma_px=1.0, position_sigma_m=0.01)


def _run(size_m: float, seed: int = 0):
    cfg = YieldConfig(grid=GridConfig(size_m=size_m), uncertainty=UncertaintyConfig(samples=20, seed=seed))
    w = WORLD
    return yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=cfg)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(0.2, 6.0), st.floats(0.2, 6.0))
def test_total_mass_is_the_sum_over_apples_cells_rows_and_trees_at_any_grid_size(d1, d2):
    a, b = _run(d1), _run(d2)
    for y in (a, b):
        total = report_json(y["yield_summary"])["mass_kg"]["nominal"]
        apples_kg = y["apples"].column("mass_g").to_numpy().sum() / 1000
        cells_kg = y["grid"].column("mass_kg").to_numpy().sum()
        rows_kg = y["rows"].column("mass_kg").to_numpy().sum()
        trees_kg = y["trees"].column("mass_kg").to_numpy().sum()
        unassigned = y["apples"].column("row_id").is_null().to_numpy(zero_copy_only=False)
        un_kg = y["apples"].column("mass_g").to_numpy()[unassigned].sum() / 1000
        assert apples_kg == pytest.approx(total, rel=1e-12)
        assert cells_kg == pytest.approx(total, rel=1e-12)
        assert rows_kg + un_kg == pytest.approx(total, rel=1e-12)
        assert trees_kg == pytest.approx(total, rel=1e-12)
        assert y["grid"].column("count").to_numpy().sum() == y["apples"].num_rows
        # per-cell intervals bracket the nominal mass
        g = y["grid"]
        assert (g.column("mass_lo_kg").to_numpy() <= g.column("mass_kg").to_numpy() + 1e-15).all()
        assert (g.column("mass_hi_kg").to_numpy() >= g.column("mass_kg").to_numpy() - 1e-15).all()
    # re-gridding keeps the totals
    assert a["grid"].column("mass_kg").to_numpy().sum() == pytest.approx(
        b["grid"].column("mass_kg").to_numpy().sum(), rel=1e-12)


def test_cells_are_aligned_to_multiples_of_the_size_and_hold_their_apples():
    y = _run(0.5)
    g, a = y["grid"], y["apples"]
    e0 = g.column("easting_min_m").to_numpy()
    n0 = g.column("northing_min_m").to_numpy()
    np.testing.assert_allclose(np.mod(e0 / 0.5, 1.0), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.mod(n0 / 0.5, 1.0), 0.0, atol=1e-9)
    row = np.searchsorted(g.column("cell_id").to_numpy(), a.column("cell_id").to_numpy())
    e, n = a.column("easting_m").to_numpy(), a.column("northing_m").to_numpy()
    assert ((e >= e0[row]) & (e < e0[row] + 0.5) & (n >= n0[row]) & (n < n0[row] + 0.5)).all()
    np.testing.assert_allclose(g.column("kg_per_m2").to_numpy(), g.column("mass_kg").to_numpy() / 0.25)
    for t, schema in ((a, APPLES), (g, GRID), (y["rows"], ROWS), (y["trees"], TREES)):
        schema.validate(t)


def test_surveyed_cells_cover_the_trajectory_corridor_and_nothing_far_away():
    apples = np.array([[100.2, 200.7]])
    traj = np.column_stack([np.linspace(90, 110, 201), np.full(201, 200.0)])
    g = build_grid(apples, traj, 1.0, 2.0, 10 ** 6)
    # brute force: every cell of a wide box whose centre is within 2 m of a path sample (or holds the apple)
    ii, jj = np.meshgrid(np.arange(80, 121), np.arange(190, 211), indexing="ij")
    cx, cy = ii.ravel() + 0.5, jj.ravel() + 0.5
    d = np.min(np.hypot(cx[:, None] - traj[None, :, 0], cy[:, None] - traj[None, :, 1]), axis=1)
    want = set(zip(ii.ravel()[d <= 2.0], jj.ravel()[d <= 2.0])) | {(100, 200)}
    assert set(zip(g.ix.tolist(), g.iy.tolist())) == want
    assert len(g.ix) == len(np.unique(cell_ids(g.ix, g.iy)))
    assert g.ix[g.apple_cell[0]] == 100 and g.iy[g.apple_cell[0]] == 200


def test_a_grid_too_fine_for_the_area_is_refused():
    traj = np.array([[0.0, 0.0], [1000.0, 1000.0]])
    with pytest.raises(ConfigError, match="size_m"):
        build_grid(np.zeros((0, 2)), traj, 0.01, 5.0, 10 ** 6)


@settings(max_examples=40, deadline=None)
@given(st.floats(-200, 200), st.floats(-200, 200), st.floats(-20, 40))
def test_wgs84_positions_round_trip_to_enu(e, n, u):
    f = RunFrames.from_origin(WORLD.georef.origin, WORLD.georef.crs_epsg)
    g = f.enu_to_wgs84(np.array([[e, n, u]]))
    back = f.wgs84_to_enu(g[:, 0], g[:, 1], g[:, 2])
    np.testing.assert_allclose(back[0], [e, n, u], atol=1e-6)
    p = f.wgs84_to_projected(g[:, 0], g[:, 1])
    ll = f.projected_to_wgs84(p[:, 0], p[:, 1])
    np.testing.assert_allclose(ll, g[:, :2], atol=1e-10)


def test_apples_table_positions_round_trip_through_wgs84():
    y = _run(1.0)
    a = y["apples"]
    f = RunFrames.from_origin(WORLD.georef.origin, WORLD.georef.crs_epsg)
    back = f.wgs84_to_enu(a.column("latitude_deg").to_numpy(), a.column("longitude_deg").to_numpy(),
                          a.column("altitude_m").to_numpy())
    enu = np.stack([a.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    np.testing.assert_allclose(back, enu, atol=1e-6)
