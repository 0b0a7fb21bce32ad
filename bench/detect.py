"""Detection-only speed: frames/s of a detect backend at 1280x720, JPEG decode included, one process.

Frames come from (first that applies) a FRAMES artifact given with ``--frames`` (e.g. the twin's
``data/artifacts/<RUN>/ingest/frames.parquet``), a folder of JPEGs (``--images``), or 1280x720
mosaics of the AppleBBCH81 training tiles (``../shared/data/apple_images_applebbch81_train``, real
orchard content), encoded as JPEG quality 90.
Each frame is decoded with the stage's decoder and detected; the script prints per-frame decode and
detect times (median of ``--repeats`` passes) and the resulting frames/s, plus the decode time of
OpenCV's reduced (1/2) JPEG decode for comparison, and the CPU time (``time.process_time``) of
decode + detect. Wall-clock timings on a shared machine are noisy; CPU times less so.

    python bench/detect.py [--frames PATH | --images DIR] [--n 120] [--repeats 3] [--diameter-px 35]
                           [--backend color|onnx --model PATH [--input-size W --input-height H]] [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TILES = ROOT.parent / "shared" / "data" / "apple_images_applebbch81_train" / "images"
W, H = 1280, 720


def mosaic_frames(n: int) -> list[tuple[str, bytes]]:
    """``n`` JPEG frames of 1280x720 made of 2x2 training tiles (640x640 each, bottom row cropped)."""
    import cv2
    import numpy as np

    tiles = sorted(TILES.glob("*.jpg"))
    if len(tiles) < 4:
        raise SystemExit(f"no --frames given and no training tiles in {TILES} (see ../shared/data/README.md)")
    out = []
    for i in range(n):
        t = [cv2.imread(str(tiles[(4 * i + k) % len(tiles)])) for k in range(4)]
        img = np.vstack([np.hstack(t[:2]), np.hstack(t[2:])])[:H, :W]
        out.append(("jpeg", cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()))
    return out


def folder_frames(folder: Path, n: int) -> list[tuple[str, bytes]]:
    files = sorted(folder.glob("*.jpg"))[:n]
    if not files:
        raise SystemExit(f"no .jpg files in {folder}")
    return [("jpeg", f.read_bytes()) for f in files]


def artifact_frames(path: Path, n: int) -> list[tuple[str, bytes]]:
    from schemas.sensors import FRAMES
    from schemas.table import TableRef

    t = TableRef(str(path), FRAMES).read().slice(0, n)
    return list(zip(t.column("encoding").to_pylist(), t.column("image").to_pylist(), strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=Path, help="a FRAMES Parquet artifact (default: mosaics of training tiles)")
    ap.add_argument("--images", type=Path, help="a folder of JPEG frames instead")
    ap.add_argument("--n", type=int, default=120, help="frames per pass")
    ap.add_argument("--repeats", type=int, default=3, help="passes; the median is reported")
    ap.add_argument("--diameter-px", type=float, default=None,
                    help="expected apple diameter for the color backend (default: the twin camera at 1280 px, "
                         "fx = 640 / tan(hfov / 2) with sim.params.CameraParams().hfov_deg, times 0.080 m / 1.75 m)")
    ap.add_argument("--backend", choices=("color", "onnx"), default="color")
    ap.add_argument("--model", help="ONNX model for --backend onnx")
    ap.add_argument("--input-size", type=int, default=640, help="ONNX input width (detect.onnx.input_size)")
    ap.add_argument("--input-height", type=int, default=None,
                    help="ONNX input height of a rectangular model (the project's apple_det_640x368.onnx: 368)")
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (1: one core, as one Dask worker)")
    args = ap.parse_args()

    import math

    import cv2
    import numpy as np

    from stages.common.images import decode_frame
    from stages.detect.backends import make_detector
    from stages.detect.config import ColorConfig, DetectConfig, OnnxConfig

    cv2.setNumThreads(args.threads)
    if args.frames:
        frames, source = artifact_frames(args.frames, args.n), f"artifact {args.frames}"
    elif args.images:
        frames, source = folder_frames(args.images, args.n), f"folder {args.images}"
    else:
        frames, source = mosaic_frames(args.n), "training-tile mosaics"
    from sim.params import CameraParams

    fx = (W / 2) / math.tan(math.radians(CameraParams().hfov_deg / 2))
    diameter = args.diameter_px or fx * ColorConfig().fruit_diameter_m / ColorConfig().canopy_distance_m
    cfg = DetectConfig(backend=args.backend, color=ColorConfig(apple_diameter_px=diameter),
                       onnx=OnnxConfig(model_path=args.model, threads=args.threads, input_size=args.input_size,
                                       input_height=args.input_height))
    det = make_detector(cfg)
    shape = decode_frame(frames[0][0], W, H, frames[0][1], None).shape
    dec, run, red, counts, cpu = [], [], [], [], []
    for _ in range(args.repeats):
        td = tr = tq = tc = 0.0
        n_det = 0
        for enc, data in frames:
            c0 = time.process_time()
            t0 = time.perf_counter()
            img = decode_frame(enc, W, H, data, None)
            t1 = time.perf_counter()
            d = det.detect(img)
            t2 = time.perf_counter()
            tc += time.process_time() - c0
            cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_REDUCED_COLOR_2)
            t3 = time.perf_counter()
            td, tr, tq, n_det = td + t1 - t0, tr + t2 - t1, tq + t3 - t2, n_det + len(d)
        dec.append(td / len(frames))
        run.append(tr / len(frames))
        red.append(tq / len(frames))
        counts.append(n_det / len(frames))
        cpu.append(tc / len(frames))
    d_ms, r_ms, q_ms = (1e3 * statistics.median(x) for x in (dec, run, red))
    print(f"frames            {len(frames)} x {args.repeats} passes, {shape[1]}x{shape[0]}, "
          f"source {source}")
    print(f"backend           {args.backend}" + (f" (expected apple diameter {diameter:.1f} px, working scale "
                                                 f"{det.scale:.3f})" if args.backend == "color" else ""))
    print(f"opencv threads    {cv2.getNumThreads()}")
    print(f"decode (full)     {d_ms:6.2f} ms/frame")
    print(f"detect            {r_ms:6.2f} ms/frame   ({statistics.median(counts):.1f} detections/frame at "
          f"{cfg.conf_threshold})")
    print(f"decode + detect   {d_ms + r_ms:6.2f} ms/frame = {1e3 / (d_ms + r_ms):6.1f} frames/s (one process)")
    c_ms = 1e3 * statistics.median(cpu)
    print(f"  CPU time        {c_ms:6.2f} ms/frame = {1e3 / c_ms:6.1f} frames/s per core (less sensitive to other "
          "processes on a shared machine)")
    print(f"reduced decode    {q_ms:6.2f} ms/frame (IMREAD_REDUCED_COLOR_2, for comparison)")


if __name__ == "__main__":
    main()
