"""Throughput of the detect and track stages on the twin's JPEG frames, with 1 and 2 Dask workers.

The twin is the demo orchard rendered at 1280x720 and 30 frames/s (a 30 s drive by default), generated
once into the cache. Both stages read the frames artifact lazily and decode every JPEG themselves (detect for the colour
detector, track for the ``points`` tracker), exactly as in a pipeline run. For each worker count the
stages run with the engine's partition map (``pipeline.scheduler.DaskMap``) on the chosen local
scheduler; frames/s = frames / wall time of the stage call. Then, in one process with serial
partitions, CPU time per frame (``time.process_time``) of each stage and where it goes: JPEG decode
alone, the detector, and the tracker's own split (read / decode / tracking). The machine may be
shared: wall-clock numbers are noisy, CPU times less so.

    python bench/detect_track.py [--cache /tmp/bench-cache] [--preset demo] [--width 1280 --height 720]
                                 [--fps 30] [--duration 30] [--frames 0] [--workers 1 2]
                                 [--scheduler threads] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq  # noqa: E402

from bench.track import detections, ensure_twin, load_twin  # run as `python -m bench.detect_track` (make bench)

log = logging.getLogger("bench.detect_track")


def subset_frames(twin, n: int, folder: Path):
    """A TableRef of the first ``n`` frames (whole row groups kept as they are) for shorter runs."""
    from schemas import sensors as ss
    from schemas.table import TableRef

    if n <= 0 or n >= twin.n_frames:
        return twin.frames
    src = pq.ParquetFile(twin.frames.path)
    path = folder / f"frames_first{n}.parquet"
    if not path.is_file():
        w = pq.ParquetWriter(str(path), ss.FRAMES.arrow())
        done = 0
        for g in range(src.metadata.num_row_groups):
            t = src.read_row_group(g)
            t = t.slice(0, min(t.num_rows, n - done))
            w.write_table(ss.FRAMES.validate(t))
            done += t.num_rows
            if done >= n:
                break
        w.close()
    return TableRef(str(path), ss.FRAMES)


def timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", type=Path, default=Path("/tmp/bench-cache"))
    ap.add_argument("--preset", default="demo")
    ap.add_argument("--width", type=int, default=1280, help="twin camera width [px]")
    ap.add_argument("--height", type=int, default=720, help="twin camera height [px]")
    ap.add_argument("--fps", type=float, default=30.0, help="twin camera frame rate [1/s] (the paper's 30)")
    ap.add_argument("--duration", type=float, default=30.0, help="length of the twin's recording [s]")
    ap.add_argument("--frames", type=int, default=0, help="frames to process (0: all)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--scheduler", default="threads", help="threads, processes or local-cluster")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")

    from pipeline.scheduler import DaskMap, SchedulerSpec
    from stages.common.images import decode_frame
    from stages.detect import DetectConfig, detect
    from stages.parallel import serial_map
    from stages.track import TrackConfig, track

    twin = load_twin(ensure_twin(args.cache, args.preset, width_px=args.width, height_px=args.height, fps=args.fps,
                                 max_duration_s=args.duration))
    frames = subset_frames(twin, args.frames, twin.folder / "inputs")
    n = frames.num_rows
    w, h = twin.size
    dcfg, tcfg = DetectConfig(), TrackConfig()
    # detections for the tracker come from the same detector; computed once, outside the timings
    det_all, _ = detections(twin, "color")
    det = det_all.filter(np.isin(det_all.column("frame_id").to_numpy(), frames.read(columns=["frame_id"])
                                 .column("frame_id").to_numpy()))
    result: dict = {"frames": n, "width_px": w, "height_px": h, "scheduler": args.scheduler, "runs": []}
    print(f"detect + track on {n} frames of the twin's {args.preset} preset at {w}x{h} (JPEG), "
          f"scheduler {args.scheduler}; detect tasks of {dcfg.row_groups_per_task} row group(s), "
          f"track windows of {tcfg.windows.frames} frames + {tcfg.windows.overlap_frames} overlap")
    # CPU/wall: how many cores this process kept busy (threads scheduler only: worker processes' CPU is
    # not this process's); on a shared machine it shows how much of the 2 cores the run actually got
    print(f"{'workers':>8}{'detect f/s':>12}{'track f/s':>11}{'both f/s':>10}{'CPU/wall':>10}")
    for k in args.workers:
        pmap = DaskMap(SchedulerSpec(args.scheduler, k))
        try:
            _, t_det, c1 = timed(lambda: detect(frames, twin.camera, config=dcfg, pmap=pmap))
            _, t_trk, c2 = timed(lambda: track(frames, det, twin.frame_poses, twin.camera, config=tcfg, pmap=pmap))
        finally:
            pmap.close()
        row = {"workers": k, "detect_fps": n / t_det, "track_fps": n / t_trk, "both_fps": n / (t_det + t_trk),
               "cpu_per_wall": (c1 + c2) / (t_det + t_trk)}
        result["runs"].append(row)
        print(f"{k:8d}{row['detect_fps']:12.1f}{row['track_fps']:11.1f}{row['both_fps']:10.1f}"
              f"{row['cpu_per_wall']:10.2f}")

    # one process, serial partitions: CPU per frame and where it goes
    _, _, c_det = timed(lambda: detect(frames, twin.camera, config=dcfg, pmap=serial_map))
    res, _, c_trk = timed(lambda: track(frames, det, twin.frame_poses, twin.camera, config=tcfg, pmap=serial_map))
    part = frames.read(columns=["encoding", "width_px", "height_px", "image", "path"])
    cols = [part.column(c).to_pylist() for c in ("encoding", "width_px", "height_px", "image", "path")]
    _, _, c_dec = timed(lambda: [decode_frame(*r) for r in zip(*cols)])
    # what the tracker would pay if decode_frame could hand it a half-size grey image straight from the JPEG
    import cv2

    data = [np.frombuffer(b, np.uint8) for b in cols[3] if b is not None]
    _, _, c_red = timed(lambda: [cv2.imdecode(b, cv2.IMREAD_REDUCED_GRAYSCALE_2) for b in data])
    tim = res["track_report"]["timing_s"]
    cpu = {"detect_ms": 1e3 * c_det / n, "track_ms": 1e3 * c_trk / n, "jpeg_decode_ms": 1e3 * c_dec / n,
           "jpeg_decode_half_grey_ms": 1e3 * c_red / max(1, len(data)),
           "track_read_ms": 1e3 * tim["read"] / n, "track_decode_ms": 1e3 * tim["decode"] / n,
           "track_tracking_ms": 1e3 * tim["track"] / n}
    result["cpu_per_frame"] = cpu
    print("\nsingle process, serial partitions: CPU time per frame [ms]")
    print(f"  detect stage   {cpu['detect_ms']:7.2f}  (JPEG decode alone {cpu['jpeg_decode_ms']:.2f}, "
          f"the rest -- reading, colour detector -- {cpu['detect_ms'] - cpu['jpeg_decode_ms']:.2f})")
    print(f"  track stage    {cpu['track_ms']:7.2f}  (wall split: read {cpu['track_read_ms']:.2f}, "
          f"decode {cpu['track_decode_ms']:.2f}, tracking {cpu['track_tracking_ms']:.2f})")
    print(f"  (a JPEG decoded straight to half-size grey: {cpu['jpeg_decode_half_grey_ms']:.2f})")
    both = cpu["detect_ms"] + cpu["track_ms"]
    print(f"  both           {both:7.2f}  -> {1e3 / both:.1f} frames/s per core, "
          f"{2e3 / both:.1f} frames/s on 2 cores if it parallelised perfectly")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
