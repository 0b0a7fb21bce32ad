"""Could the LiDAR align a row's two passes? ICP between the two sides' submaps against the twin's truth (issue 11).

The two passes along a row's two corridors disagree: apples seen from both sides get landmarks a median 6-8 cm
apart, and the landmark loop closures that should align the passes are about half wrong (the closing note of
this bench's commit). Issue 11 asks for the LiDAR instead: the corridors share the row's trunks, posts, ground
and canopy. This bench measures, on a finished synthetic run, whether point-to-plane ICP between the two sides'
submaps of a stretch of row recovers how far the refined poses misplace one side against the other:

- every LiDAR return is put into ENU twice, through the run's refined poses and through the twin's true poses
  (the same raw points; the truth is read here only, for the evaluation);
- the rows are the run's own inferred rows (``yieldmap.rows``); a return belongs to a row's side when the
  sensor was 1.0-2.6 m from the row's centre line on that side, and to a window of ``--window-m`` along the
  row; only returns within ``--band-m`` of the centre line count (the row itself, not the next one);
- the misalignment of a window is ``e_B - e_A``, each side's median offset of its returns from their true
  positions (a shift of side B against side A; what an ideal alignment would move B by);
- ICP (Open3D, point-to-plane, from identity, ``--voxel-m`` grid, ``--max-corr-m``) moves side B's refined
  submap onto side A's; its shift at the submap's centroid is the estimate.

It prints, per run, the windows' misalignment and the ICP error ``|estimate - misalignment|`` (medians and
90th percentiles), and the share of windows where ICP leaves less than it found. ``--heights-m LO HI`` keeps
the returns between those heights above the stretch's ground only (the trunk zone: the structure both sides
see alike; the canopy's two faces are different surfaces).

Measured on calib (tuning twin; AMD EPYC, 2 cores, 14 s): 12 stretches of 4 m; the refined poses misplace one
side against the other by 2.6 cm (median; p90 3.9 cm); ICP on the whole band leaves 3.2 cm (p90 17.6 cm: the
faces slide across the row), on the trunk zone (-0.2 to 0.6 m) 4.4 -> 3.7 cm. Plain ICP on the twin's 16-beam
scans does not align the passes better than the refinement already does.

    python -m bench.cross_side_lidar calib [--window-m 4] [--band-m 0.6] [--voxel-m 0.03] [--max-corr-m 0.1]
                                           [--heights-m LO HI] [-v]
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
log = logging.getLogger("bench.cross_side_lidar")


def _table(art: Path, stage: str, name: str) -> Path:
    man = json.loads((art / stage / "manifest.json").read_text())
    return art / stage / man["outputs"][name]["file"]


def true_poses(truth: Path, georef) -> object:
    """The twin's camera poses in the run's ENU frame (centres moved through WGS84; rotations kept)."""
    from schemas.ground_truth import read_scene, read_truth
    from stages.common.poses import Poses
    from stages.refine.evaluate import truth_to_run_enu

    t = read_truth(truth, "camera_poses")
    xyz = truth_to_run_enu(np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1), read_scene(truth),
                           georef.origin)
    cols = {n: t.column(n) for n in t.schema.names}
    cols.update({"x_m": pa.array(xyz[:, 0]), "y_m": pa.array(xyz[:, 1]), "z_m": pa.array(xyz[:, 2])})
    return Poses.from_table(pa.table(cols))


def clouds(run: str):
    """Every LiDAR return through the refined and through the true poses, the sensor centre of each, the rows."""
    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas import sensors as ss
    from schemas.reports.georef import GeorefReport
    from schemas.table import TableRef
    from stages.common.lidarmap import scans_to_enu
    from stages.common.poses import Poses
    from stages.semantic.extrinsic import resolve_extrinsic

    art = ROOT / "data" / "artifacts" / run
    cfg = load_run_config(RunPaths(ROOT, run))
    geo = GeorefReport.model_validate(json.loads(_table(art, "georef", "georef").read_text()))
    camera = pq.read_table(_table(art, "ingest", "camera"))
    T_cl, _ = resolve_extrinsic(pq.read_table(_table(art, "ingest", "transforms")),
                                pq.read_table(_table(art, "ingest", "sensor_frames")),
                                camera.column("camera_frame")[0].as_py(), cfg.semantic, None)
    lidar = TableRef(str(_table(art, "ingest", "lidar")), ss.LIDAR)
    m = cfg.semantic.map
    refined = Poses.from_table(pq.read_table(_table(art, "refine", "poses_refined")))
    truth = true_poses(art / "simulate" / "work" / "truth", geo)
    scans = lidar.read(columns=["scan_id", "stamp_ns", "x_m", "y_m", "z_m"])  # read once, placed twice
    scan_id, stamps = scans.column("scan_id").to_numpy(), scans.column("stamp_ns").to_numpy()
    raw = np.stack([scans.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    out = {}
    for name, poses in (("refined", refined), ("true", truth)):
        cloud = scans_to_enu(scan_id, stamps, raw, poses, T_cl, m.max_pose_gap_ns, m.max_range_m)
        key = cloud.scan_id.astype(np.int64) * (1 << 20) + cloud.point_index
        out[name] = (key, cloud.xyz, cloud.scan_id)
    (ka, xa, sa), (kb, xb, _) = out["refined"], out["true"]
    _, ia, ib = np.intersect1d(ka, kb, assume_unique=True, return_indices=True)
    # the sensor centre of each return's scan: the LiDAR origin through the refined pose, at the scan's stamp
    sid, first = np.unique(scan_id, return_index=True)
    stamp = stamps[first]
    at_pose, ok = refined.interpolate(stamp, m.max_pose_gap_ns)
    centre = np.full((len(sid), 3), np.nan)
    centre[ok] = at_pose.R_wc @ T_cl[:3, 3] + at_pose.centre  # the LiDAR's origin in ENU
    at = centre[np.searchsorted(sid, sa[ia])]
    rows = pq.read_table(_table(art, "yieldmap", "rows"))
    return xa[ia], xb[ib], at, rows


def windows(ref: np.ndarray, sensor: np.ndarray, rows: pa.Table, window_m: float, band_m: float,
            heights: tuple[float, float]):
    """(row id, window index, side A returns, side B returns) of every row stretch both sides saw; returns
    between ``heights`` [m] above the stretch's ground (its 2nd percentile of height) only."""
    for r in rows.to_pylist():
        if (r["count"] or 0) < 50:  # a near-empty pollinator row: no canopy worth aligning
            continue
        p0, p1 = np.array([r["x0_m"], r["y0_m"]]), np.array([r["x1_m"], r["y1_m"]])
        along = (p1 - p0) / np.linalg.norm(p1 - p0)
        left = np.array([-along[1], along[0]])
        lat_pt = (ref[:, :2] - p0) @ left
        lon_pt = (ref[:, :2] - p0) @ along
        lat_s = (sensor[:, :2] - p0) @ left
        near = np.abs(lat_pt) <= band_m
        for w in range(int(np.ceil(r["length_m"] / window_m))):
            inw = near & (lon_pt >= w * window_m) & (lon_pt < (w + 1) * window_m)
            if not inw.any():
                continue
            h = ref[:, 2] - np.percentile(ref[inw, 2], 2)
            inw &= (h >= heights[0]) & (h <= heights[1])
            a = inw & (lat_s < -1.0) & (lat_s > -2.6)
            b = inw & (lat_s > 1.0) & (lat_s < 2.6)
            if a.sum() >= 500 and b.sum() >= 500:
                yield r["row_id"], w, np.flatnonzero(a), np.flatnonzero(b)


def icp_shift(src: np.ndarray, dst: np.ndarray, voxel_m: float, max_corr_m: float) -> tuple[np.ndarray, float, float]:
    """The shift [m] that point-to-plane ICP gives ``src``'s centroid onto ``dst``, its fitness and inlier RMSE."""
    import open3d as o3d

    def pcd(x):
        p = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(x)).voxel_down_sample(voxel_m)
        p.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4 * voxel_m, max_nn=30))
        return p

    s, d = pcd(src), pcd(dst)
    res = o3d.pipelines.registration.registration_icp(
        s, d, max_corr_m, np.eye(4), o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=50))
    T = np.asarray(res.transformation)
    c = src.mean(0)
    return T[:3, :3] @ c + T[:3, 3] - c, float(res.fitness), float(res.inlier_rmse)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", default=["calib"], help="finished synthetic runs (default: calib)")
    ap.add_argument("--window-m", type=float, default=4.0)
    ap.add_argument("--band-m", type=float, default=0.6)
    ap.add_argument("--voxel-m", type=float, default=0.03)
    ap.add_argument("--max-corr-m", type=float, default=0.1)
    ap.add_argument("--heights-m", type=float, nargs=2, default=(-1.0, 10.0),
                    help="returns between these heights above the stretch's ground only (default: all)")
    ap.add_argument("-v", "--verbose", action="store_true", help="one line per window")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    log.setLevel(logging.INFO if args.verbose else logging.WARNING)
    for run in args.runs:
        if not (ROOT / "data" / "artifacts" / run / "yieldmap" / "manifest.json").is_file():
            raise SystemExit(f"bench.cross_side_lidar: run {run!r} has no finished yieldmap stage; "
                             f"run `orchard run {run}` first")
        ref, true, sensor, rows = clouds(run)
        mis, err = [], []
        for row, w, a, b in windows(ref, sensor, rows, args.window_m, args.band_m, args.heights_m):
            m = np.median(true[b] - ref[b], 0) - np.median(true[a] - ref[a], 0)
            d, fit, rmse = icp_shift(ref[b], ref[a], args.voxel_m, args.max_corr_m)
            mis.append(np.linalg.norm(m))
            err.append(np.linalg.norm(d - m))
            log.info("row %s window %d: misalignment %s m, ICP %s m (fitness %.2f, rmse %.3f m)", row, w,
                     np.round(m, 3), np.round(d, 3), fit, rmse)
        mis, err = np.array(mis), np.array(err)
        if not len(mis):
            print(f"{run}: no row stretch seen from both sides")
            continue
        q = lambda v: f"median {np.median(v) * 100:.1f} cm, p90 {np.percentile(v, 90) * 100:.1f} cm"
        print(f"{run}: {len(mis)} windows of {args.window_m:g} m; the refined poses misplace side B against side A "
              f"by {q(mis)}; after ICP the error is {q(err)}; ICP reduces it in {np.mean(err < mis) * 100:.0f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
