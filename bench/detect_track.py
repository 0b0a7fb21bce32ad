"""Throughput of the detect and track stages on the twin's JPEG frames, with 1 and 2 Dask workers.

The twin is the demo orchard rendered at 1280x720 and 30 frames/s (a 30 s drive by default), generated
once into the cache. Both stages read the frames artifact lazily and decode every JPEG themselves, each
as small as it can use it (the colour detector at 1/2 to 1/8 size where its working scale allows, the
``points`` tracker grey at the reduction that keeps its tracking width), exactly as in a pipeline run.
For each worker count the stages run with the engine's partition map (``pipeline.scheduler.DaskMap``)
on the chosen local scheduler; frames/s = frames / wall time of the stage call, and the outputs of
every worker count must be identical (the run fails otherwise). Then, in one process with serial
partitions, CPU time per frame (``time.process_time``) of each stage and where it goes: JPEG decode
alone (full colour, as both stages decoded before, and as each decodes now), the detector, and the
tracker's own split (read / decode / tracking). The machine may be shared: the load average is
printed; wall-clock numbers are noisy, CPU times less so. ``--backend onnx --model PATH`` measures a
YOLO-ONNX detector instead of the colour one (the tracker then follows its detections).

    python -m bench.detect_track [--cache /tmp/bench-cache] [--preset demo] [--width 1280 --height 720]
                                 [--fps 30] [--duration 30] [--frames 0] [--workers 1 2]
                                 [--scheduler threads] [--backend color|onnx] [--model PATH]
                                 [--runtime onnxruntime|opencv] [--input-size 640 --input-height 368]
                                 [--decode-upscale-max X]
                                 [--repeats 1] [--json out.json]

Against main's code (its stages on the path, this file as the script), in the same session:

    PYTHONPATH=<main checkout> python bench/detect_track.py ...
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq

from bench.track import ensure_twin, load_twin  # run as `python -m bench.detect_track` (make bench)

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


def machine() -> dict:
    """The CPU model and the 1/5/15-minute load averages (the machine may be shared)."""
    import os
    import platform

    model = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), model)
    except OSError:
        pass
    return {"cpu_model": model, "cpus": os.cpu_count(), "load_average": [round(x, 2) for x in os.getloadavg()]}


def detect_config(args):
    from stages.detect.config import DetectConfig, OnnxConfig

    if args.backend == "onnx" or args.model:
        if not args.model:
            raise SystemExit("--backend onnx needs --model PATH (an exported YOLO .onnx file)")
        return DetectConfig(backend="onnx", onnx=OnnxConfig(model_path=str(args.model), runtime=args.runtime,
                                                            input_size=args.input_size,
                                                            input_height=args.input_height,
                                                            decode_upscale_max=args.decode_upscale_max),
                            **({"conf_threshold": args.conf} if args.conf is not None else {}))
    return DetectConfig(backend="color", **({"conf_threshold": args.conf} if args.conf is not None else {}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", type=Path, default=Path("/tmp/bench-cache"))
    ap.add_argument("--preset", default="demo")
    ap.add_argument("--width", type=int, default=1280, help="twin camera width [px]")
    ap.add_argument("--height", type=int, default=720, help="twin camera height [px]")
    ap.add_argument("--fps", type=float, default=30.0, help="twin camera frame rate [1/s] (the paper's 30)")
    ap.add_argument("--duration", type=float, default=30.0, help="length of the twin's recording [s]")
    ap.add_argument("--frames", type=int, default=0, help="frames to process (0: all)")
    ap.add_argument("--workers", type=int, nargs="*", default=[1, 2], help="Dask worker counts (none: CPU split only)")
    ap.add_argument("--repeats", type=int, default=1, help="runs of the CPU split; each figure is the least of them")
    ap.add_argument("--scheduler", default="threads", help="threads, processes or local-cluster")
    ap.add_argument("--backend", choices=("color", "onnx"), default="color", help="detect backend")
    ap.add_argument("--model", type=Path, help="ONNX model file (sets --backend onnx)")
    ap.add_argument("--runtime", choices=("opencv", "onnxruntime"), default="onnxruntime",
                    help="ONNX inference engine (default: the product's, detect.onnx.runtime)")
    ap.add_argument("--input-size", type=int, default=640, help="ONNX input width (detect.onnx.input_size)")
    ap.add_argument("--input-height", type=int, default=None,
                    help="ONNX input height (detect.onnx.input_height; default: square)")
    ap.add_argument("--conf", type=float, default=None, help="detect.conf_threshold (default: the config's)")
    ap.add_argument("--decode-upscale-max", type=float, default=None,
                    help="detect.onnx.decode_upscale_max (default unset: frames decoded in full)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")

    from pipeline.scheduler import DaskMap, SchedulerSpec
    from stages.detect import detect
    from stages.parallel import serial_map
    from stages.track import TrackConfig, track

    twin = load_twin(ensure_twin(args.cache, args.preset, width_px=args.width, height_px=args.height, fps=args.fps,
                                 max_duration_s=args.duration))
    frames = subset_frames(twin, args.frames, twin.folder / "inputs")
    n = frames.num_rows
    w, h = twin.size
    dcfg, tcfg = detect_config(args), TrackConfig()
    result: dict = {"frames": n, "width_px": w, "height_px": h, "scheduler": args.scheduler,
                    "backend": dcfg.backend, **machine(), "runs": []}
    print(f"detect ({dcfg.backend}) + track on {n} frames of the twin's {args.preset} preset at {w}x{h} (JPEG), "
          f"scheduler {args.scheduler}; detect tasks of {dcfg.row_groups_per_task} row group(s), "
          f"track windows of {tcfg.windows.frames} frames + {tcfg.windows.overlap_frames} overlap")
    print(f"CPU {result['cpu_model']} ({result['cpus']} cores), load average {result['load_average']} "
          "(1/5/15 min; the machine may be shared)")
    # CPU/wall: how many cores this process kept busy (threads scheduler only: worker processes' CPU is
    # not this process's); on a shared machine it shows how much of the 2 cores the run actually got
    print(f"{'workers':>8}{'detect f/s':>12}{'track f/s':>11}{'both f/s':>10}{'CPU/wall':>10}")
    outputs = []
    for k in args.workers:
        pmap = DaskMap(SchedulerSpec(args.scheduler, k))
        try:
            d_out, t_det, c1 = timed(lambda pmap=pmap: detect(frames, twin.camera, config=dcfg, pmap=pmap))
            # the tracker follows this run's detections, as in a pipeline run
            t_out, t_trk, c2 = timed(lambda pmap=pmap, d=d_out["detections"]: track(
                frames, d, twin.frame_poses, twin.camera, config=tcfg, pmap=pmap))
        finally:
            pmap.close()
        outputs.append((k, d_out["detections"], t_out["tracks"]))
        row = {"workers": k, "detect_fps": n / t_det, "track_fps": n / t_trk, "both_fps": n / (t_det + t_trk),
               "cpu_per_wall": (c1 + c2) / (t_det + t_trk)}
        result["runs"].append(row)
        print(f"{k:8d}{row['detect_fps']:12.1f}{row['track_fps']:11.1f}{row['both_fps']:10.1f}"
              f"{row['cpu_per_wall']:10.2f}")
    for k, d_t, t_t in outputs[1:]:
        if not (d_t.equals(outputs[0][1]) and t_t.equals(outputs[0][2])):
            raise SystemExit(f"detections or tracks differ between {outputs[0][0]} and {k} workers")
    result["identical_across_workers"] = len(outputs) > 1

    # one process, serial partitions: CPU per frame and where it goes (the least of --repeats runs)
    det = outputs[0][1] if outputs else detect(frames, twin.camera, config=dcfg, pmap=serial_map)["detections"]
    splits = [cpu_split(frames, twin, det, dcfg, tcfg, n, detect, track, serial_map) for _ in range(args.repeats)]
    result["cpu_per_frame"] = cpu = {k: min(c[k] for c in splits) for k in splits[0]}
    print("\nsingle process, serial partitions: CPU time per frame [ms]")
    print(f"  detect stage   {cpu['detect_ms']:7.2f}  (its JPEG decode at 1/{cpu['detect_reduction']} "
          f"{cpu['detect_decode_ms']:.2f}; the rest -- reading, detector -- "
          f"{cpu['detect_ms'] - cpu['detect_decode_ms']:.2f})")
    print(f"  track stage    {cpu['track_ms']:7.2f}  (wall split: read {cpu['track_read_ms']:.2f}, decode "
          f"{cpu['track_decode_ms']:.2f} at 1/{cpu['track_reduction']}{' grey' if cpu['track_grey'] else ''} "
          f"[CPU alone {cpu['track_decode_cpu_ms']:.2f}], "
          f"tracking {cpu['track_tracking_ms']:.2f})")
    print(f"  (a full-size colour JPEG decode, what each stage paid before: {cpu['jpeg_decode_ms']:.2f})")
    both = cpu["detect_ms"] + cpu["track_ms"]
    print(f"  both           {both:7.2f}  -> {1e3 / both:.1f} frames/s per core, "
          f"{2e3 / both:.1f} frames/s on 2 cores if it parallelised perfectly")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


def cpu_split(frames, twin, det, dcfg, tcfg, n, detect, track, serial_map) -> dict:
    """CPU per frame [ms] of both stages in one process, and of their JPEG decodes alone."""
    from schemas.types import Intrinsics
    from stages.common.images import decode_frame
    from stages.detect.backends import make_detector
    from stages.detect.stage import with_expected_size
    from stages.track.registry import make_tracker

    _, _, c_det = timed(lambda: detect(frames, twin.camera, config=dcfg, pmap=serial_map))
    res, _, c_trk = timed(lambda: track(frames, det, twin.frame_poses, twin.camera, config=tcfg, pmap=serial_map))
    part = frames.read(columns=["encoding", "width_px", "height_px", "image", "path"])
    recs = list(zip(*(part.column(c).to_pylist() for c in ("encoding", "width_px", "height_px", "image", "path")),
                    strict=True))
    # main's code before issue 18 decoded every frame in full colour in both stages: run with it on the path
    # (PYTHONPATH=<main checkout> python <this file>), this bench measures the old path the same way
    r_det = make_detector(with_expected_size(dcfg, twin.camera)[0]).reduction_for(*twin.size)
    req = getattr(make_tracker(tcfg, Intrinsics.from_camera_table(twin.camera)), "image_request", None)
    r_trk, grey = (req.reduction, req.grey) if req is not None else (1, False)

    def decode_all(r: int, g: bool):
        return [decode_frame(*x, reduction=r, grey=g) if (r, g) != (1, False) else decode_frame(*x) for x in recs]

    _, _, c_dec = timed(lambda: decode_all(1, False))
    _, _, c_ddet = timed(lambda: decode_all(r_det, False))
    _, _, c_dtrk = timed(lambda: decode_all(r_trk, grey))
    tim = res["track_report"]["timing_s"]
    return {"detect_ms": 1e3 * c_det / n, "track_ms": 1e3 * c_trk / n, "jpeg_decode_ms": 1e3 * c_dec / n,
            "detect_reduction": r_det, "detect_decode_ms": 1e3 * c_ddet / n,
            "track_reduction": r_trk, "track_grey": grey, "track_decode_cpu_ms": 1e3 * c_dtrk / n,
            "track_read_ms": 1e3 * tim["read"] / n, "track_decode_ms": 1e3 * tim["decode"] / n,
            "track_tracking_ms": 1e3 * tim["track"] / n}


if __name__ == "__main__":
    sys.exit(main())
