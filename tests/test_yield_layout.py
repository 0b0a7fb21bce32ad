"""The block's planting plan as a layout CSV (tree form, row form), the twin's plan, the field numbering of
inferred rows and trees, and no phantom trees."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from schemas.errors import InputDataError
from stages.common.frames import RunFrames
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import RowsConfig
from tests.worlds.yieldmap import make_world


def _run(w, layout=None, landmarks=None, **rows):
    return yield_map(landmarks if landmarks is not None else w.landmarks_refined, w.observations, w.poses_refined,
                     w.camera, w.georef, layout=layout, config=YieldConfig(rows=RowsConfig(**rows)))


def _along(w) -> np.ndarray:
    th = math.radians(w.azimuth_deg)
    return np.array([math.sin(th), math.cos(th)])


def _trunks(w, trees_per_row: int) -> np.ndarray:
    """``(R, T, 2)`` true trunk positions ENU [m] (the world plants trees 1 m apart from each row start)."""
    return w.row_starts[:, None, :] + np.arange(trees_per_row)[None, :, None] * _along(w)[None, None, :]


def _write_csv(path, header, lines):
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(header)
        wr.writerows(lines)
    return path


def _lonlat(frames: RunFrames, xy: np.ndarray) -> np.ndarray:
    g = frames.enu_to_wgs84(np.column_stack([xy, np.zeros(len(xy))]))
    return g[:, [1, 0]]


def test_a_tree_csv_gives_every_tree_its_growers_id_fruitless_trees_and_rows_included(tmp_path):
    w = make_world(rows=2, trees_per_row=5, seed=61)
    f = RunFrames.from_origin(w.georef.origin, w.georef.crs_epsg)
    trunks = _trunks(w, 5)
    # the plan has a third row without any fruit, 3.5 m beyond the last one
    extra = trunks[-1] + 3.5 * (w.row_starts[1] - w.row_starts[0]) / 3.5
    plan = np.concatenate([trunks, extra[None]])
    lines = []
    for r in range(3):
        ll = _lonlat(f, plan[r])
        for t in range(5):
            lines.append([r + 1, t + 1, f"{ll[t, 0]:.9f}", f"{ll[t, 1]:.9f}", 80.0 + t])
    path = _write_csv(tmp_path / "layout.csv", ["row", "tree", "x", "y", "trunk_diameter_mm"], lines)
    # tree 3 of row 1 bears no fruit
    keep = w.true_tree != 10003
    y = _run(w, layout=path, landmarks=w.landmarks_refined.filter(keep))
    t = y["trees"]
    assert t.num_rows == 15 and t.column("source").to_pylist() == ["layout"] * 15
    ids = t.column("tree_id").to_pylist()
    assert sorted(ids) == [r * 10000 + k for r in (1, 2, 3) for k in range(1, 6)]
    count = dict(zip(ids, t.column("count").to_pylist()))
    assert count[10003] == 0 and all(count[30000 + k] == 0 for k in range(1, 6))
    assert y["rows"].column("row_id").to_pylist() == [1, 2, 3]
    # every apple on its own trunk's tree: apples hang 0.15 m (sd) around it, half a spacing is 3.3 sd
    got = y["apples"].column("tree_id").to_numpy()
    assert np.mean(got == w.true_tree[keep]) > 0.99
    # crop load: count / (pi d^2 / 4), d = 80 + t mm
    d_cm = (80.0 + (np.array(ids) % 10000 - 1)) / 10.0
    np.testing.assert_allclose(t.column("tcsa_cm2").to_numpy(), math.pi * d_cm ** 2 / 4.0)
    np.testing.assert_allclose(t.column("fruit_per_tcsa_cm2").to_numpy(),
                               np.array([count[i] for i in ids]) / (math.pi * d_cm ** 2 / 4.0))


def test_a_row_csv_of_first_and_last_trees_plus_spacing_places_the_trees_between(tmp_path):
    w = make_world(rows=2, trees_per_row=6, seed=62)
    f = RunFrames.from_origin(w.georef.origin, w.georef.crs_epsg)
    en_s = f.enu_to_projected(np.column_stack([w.row_starts, np.zeros(2)]))
    en_e = f.enu_to_projected(np.column_stack([w.row_ends, np.zeros(2)]))
    lines = [[f"R{r + 1}", *en_s[r], *en_e[r], "1.0", ""] for r in range(2)]
    lines[1][-2:] = ["", "6"]  # the second row gives its tree count instead of the spacing
    header = ["row", "x_first", "y_first", "x_last", "y_last", "spacing_m", "trees"]
    path = _write_csv(tmp_path / "rows.csv", header, lines)
    y = _run(w, layout=path, layout_crs=f"EPSG:{f.crs_epsg}")
    t = y["trees"]
    assert t.num_rows == 12
    xy = np.stack([t.column("x_m").to_numpy(), t.column("y_m").to_numpy()], 1)
    truth = _trunks(w, 6).reshape(-1, 2)
    # through UTM and back: millimetres
    assert np.max(np.min(np.linalg.norm(xy[:, None] - truth[None], axis=-1), axis=1)) < 0.01
    assert t.column("trunk_diameter_mm").null_count == 12 and t.column("fruit_per_tcsa_cm2").null_count == 12


def test_a_layout_csv_without_coordinates_is_an_error_naming_the_file_and_columns(tmp_path):
    path = _write_csv(tmp_path / "bad.csv", ["row", "tree", "lon"], [[1, 1, 0.0]])
    w = make_world(rows=1, trees_per_row=3, seed=63)
    with pytest.raises(InputDataError, match=r"bad.csv: needs columns 'x', 'y'"):
        _run(w, layout=path)
    path = _write_csv(tmp_path / "text.csv", ["row", "tree", "x", "y"], [[1, 1, "east", 0.0]])
    with pytest.raises(InputDataError, match=r"text.csv: line 2: column 'x' = 'east' is not a number"):
        _run(w, layout=path)


@pytest.mark.parametrize(("corner", "azimuth", "first_row_west", "first_tree_south"), [
    ("south-west", 12.0, True, True), ("south-east", 12.0, False, True), ("north-west", 12.0, True, False),
    ("north-east", 192.0, False, False)])
def test_inferred_rows_and_trees_are_numbered_from_the_configured_corner(corner, azimuth, first_row_west,
                                                                         first_tree_south):
    w = make_world(rows=3, trees_per_row=6, azimuth_deg=azimuth, seed=64)
    y = _run(w, origin_corner=corner)
    rows = y["rows"].sort_by("row_id")
    x0 = rows.column("x0_m").to_numpy()
    assert (np.diff(x0) > 0).all() == first_row_west and (np.diff(x0) < 0).all() != first_row_west
    t = y["trees"].filter(np.asarray(y["trees"].column("row_id").to_numpy()) == 1).sort_by("tree_id")
    ty = t.column("y_m").to_numpy()
    assert ((np.diff(ty) > 0).all() if first_tree_south else (np.diff(ty) < 0).all())
    # rows start at the corner's end: (x0, y0) is the end of tree 1
    r1 = rows.slice(0, 1).to_pylist()[0]
    t1 = np.array([t.column("x_m")[0].as_py(), ty[0]])
    assert np.hypot(*(t1 - [r1["x0_m"], r1["y0_m"]])) < np.hypot(*(t1 - [r1["x1_m"], r1["y1_m"]]))


def test_inferred_trees_are_the_planted_ones_no_phantoms_and_an_inner_fruitless_tree_is_kept():
    n_trees = 10
    w = make_world(rows=2, trees_per_row=n_trees, apples_per_tree=20, seed=65, cluster_sd_m=0.15)
    keep = w.true_tree != 10005  # an empty tree inside row 1
    y = _run(w, landmarks=w.landmarks_refined.filter(keep))
    t = y["trees"]
    # apples hang +-0.45 m (3 sd) around the end trunks, so the fruit spans ~9.9 m of a 9 m row: slots half a
    # spacing beyond it hold ~1 % of an end tree's apples, far below the 25 % an end tree needs
    assert t.num_rows == 2 * n_trees
    xy = np.stack([t.column("x_m").to_numpy(), t.column("y_m").to_numpy()], 1)
    truth = _trunks(w, n_trees).reshape(-1, 2)
    dist = np.min(np.linalg.norm(xy[:, None] - truth[None], axis=-1), axis=1)
    # the phase is a circular mean over ~190 apples with sd 0.15 m: sd ~1 cm; 5 cm is 5 sd
    assert dist.max() < 0.05
    count = dict(zip(t.column("tree_id").to_pylist(), t.column("count").to_pylist()))
    assert count[10005] == 0


def test_a_wide_canopy_makes_no_phantom_trees_at_the_row_ends():
    w = make_world(rows=1, trees_per_row=10, apples_per_tree=30, seed=66, cluster_sd_m=0.3)
    # apples spread 0.3 m (sd) along the row reach ~0.9 m beyond the end trunks: the former placement (every
    # slot within half a spacing of the fruit's extent) adds a tree beyond each end; the slot beyond an end
    # tree collects the apples more than 0.5 m out, P(N(0, 0.3) > 0.5) ~ 5 % of that tree's, below the 25 %
    assert _run(w, end_tree_share=0.0)["trees"].num_rows > 10
    assert _run(w)["trees"].num_rows == 10
