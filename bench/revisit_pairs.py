"""Paper 002's comparison on twin frame pairs of known relative pose: masked SIFT + E + metric scale vs ICP vs FPFH.

Pairs come from a finished twin run (``data/artifacts/<run>``; evaluation code, so it reads the twin's truth),
among the frames taken within ``--max-offset-ms`` of a LiDAR scan's stamp (else two frames 1-2 apart share
one scan and the LiDAR methods would only measure the odometry bridge): pairs ``g`` frames apart in one corridor (the true camera heading stays within 10 deg of frame a's over the
gap) for each gap of ``--gaps``, and headland/other-pass re-views (frames at least 100 apart that label
common apples). A pair's overlap is the share of the apples labelled (visible) in frame a that are also
labelled in frame b; bins: high >= 0.5, medium 0.2-0.5, low < 0.2. Truth pose: ``T_b_a`` from the true
camera poses.

Methods (``stages.revisit``), on the run's own data only: SIFT inside the detection boxes of detect/ (grown by
``mask_margin_px``) + essential matrix (RANSAC, Eq. 22) + recoverPose + metric scale from the LiDAR scan
nearest frame a (``--scale-points lidar``) or the refined landmarks seen in a (``landmarks``); Open3D
point-to-plane ICP from the identity; FPFH + RANSAC refined by ICP, on the scans nearest each frame's stamp,
bridged to the frames' stamps by the fused odometry (ingest/poses_fused, a few tens of ms).

Success: the method reports ok, rotation error < 2 deg and translation error < max(10 % of the true baseline,
5 cm). Medians are over the pairs the method answered (reported ok). ms per pair: wall time of the method
call, one thread (OMP_NUM_THREADS=1, cv2.setNumThreads(1)), on a machine that may be shared.

    nice -n 10 python -m bench.revisit_pairs --run calib
    nice -n 10 python -m bench.revisit_pairs --run demo --json /tmp/revisit_demo.json
    nice -n 10 python -m bench.revisit_pairs --run calib --gaps 2 3 4 5 --per-gap 8 --max-offset-ms 100 --reviews 0
        (short baselines, where SIFT still matches: any frame, the scans bridged by <= 50 ms of fused odometry)
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before open3d loads: one thread per method, like-for-like timing

import argparse
import json
import logging
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from schemas.ground_truth import read_truth
from schemas.types import Intrinsics
from stages.common.images import decode_frame
from stages.common.poses import Poses
from stages.revisit.camera_pose import relative_pose_sift
from stages.revisit.config import RevisitConfig
from stages.revisit.lidar_pose import relative_pose_fpfh, relative_pose_icp
from stages.revisit.masks import box_mask
from stages.semantic.config import SemanticConfig
from stages.semantic.extrinsic import resolve_extrinsic

log = logging.getLogger("bench.revisit_pairs")
METHODS = ("sift", "icp", "fpfh")
NAMES = {"sift": "SIFT+E+masked scale", "icp": "ICP (point-to-plane)", "fpfh": "FPFH+RANSAC (+ICP)"}
BINS = (("high", 0.5, 1.01), ("medium", 0.2, 0.5), ("low", -0.01, 0.2))
ROT_OK_DEG, TRANS_REL, TRANS_ABS_M = 2.0, 0.10, 0.05


@dataclass(frozen=True)
class Pair:
    a: int
    b: int
    kind: str
    overlap: float


def _T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def _labelled_sets(truth: Path) -> dict[int, set[int]]:
    boxes = read_truth(truth, "boxes").select(["frame_id", "apple_id", "labelled"])
    boxes = boxes.filter(boxes.column("labelled"))
    sets: dict[int, set[int]] = {}
    for f, a in zip(boxes.column("frame_id").to_numpy(), boxes.column("apple_id").to_numpy()):
        sets.setdefault(int(f), set()).add(int(a))
    return sets


def _overlap(sets: dict[int, set[int]], a: int, b: int) -> float:
    sa = sets.get(a, set())
    return len(sa & sets.get(b, set())) / len(sa) if sa else 0.0


def select_pairs(T_wc: np.ndarray, sets: dict[int, set[int]], eligible: np.ndarray, gaps: list[int], per_gap: int,
                 reviews: int, seed: int) -> list[Pair]:
    """Corridor pairs per gap and re-view pairs, drawn reproducibly among the ``eligible`` frames (those taken
    at a LiDAR scan's stamp); frame a always labels some apple."""
    rng = np.random.default_rng(seed)
    n = len(T_wc)
    pairs: list[Pair] = []
    labelled = np.array([len(sets.get(i, ())) > 0 for i in range(n)]) & eligible
    for g in gaps:
        cand = []
        for a in rng.permutation(np.flatnonzero(labelled[: max(n - g, 0)] & eligible[g:])):
            Ra = T_wc[a, :3, :3]
            if max(_angle_deg(Ra.T @ T_wc[k, :3, :3]) for k in range(a, a + g + 1)) < 10.0:
                cand.append(int(a))
            if len(cand) == per_gap:
                break
        pairs += [Pair(a, a + g, f"corridor gap {g}", _overlap(sets, a, a + g)) for a in cand]
    found = []
    for a in rng.permutation(np.flatnonzero(labelled))[:200]:
        if len(found) >= reviews:
            break
        far = [b for b in np.flatnonzero(eligible) if abs(b - a) >= 100]
        ov = np.array([_overlap(sets, int(a), b) for b in far])
        if len(ov) and ov.max() > 0:
            found.append(Pair(int(a), int(far[int(ov.argmax())]), "re-view", float(ov.max())))
    return pairs + found


def _bin(overlap: float) -> str:
    return next(name for name, lo, hi in BINS if lo <= overlap < hi)


class RunData:
    """The run's own inputs the methods use (never truth): images, detections, scans, poses, K, extrinsic."""

    def __init__(self, art: Path, scale_points: str):
        ing = art / "ingest"
        self.K = Intrinsics.from_camera_table(pq.read_table(ing / "camera.parquet"))
        self.frames = pq.read_table(ing / "frames.parquet")
        self.frame_stamp = self.frames.column("stamp_ns").to_numpy()
        det = pq.read_table(art / "detect/detections.parquet").to_pandas()
        self.boxes = {int(f): g[["x1_px", "y1_px", "x2_px", "y2_px"]].to_numpy() for f, g in det.groupby("frame_id")}
        ids = pq.read_table(ing / "lidar.parquet", columns=["scan_id", "stamp_ns"])
        sid, first = np.unique(ids.column("scan_id").to_numpy(), return_index=True)
        self.scan_id, self.scan_stamp = sid, ids.column("stamp_ns").to_numpy()[first]
        self.lidar_path = ing / "lidar.parquet"
        camera_frame = pq.read_table(ing / "camera.parquet").column("camera_frame")[0].as_py()
        self.T_cl, _ = resolve_extrinsic(pq.read_table(ing / "transforms.parquet"),
                                         pq.read_table(ing / "sensor_frames.parquet"), camera_frame,
                                         SemanticConfig(), None)
        self.fused = Poses.from_table(pq.read_table(ing / "poses_fused.parquet"))
        self.scale_points = scale_points
        if scale_points == "landmarks":
            lm = pq.read_table(art / "refine/landmarks_refined.parquet").to_pandas().set_index("track_id")
            obs = pq.read_table(art / "refine/observations_refined.parquet").to_pandas()
            self.lm, self.obs = lm, obs[obs.inlier]
            self.refined = Poses.from_table(pq.read_table(art / "refine/poses_refined.parquet"))

    def image(self, f: int) -> np.ndarray:
        r = self.frames.slice(f, 1).to_pylist()[0]
        return decode_frame(r["encoding"], r["width_px"], r["height_px"], r["image"], r["path"])

    def mask(self, f: int, margin_px: float) -> np.ndarray:
        return box_mask(self.boxes.get(f, np.zeros((0, 4))), self.K.height, self.K.width, margin_px)

    def scan_offset_ms(self) -> np.ndarray:
        """``(F,)`` time from each frame to its nearest scan [ms]."""
        i = np.clip(np.searchsorted(self.scan_stamp, self.frame_stamp), 1, len(self.scan_stamp) - 1)
        return np.minimum(np.abs(self.scan_stamp[i] - self.frame_stamp),
                          np.abs(self.scan_stamp[i - 1] - self.frame_stamp)) / 1e6

    def nearest_scan(self, f: int) -> int:
        return int(self.scan_id[np.argmin(np.abs(self.scan_stamp - self.frame_stamp[f]))])

    def scan(self, s: int) -> np.ndarray:
        t = pq.read_table(self.lidar_path, columns=["x_m", "y_m", "z_m"], filters=[("scan_id", "=", s)])
        return np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)

    def scan_to_frame(self, f: int, s: int) -> np.ndarray:
        """Camera at scan s's stamp -> camera at frame f's stamp, from the fused odometry."""
        stamp = self.scan_stamp[np.searchsorted(self.scan_id, s)]
        p, ok = self.fused.interpolate(np.array([self.frame_stamp[f], stamp]), max_gap_ns=500_000_000)
        if not ok.all():
            return np.eye(4)
        return np.linalg.inv(_T(p.R_wc[0], p.centre[0])) @ _T(p.R_wc[1], p.centre[1])

    def points_a(self, f: int, scan_xyz: np.ndarray, S: np.ndarray) -> np.ndarray:
        if self.scale_points == "lidar":
            X = scan_xyz @ self.T_cl[:3, :3].T + self.T_cl[:3, 3]
            return X @ S[:3, :3].T + S[:3, 3]
        tid = self.obs.track_id[self.obs.frame_id == f].to_numpy()
        tid = tid[np.isin(tid, self.lm.index)]
        rows, found = self.refined.rows(np.array([f]))
        if not found[0] or not len(tid):
            return np.zeros((0, 3))
        return self.refined.to_camera(self.lm.loc[tid, ["x_m", "y_m", "z_m"]].to_numpy(), int(rows[0]))


def evaluate(art: Path, config: RevisitConfig, gaps: list[int], per_gap: int, reviews: int, seed: int,
             scale_points: str, max_offset_ms: float, methods: tuple[str, ...] = METHODS) -> dict:
    truth = art / "simulate/work/truth"
    cams = Poses.from_table(read_truth(truth, "camera_poses"))
    T_wc = np.stack([_T(R, c) for R, c in zip(cams.R_wc, cams.centre)])
    data = RunData(art, scale_points)
    eligible = data.scan_offset_ms() <= max_offset_ms
    pairs = select_pairs(T_wc, _labelled_sets(truth), eligible, gaps, per_gap, reviews, seed)
    import cv2

    cv2.setNumThreads(1)
    rows = []
    for p in pairs:
        T_true = np.linalg.inv(T_wc[p.b]) @ T_wc[p.a]
        sa, sb = data.nearest_scan(p.a), data.nearest_scan(p.b)
        xa, xb = data.scan(sa), data.scan(sb)
        Sa, Sb = data.scan_to_frame(p.a, sa), data.scan_to_frame(p.b, sb)
        img_a, img_b = data.image(p.a), data.image(p.b)
        mask_a, mask_b = data.mask(p.a, config.mask_margin_px), data.mask(p.b, config.mask_margin_px)
        pts_a = data.points_a(p.a, xa, Sa)
        row = {"a": p.a, "b": p.b, "kind": p.kind, "overlap": p.overlap, "bin": _bin(p.overlap),
               "baseline_m": float(np.linalg.norm(T_true[:3, 3]))}
        for m in methods:
            t0 = time.perf_counter()
            if m == "sift":
                res = (relative_pose_sift(img_a, img_b, mask_a, mask_b, data.K, pts_a, config)
                       if mask_a.any() and mask_b.any() else None)
            elif m == "icp":
                res = relative_pose_icp(xa, xb, data.T_cl, config, Sa, Sb)
            else:
                res = relative_pose_fpfh(xa, xb, data.T_cl, config, Sa, Sb)
            ms = 1e3 * (time.perf_counter() - t0)
            if res is None:
                row[m] = {"ok": False, "reason": "empty detection mask", "ms": ms}
                continue
            rot = _angle_deg(res.R.T @ T_true[:3, :3])
            terr = float(np.linalg.norm(res.t - T_true[:3, 3]))
            good = bool(res.ok and rot < ROT_OK_DEG and terr < max(TRANS_REL * row["baseline_m"], TRANS_ABS_M))
            row[m] = {"ok": res.ok, "reason": res.reason, "rot_deg": rot, "trans_m": terr, "success": good,
                      "inliers": res.inliers, "ms": ms}
        rows.append(row)
        log.info("%s %d-%d overlap %.2f: %s", p.kind, p.a, p.b, p.overlap,
                 {m: (row[m].get("success"), round(row[m].get("rot_deg", np.nan), 2)) for m in methods})
    return {"run": art.name, "config": config.model_dump(), "scale_points": scale_points, "methods": list(methods),
            "pairs": rows, "summary": summarise(rows, methods)}


def summarise(rows: list[dict], methods: tuple[str, ...]) -> dict:
    out: dict = {}
    for name in [b[0] for b in BINS] + ["all"]:
        sel = [r for r in rows if name == "all" or r["bin"] == name]
        out[name] = {"pairs": len(sel), "median_baseline_m": float(np.median([r["baseline_m"] for r in sel]))
                     if sel else float("nan")}
        for m in methods:
            ans = [r[m] for r in sel if r[m]["ok"]]
            out[name][m] = {
                "success": float(np.mean([r[m].get("success", False) for r in sel])) if sel else float("nan"),
                "answered": len(ans),
                "median_rot_deg": float(np.median([a["rot_deg"] for a in ans])) if ans else float("nan"),
                "median_trans_m": float(np.median([a["trans_m"] for a in ans])) if ans else float("nan"),
                "ms": float(np.mean([r[m]["ms"] for r in sel])) if sel else float("nan")}
    return out


def markdown(res: dict) -> str:
    lines = [(f"run {res['run']}; success = ok and rot err < {ROT_OK_DEG:g} deg and trans err < max("
              f"{TRANS_REL:.0%} of baseline, {TRANS_ABS_M * 100:g} cm); medians over answered pairs; scale points: "
              f"{res['scale_points']}"), "",
             ("| overlap | pairs | median baseline [m] | method | success | answered | median rot err [deg] | "
              "median trans err [m] | ms/pair |"), "| --- " * 9 + "|"]
    for name, s in res["summary"].items():
        for m in res["methods"]:
            r = s[m]
            lines.append(f"| {name} | {s['pairs']} | {s['median_baseline_m']:.2f} | {NAMES[m]} | {r['success']:.2f} | "
                         f"{r['answered']} | {r['median_rot_deg']:.2f} | {r['median_trans_m']:.3f} | {r['ms']:.0f} |")
    reasons: dict[str, int] = {}
    for r in res["pairs"]:
        if "sift" in r and not r["sift"]["ok"]:
            key = re.sub(r"(?<!\w)[0-9.]+(?!\w) ?", "", r["sift"]["reason"].split(" (")[0]).strip()
            reasons[key] = reasons.get(key, 0) + 1
    lines += ["", "SIFT failures by reason: " + (", ".join(f"{k}: {v}" for k, v in sorted(reasons.items())) or "none")]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", default="calib", help="finished twin run under data/artifacts (tune on calib only)")
    ap.add_argument("--artifacts", type=Path, default=Path("data/artifacts"))
    ap.add_argument("--gaps", type=int, nargs="+", default=[6, 12, 18, 24, 36, 48, 60],
                    help="corridor pair gaps [frames] (the twin's 12 Hz frames meet its 10 Hz scans every 6th frame)")
    ap.add_argument("--max-offset-ms", type=float, default=5.0,
                    help="use only frames this close to a scan's stamp, so the LiDAR methods need no bridging [ms]")
    ap.add_argument("--per-gap", type=int, default=6, help="corridor pairs per gap")
    ap.add_argument("--reviews", type=int, default=8, help="re-view pairs (frames >= 100 apart)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scale-points", choices=("lidar", "landmarks"), default="lidar")
    ap.add_argument("--config", default="{}", help="RevisitConfig overrides as JSON, e.g. '{\"mask_margin_px\": 20}'")
    ap.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    ap.add_argument("--json", type=Path, help="write the per-pair results here")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    config = RevisitConfig.model_validate(json.loads(args.config))
    res = evaluate(args.artifacts / args.run, config, args.gaps, args.per_gap, args.reviews, args.seed,
                   args.scale_points, args.max_offset_ms, tuple(args.methods))
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    print(markdown(res))


if __name__ == "__main__":
    main()
