"""The placerec stage on a block of point-cloud trees (tests.worlds.placerec): keyframes every 0.5 m, two row
segments and a turn, descriptors and index written, a second traversal (other noise, driven backwards)
re-localised against the first, and a run without LiDAR left with an empty, valid result and its reason."""

from __future__ import annotations

import numpy as np
import pytest

from schemas import placerec as ps
from schemas.table import read_table
from stages.placerec import PlacerecConfig, placerec
from stages.placerec.index import load_index
from stages.placerec.stage import NO_LIDAR
from tests.worlds import placerec as world

STEP_M = 0.25
"""travel between scans of the test drives (half a keyframe spacing) [m]"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("placerec")
    pts = world.block(seed=3)
    out = {}
    for name, rev, seed in (("first", False, 1), ("later", True, 2)):
        d = world.drive(reverse=rev, step_m=STEP_M)
        (base / name).mkdir()
        lidar = world.lidar_table(base / name / "lidar.parquet", d, world.scans(pts, d, seed))
        out[name] = (d, lidar, world.poses_table(d), base / name)
    return out


def _run(runs, name, reference=None):
    _, lidar, poses, folder = runs[name]
    work = folder / "work"
    work.mkdir(exist_ok=True)
    cfg = PlacerecConfig(reference_run="first" if reference else None)
    return placerec(lidar, poses, config=cfg, workdir=work, reference=reference)


def test_keyframes_segments_and_index(runs):
    d = runs["first"][0]
    res = _run(runs, "first")
    t = res["descriptors"]
    ps.DESCRIPTORS.validate(t)
    # a keyframe each time the travel passes a multiple of 0.5 m: path length / 0.5 (+1 for the first)
    travel = np.sum(np.linalg.norm(np.diff(d.xyz[:, :2], axis=0), axis=1))
    assert abs(t.num_rows - (np.floor(travel / 0.5) + 1)) <= 1
    kf_travel = t.column("travel_m").to_numpy()
    # consecutive keyframes are a spacing apart, less at most one scan step (the scan that first passes the mark)
    assert np.all(np.diff(kf_travel) >= 0.5 - STEP_M - 1e-9)
    # two straight corridor passes and a U-turn between them
    seg = t.column("segment_id").to_numpy()
    assert sorted(set(seg.tolist())) == [-1, 0, 1]
    off = t.column("corridor_offset_m").to_numpy()
    assert abs(abs(np.median(off[seg == 1])) - world.ROW_SPACING_M) < 0.2
    rep = res["placerec_report"]
    assert rep.skipped is None and rep.keyframes == t.num_rows and rep.segments == 2
    index = load_index(res["index"])
    assert index.ntotal == t.num_rows and index.d == 20  # one ring key (20 rings) per keyframe


def test_reversed_traversal_relocalises_against_the_first(runs):
    first = _run(runs, "first")
    ref_files = [runs["first"][3] / "descriptors.parquet", first["index"]]
    import pyarrow.parquet as pq

    pq.write_table(first["descriptors"], ref_files[0])
    later = _run(runs, "later", reference=ref_files)
    c = later["candidates"]
    ps.CANDIDATES.validate(c)
    top = c.filter(c.column("rank").to_numpy() == 1)
    qd, rd = later["descriptors"], read_table(str(ref_files[0]), ps.DESCRIPTORS)
    qxy = np.column_stack([qd.column("x_m").to_numpy(), qd.column("y_m").to_numpy()])
    rxy = np.column_stack([rd.column("x_m").to_numpy(), rd.column("y_m").to_numpy()])
    qi, ri = top.column("query_keyframe_id").to_numpy(), top.column("reference_keyframe_id").to_numpy()
    err = np.linalg.norm(qxy[qi] - rxy[ri], axis=1)
    straight = qd.column("segment_id").to_numpy()[qi] >= 0
    # in the corridors the best candidate is the same place (within two keyframe spacings) for most queries
    assert np.mean(err[straight] < 1.0) > 0.8
    # the drive came back the other way: the aligning heading change is ~180 deg
    yaw = np.abs(top.column("yaw_shift_deg").to_numpy()[straight][err[straight] < 1.0])
    assert np.median(yaw) > 180 - 2 * 6.0  # within two sectors (6 deg each)
    assert later["placerec_report"].query.reference_entries == first["descriptors"].num_rows


def test_run_without_lidar_gets_an_empty_valid_result(runs, tmp_path, caplog):
    d = runs["first"][0]
    lidar = world.lidar_table(tmp_path / "lidar.parquet", d, [])
    res = placerec(lidar, world.poses_table(d), config=PlacerecConfig(), workdir=tmp_path)
    assert res["descriptors"].num_rows == 0 and res["candidates"].num_rows == 0
    ps.DESCRIPTORS.validate(res["descriptors"])
    assert res["placerec_report"].skipped == NO_LIDAR and "needs LiDAR" in caplog.text
    assert load_index(res["index"]).ntotal == 0


def test_cli_query_matches_the_stage_query(runs, project):
    """`orchard placerec query` reads two runs' stage outputs and gives the pairs the stage's own query gives."""
    import json

    import pyarrow.parquet as pq

    for name in ("first", "later"):
        project.write_run(name, "ingest:\n  source:\n    kind: synthetic\n")
        res = _run(runs, name)
        d = project.stage_dir(name, "placerec")
        d.mkdir(parents=True)
        pq.write_table(res["descriptors"], d / "descriptors.parquet")
        res["index"].replace(d / "index.faiss")
        (d / "manifest.json").write_text(json.dumps({"outputs": {"descriptors": {"file": "descriptors.parquet"},
                                                                 "index": {"file": "index.faiss"}}}))
    rc, _, err = project.cli("placerec", "query", "later", "--against", "first")
    assert rc == 0, err
    got = pq.read_table(project.root / "reports" / "later" / "placerec_candidates_first.parquet")
    ref = project.stage_dir("first", "placerec")
    want = _run(runs, "later", reference=[ref / "descriptors.parquet", ref / "index.faiss"])["candidates"]
    assert got.num_rows == want.num_rows > 0
    for col in ("query_keyframe_id", "reference_keyframe_id", "rank", "distance"):
        assert got.column(col).to_pylist() == want.column(col).to_pylist()
    rc, _, err = project.cli("placerec", "query", "later", "--against", "nosuchrun")
    assert rc == 1 and "reference run 'nosuchrun' does not exist" in err and len(err.strip().splitlines()) == 1


def test_learned_descriptor_from_a_weights_file(runs, tmp_path):
    """descriptor: scdce3d reads the weights it is given; its descriptor is the index key (L2-normalised)."""
    pytest.importorskip("torch")
    from stages.placerec.learned import build_model, save_weights

    arch = {"channels": 8, "dim": 16, "hidden": 4}
    w = save_weights(build_model("scdce3d", **arch).eval(), "scdce3d", arch, tmp_path / "w.pt")
    _, lidar, poses, _ = runs["first"]
    res = placerec(lidar, poses, config=PlacerecConfig(descriptor="scdce3d", points_per_scan=256), workdir=tmp_path,
                   weights=[w])
    t = res["descriptors"]
    key = np.array(t.column("key").to_pylist(), np.float32)
    assert key.shape == (t.num_rows, 16) and np.allclose(np.linalg.norm(key, axis=1), 1, atol=1e-5)
    assert np.array_equal(key, np.array(t.column("descriptor").to_pylist(), np.float32))
    assert load_index(res["index"]).d == 16
