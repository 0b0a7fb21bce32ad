"""Ingest throughput and peak memory vs bag size, against a raw rosbags read of the same bag.

Writes ROS 1 bags of incompressible 1280x720 JPEG frames (30 fps) with matching fused poses, at two
sizes, then runs (a) a bare ``AnyReader.messages()`` pass — the floor any reader pays — and (b) the
ingest stage through the engine's staging writer, each in a fresh process, reporting wall time, MB/s
and peak RSS. Bounded memory shows as a peak RSS that does not grow with the bag.

    python bench/ingest.py [--sizes-mb 500 2000] [--dir /tmp/orchard-bench-ingest]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

T0 = 1_741_000_000_000_000_000


def make_bag(path: Path, size_mb: int) -> int:
    import cv2
    import numpy as np
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, (720, 1280, 3), dtype=np.uint8)
    jpeg = np.frombuffer(cv2.imencode(".jpg", noise, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes(), np.uint8)
    n = max(1, int(size_mb * 1e6 // jpeg.size))
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    P, Q, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Pose"]
    with Writer(path) as w:
        ci = w.add_connection("/cam/compressed", "sensor_msgs/msg/CompressedImage", typestore=ts)
        cp = w.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        for i in range(n):
            t = T0 + i * 33_333_333
            h = T["std_msgs/msg/Header"](i, Time(t // 10**9, t % 10**9), "cam")
            img = T["sensor_msgs/msg/CompressedImage"](h, "jpeg", jpeg)
            w.write(ci, t, ts.serialize_ros1(img, "sensor_msgs/msg/CompressedImage"))
            pose = T["geometry_msgs/msg/PoseStamped"](h, Pose(P(0.04 * i, 0.0, 1.5), Q(0.0, 0.0, 0.0, 1.0)))
            w.write(cp, t, ts.serialize_ros1(pose, "geometry_msgs/msg/PoseStamped"))
    return n


def child(mode: str, bag: str, out: str) -> None:
    t0 = time.perf_counter()
    if mode == "raw":
        from rosbags.highlevel import AnyReader

        n = 0
        with AnyReader([Path(bag)]) as r:
            for _c, _t, raw in r.messages():
                n += len(raw)
    else:
        from pipeline.store import ArtifactStore
        from schemas import sensors
        from stages.ingest import ingest
        from stages.ingest.config import BagSource, IngestConfig, TopicMap

        cfg = IngestConfig(source=BagSource(paths=(bag,), topics=TopicMap(image="/cam/compressed", poses="/pose")))
        staging = ArtifactStore(Path(out)).staging("ingest")
        schemas = {"frames": sensors.FRAMES, "frame_index": sensors.FRAME_INDEX, "camera": sensors.CAMERA,
                   "gnss": sensors.GNSS, "poses_fused": sensors.POSES, "raw_vio": sensors.POSES,
                   "imu": sensors.IMU, "lidar": sensors.LIDAR}
        for name, chunk in ingest([Path(bag)], config=cfg):
            if name in schemas:
                staging.append_table(name, chunk, schemas[name])
        staging.close_tables(schemas)
        staging.abort()
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"wall_s": wall, "peak_rss_mb": rss}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes-mb", type=int, nargs="+", default=[500, 2000])
    ap.add_argument("--dir", type=Path, default=Path("/tmp/orchard-bench-ingest"))
    args = ap.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    print(f"{'bag MB':>7} {'frames':>7} | {'raw read s':>10} {'MB/s':>6} {'RSS MB':>7} | "
          f"{'ingest s':>8} {'MB/s':>6} {'RSS MB':>7}")
    for size in args.sizes_mb:
        bag = args.dir / f"bench_{size}.bag"
        n = make_bag(bag, size) if not bag.exists() else None
        mb = bag.stat().st_size / 1e6
        res = {}
        for mode in ("raw", "ingest"):
            out = subprocess.run([sys.executable, __file__, "--child", mode, str(bag), str(args.dir / "store")],
                                 check=True, capture_output=True, text=True).stdout
            res[mode] = json.loads(out.strip().splitlines()[-1])
        r, g = res["raw"], res["ingest"]
        print(f"{mb:7.0f} {n or '-':>7} | {r['wall_s']:10.2f} {mb / r['wall_s']:6.0f} {r['peak_rss_mb']:7.0f} | "
              f"{g['wall_s']:8.2f} {mb / g['wall_s']:6.0f} {g['peak_rss_mb']:7.0f}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(*sys.argv[2:5])
    else:
        main()
