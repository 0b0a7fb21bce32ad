"""Accumulates ingested records by role and emits validated tables, streaming the large ones.

Both the bag reader and the folder reader feed a :class:`Collector`; it owns the
checks every source needs (stamp order, duplicates, NaN poses) so the two
sources behave the same and report the same way.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa

from schemas import sensors
from schemas.errors import InputDataError
from stages.ingest.config import IngestConfig
from stages.ingest.floors import check_frames, check_pairing, check_poses
from stages.ingest.frame_checks import size_problem
from stages.ingest.stamps import conflict_message, repeated_stamps, sorted_rows

log = logging.getLogger(__name__)

FIRST_FLAGGED = 10
"""flagged messages listed per topic in the report (the counts are always complete)"""


@dataclass
class TopicStats:
    """Counts and stamps of one role's messages, for the ingest report."""

    topic: str
    msgtype: str
    count: int = 0
    stamps: list[int] = field(default_factory=list)
    dropped: dict[str, int] = field(default_factory=dict)
    flagged: dict[str, int] = field(default_factory=dict)
    first_flagged: list[dict] = field(default_factory=list)
    reordered: int = 0

    def drop(self, reason: str, n: int = 1) -> None:
        """Count ``n`` messages left out of the output table."""
        if n:
            self.dropped[reason] = self.dropped.get(reason, 0) + n

    def flag(self, index: int, stamp_ns: int, reason: str, detail: str) -> None:
        """Count a kept message (row ``index`` of the output) that is unusable or suspect."""
        self.flagged[reason] = self.flagged.get(reason, 0) + 1
        self.first_flagged.append({"index": index, "stamp_ns": stamp_ns, "reason": reason, "detail": detail})
        if len(self.first_flagged) > FIRST_FLAGGED:  # keep the lowest indices (frames are flagged out of order)
            self.first_flagged = sorted(self.first_flagged, key=lambda f: f["index"])[:FIRST_FLAGGED]

    def summary(self, max_gap_s: float) -> dict:
        s = np.asarray(self.stamps, dtype=np.int64)
        out: dict = {"topic": self.topic, "msgtype": self.msgtype, "messages": self.count, "kept": int(s.size),
                     "dropped": dict(self.dropped), "flagged": dict(self.flagged),
                     "first_flagged": sorted(self.first_flagged, key=lambda f: f["index"]),
                     "reordered": self.reordered}
        if s.size:
            s = np.sort(s)
            span = (s[-1] - s[0]) / 1e9
            gaps = np.diff(s) / 1e9
            out.update(first_stamp_ns=int(s[0]), last_stamp_ns=int(s[-1]), span_s=float(span),
                       rate_hz=float((s.size - 1) / span) if span > 0 else None,
                       max_gap_s=float(gaps.max()) if gaps.size else 0.0,
                       gaps=[{"after_stamp_ns": int(s[i]), "gap_s": float(gaps[i])}
                             for i in np.flatnonzero(gaps > max_gap_s)[:50]],
                       n_gaps=int((gaps > max_gap_s).sum()))
        return out


class Collector:
    """Receives records in reading order; yields ``(output_name, table)`` chunks.

    Frames and LiDAR scans are flushed in row groups as they arrive (bounded
    memory); the small streams are kept and emitted, sorted and checked, by
    :meth:`finish`.
    """

    def __init__(self, config: IngestConfig):
        self.config = config
        self.stats: dict[str, TopicStats] = {}
        self._frames: list[dict] = []
        self._frame_stamps: list[int] = []
        self._last_frame_stamp: int | None = None
        self._sized: list[tuple[int, int, int, int]] = []
        """(frame_id, stamp_ns, width, height) of the frames without a problem so far (checked against the
        CameraInfo size at the end: CameraInfo may arrive after the first images)"""
        self._scans: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._n_scans = 0
        self._last_scan_stamp: int | None = None
        self._rows: dict[str, list[tuple]] = {"gnss": [], "poses_fused": [], "raw_vio": [], "imu": []}
        self.camera: dict | None = None
        self._transforms: dict[tuple[str, str], tuple] = {}
        self._sensor_frames: dict[str, str] = {}

    def role(self, role: str, topic: str, msgtype: str) -> TopicStats:
        st = self.stats.get(role)
        if st is None:
            st = self.stats[role] = TopicStats(topic, msgtype)
        return st

    # -- streamed roles -------------------------------------------------
    def _in_order(self, role: str, stamp_ns: int, last: int | None) -> bool:
        """Count a streamed message; False (and counted as dropped) when its stamp does not increase."""
        st = self.stats[role]
        st.count += 1
        if last is not None and stamp_ns <= last:
            st.drop("duplicate_stamp" if stamp_ns == last else "out_of_order_stamp")
            st.reordered += stamp_ns < last
            return False
        st.stamps.append(stamp_ns)
        return True

    def drop_frame(self, reason: str) -> None:
        """Count an image message that cannot become a frame at all (e.g. raw data shorter than its size)."""
        self.stats["image"].count += 1
        self.stats["image"].drop(reason)

    def add_frame(self, stamp_ns: int, encoding: str, width: int, height: int, image: bytes | None,
                  path: str | None = None, problem: tuple[str, str] | None = None) -> Iterator[tuple[str, pa.Table]]:
        """Add a frame; ``problem`` (reason, detail) flags it in the report (it stays in the table)."""
        if not self._in_order("image", stamp_ns, self._last_frame_stamp):
            return
        self._last_frame_stamp = stamp_ns
        if problem is not None:
            self.stats["image"].flag(len(self._frame_stamps), stamp_ns, *problem)
        else:
            self._sized.append((len(self._frame_stamps), stamp_ns, width, height))
        self._frames.append({"frame_id": len(self._frame_stamps), "stamp_ns": stamp_ns, "encoding": encoding,
                             "width_px": width, "height_px": height, "image": image, "path": path})
        self._frame_stamps.append(stamp_ns)
        if len(self._frames) >= self.config.frames_per_row_group:
            yield from self._flush_frames()

    def _flush_frames(self) -> Iterator[tuple[str, pa.Table]]:
        if self._frames:
            cols = {k: [r[k] for r in self._frames] for k in sensors.FRAMES.names}
            self._frames = []
            yield "frames", sensors.FRAMES.table(cols, where="ingest frames")

    def add_scan(self, stamp_ns: int, xyz: np.ndarray, intensity: np.ndarray) -> Iterator[tuple[str, pa.Table]]:
        if not self._in_order("lidar", stamp_ns, self._last_scan_stamp):
            return
        self._last_scan_stamp = stamp_ns
        self._scans.append((stamp_ns, xyz, intensity))
        if len(self._scans) >= self.config.scans_per_row_group:
            yield from self._flush_scans()

    def _flush_scans(self) -> Iterator[tuple[str, pa.Table]]:
        if not self._scans:
            return
        ids = np.concatenate([np.full(len(x), self._n_scans + i, np.int32) for i, (_, x, _) in enumerate(self._scans)])
        stamps = np.concatenate([np.full(len(x), s, np.int64) for s, x, _ in self._scans])
        xyz = np.concatenate([x for _, x, _ in self._scans]).reshape(-1, 3)
        inten = np.concatenate([i for _, _, i in self._scans])
        self._n_scans += len(self._scans)
        self._scans = []
        yield "lidar", sensors.LIDAR.table(
            {"scan_id": ids, "stamp_ns": stamps, "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2],
             "intensity": inten}, where="ingest lidar")

    # -- small roles -----------------------------------------------------
    def add_row(self, output: str, role: str, stamp_ns: int, row: tuple) -> None:
        st = self.stats[role]
        st.count += 1
        rows = self._rows[output]
        if rows and stamp_ns < rows[-1][0]:
            st.reordered += 1
        rows.append((stamp_ns, *row))

    def add_transform(self, stamp_ns: int, parent: str, child: str, xyzq: tuple) -> None:
        """A static transform ``T_parent_child``; a later message for the same pair replaces it."""
        self.stats["tf_static"].count += 1
        self.stats["tf_static"].stamps.append(stamp_ns)
        self._transforms[(parent, child)] = (stamp_ns, parent, child, *xyzq)

    def sensor_frame(self, role: str, frame_id: str) -> None:
        """The TF frame of a sensor role: its first message's header.frame_id."""
        self._sensor_frames.setdefault(role, frame_id)

    def set_camera(self, info: dict) -> None:
        st = self.stats["camera_info"]
        st.count += 1
        if self.camera is None:
            self.camera = info
            st.stamps.append(0)
        elif (info["fx_px"], info["fy_px"], info["width_px"]) != (
                self.camera["fx_px"], self.camera["fy_px"], self.camera["width_px"]):
            st.drop("intrinsics_changed_ignored")

    # -- end ---------------------------------------------------------------
    def finish(self, sources: list[str]) -> Iterator[tuple[str, object]]:
        yield from self._flush_frames()
        yield from self._flush_scans()
        camera = self.camera
        cam_cols = {k: [camera[k]] for k in sensors.CAMERA.names} if camera else {k: [] for k in sensors.CAMERA.names}
        yield "camera", sensors.CAMERA.table(cam_cols, where="ingest camera")
        yield "gnss", self._small("gnss", "gnss", sensors.GNSS)
        poses = self._small("poses_fused", "poses", sensors.POSES, pose=True)
        yield "poses_fused", poses
        yield "raw_vio", self._small("raw_vio", "raw_vio", sensors.POSES, pose=True)
        yield "imu", self._small("imu", "imu", sensors.IMU)
        frame_stamps = np.asarray(self._frame_stamps, np.int64)
        pose_stamps = poses.column("stamp_ns").to_numpy()
        index, assoc = associate(frame_stamps, pose_stamps, self.config.pose_tolerance_ns)
        usable = self._check_floors(assoc, frame_stamps, pose_stamps)
        yield "frame_index", index
        rows = sorted(self._transforms.values(), key=lambda r: (r[1], r[2]))
        yield "transforms", (sensors.TRANSFORMS.table(dict(zip(sensors.TRANSFORMS.names, map(list, zip(*rows)))),
                                                      where="ingest transforms") if rows else sensors.TRANSFORMS.empty())
        roles = sorted(self._sensor_frames)
        yield "sensor_frames", sensors.SENSOR_FRAMES.table(
            {"role": roles, "frame_id": [self._sensor_frames[r] for r in roles]}, where="ingest sensor_frames")
        yield "ingest_report", {
            "sources": sources,
            "topics": {role: st.summary(self.config.max_gap_report_s) for role, st in sorted(self.stats.items())},
            "frames": {"total": len(self._frame_stamps), "usable": usable, **assoc},
            "lidar_scans": self._n_scans,
            "camera": camera is not None,
        }

    def _check_floors(self, assoc: dict, frame_stamps: np.ndarray, pose_stamps: np.ndarray) -> int:
        """Flag frames whose size differs from CameraInfo's, then apply the usable-share floors (raising
        InputDataError); returns the number of usable frames."""
        usable = len(self._sized)
        image, poses = self.stats.get("image"), self.stats.get("poses")
        if image is not None:
            for fid, stamp, w, h in self._sized:
                problem = size_problem(w, h, self.camera)
                if problem is not None:
                    image.flag(fid, stamp, *problem)
                    usable -= 1
            check_frames(image, usable, self.config)
        if poses is not None:
            check_poses(poses, self.config)
        if image is not None and poses is not None:
            check_pairing(image.topic, assoc, (int(frame_stamps[0]), int(frame_stamps[-1])),
                          (int(pose_stamps[0]), int(pose_stamps[-1])), self.config)
        return usable

    def _small(self, output: str, role: str, schema, pose: bool = False) -> pa.Table:
        """The rows of a small table in stamp order, checked; independent of the order the rows came in.

        Poses: non-finite ones (or a zero quaternion) are dropped, then identical rows with one stamp are
        dropped but one; rows with one stamp and different values are an error naming both. Other tables:
        of the rows with one stamp, the first in order of their values is kept (counted as
        ``duplicate_stamp`` when identical, ``conflicting_duplicate_stamp`` otherwise).
        """
        rows = self._rows[output]
        st = self.stats.get(role) or TopicStats(output, "")
        if not rows:
            return schema.empty()
        if st.reordered:
            log.warning("ingest: %d of %d %s rows came right after a later-stamped one (%s); sorted into stamp "
                        "order", st.reordered, len(rows), output, st.topic)
        rows = sorted_rows(rows)
        cols = dict(zip(schema.names, list(zip(*rows))))
        stamps = np.asarray(cols["stamp_ns"], np.int64)
        keep = np.ones(len(stamps), bool)
        if pose:
            num = np.stack([np.asarray(cols[k], np.float64) for k in ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")], 1)
            bad = ~np.isfinite(num).all(axis=1) | (np.linalg.norm(num[:, 3:], axis=1) < 1e-9)
            st.drop("nan_or_invalid_pose", int(bad.sum()))
            keep &= ~bad
            same, differ = repeated_stamps(stamps, num, keep)
            if differ.any():
                raise InputDataError(conflict_message(st.topic, stamps, num, keep, differ))
        else:
            same, differ = repeated_stamps(stamps, None, keep, rows=[r[1:] for r in rows])
            st.drop("conflicting_duplicate_stamp", int(differ.sum()))
        st.drop("duplicate_stamp", int(same.sum()))
        keep &= ~(same | differ)
        st.stamps = stamps[keep].tolist()
        idx = np.flatnonzero(keep)
        out = {k: [v[i] for i in idx] for k, v in cols.items()}
        return schema.table(out, where=f"ingest {output}")


def associate(frame_stamps: np.ndarray, pose_stamps: np.ndarray, tol_ns: int) -> tuple[pa.Table, dict]:
    """Nearest pose for every frame stamp within ``tol_ns``; returns the frame_index table and counts.

    ``pose_stamps`` must be sorted ascending (poses_fused is).
    """
    n = len(frame_stamps)
    pose_index = np.full(n, -1, np.int64)
    dt = np.zeros(n, np.int64)
    if n and len(pose_stamps):
        j = np.searchsorted(pose_stamps, frame_stamps)
        lo = np.clip(j - 1, 0, len(pose_stamps) - 1)
        hi = np.clip(j, 0, len(pose_stamps) - 1)
        dlo = np.abs(pose_stamps[lo] - frame_stamps)
        dhi = np.abs(pose_stamps[hi] - frame_stamps)
        best = np.where(dhi < dlo, hi, lo)
        dt = pose_stamps[best] - frame_stamps
        ok = np.abs(dt) <= tol_ns
        pose_index = np.where(ok, best, -1)
    has = pose_index >= 0
    table = sensors.FRAME_INDEX.table({
        "frame_id": np.arange(n, dtype=np.int64), "stamp_ns": frame_stamps,
        "pose_index": pa.array(pose_index, mask=~has), "pose_dt_ns": pa.array(dt, mask=~has), "has_pose": has,
    }, where="ingest frame_index")
    missing = np.flatnonzero(~has)
    return table, {"with_pose": int(has.sum()), "without_pose": int(missing.size),
                   "without_pose_first_ids": missing[:20].tolist(),
                   "max_abs_pose_dt_ms": float(np.abs(dt[has]).max() / 1e6) if has.any() else None}
