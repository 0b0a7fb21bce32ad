"""Generation speed of the synthetic twin: frames/s per preset at its resolution, wall and CPU time.

Each preset is generated (optionally only its first ``--seconds`` of recording, which is how the paper preset
is measured: its full ~28,000 frames take hours) into ``--out``; the script prints the frame count, wall time,
CPU time of this process and its workers, frames/s, and for partial runs the extrapolated time of the whole
recording: the set-up (world, scene and BVH build, measured separately) once per process, plus the rest of the
partial run scaled by the frame count.

    python bench/sim_speed.py                                   # tiny and demo in full, paper for 4 s
    python bench/sim_speed.py --presets demo --workers 1        # single-process figure
    python bench/sim_speed.py --presets paper --seconds 10 --json /tmp/paper.json
    python bench/sim_speed.py --presets demo --width 1280 --height 720 --fps 30 --seconds 20   # tracking set-up

The machine's other load changes wall time a lot; CPU time is the steadier figure.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import resource
import shutil
import time
from pathlib import Path

import numpy as np

from sim import generate, preset, with_overrides
from sim.recording import default_workers
from sim.world import build_world

log = logging.getLogger("bench.sim_speed")


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (user + system)."""
    s = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def measure(name: str, seconds: float | None, workers: int, out: Path, width: int | None = None,
            height: int | None = None, fps: float | None = None) -> dict:
    params = with_overrides(preset(name), width_px=width, height_px=height, fps=fps)
    full = build_world(params, 0)
    n_full = len(full.frame_stamps)
    if seconds is not None:
        params = with_overrides(params, max_duration_s=seconds)
    setup_wall, setup_cpu = _setup_cost(params) if seconds is not None else (0.0, 0.0)
    target = out / (name if width is None and fps is None else f"{name}-{params.camera.width_px}x"
                    f"{params.camera.height_px}-{params.camera.fps:g}fps")
    if target.exists():
        shutil.rmtree(target)
    c0, w0 = _cpu_s(), time.perf_counter()
    res = generate(params, target, seed=0, workers=workers)
    wall, cpu = time.perf_counter() - w0, _cpu_s() - c0
    n = res.summary["frames"]
    rate = n / wall
    row = {"preset": name, "width_px": params.camera.width_px, "height_px": params.camera.height_px,
           "fps": params.camera.fps, "frames": n, "frames_full": n_full, "workers": workers, "wall_s": wall,
           "cpu_s": cpu, "frames_per_s": rate, "cpu_s_per_frame": cpu / n,
           "bag_bytes": _size(res.bag), "truth_bytes": _size(res.truth), "load_avg": os.getloadavg()[0],
           "peak_rss_mb_main": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "peak_rss_mb_largest_worker": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}
    if n < n_full:
        # set-up (world, scene, BVH) is paid once per rendering process: scale only the rest with the frame count
        procs = max(workers or default_workers(), 1)
        row["setup_wall_s"], row["setup_cpu_s_per_process"] = setup_wall, setup_cpu
        row["extrapolated_full_wall_s"] = setup_wall + (wall - setup_wall) * n_full / n
        row["extrapolated_full_cpu_s"] = procs * setup_cpu + (cpu - procs * setup_cpu) * n_full / n
    return row


def _setup_cost(params) -> tuple[float, float]:
    """Wall and CPU seconds to build the world and the scene and to cast the first rays (the BVH build)."""
    from sim.scene import Scene

    c0, w0 = _cpu_s(), time.perf_counter()
    w = build_world(params, 0)
    scene = Scene(w.orchard, nthreads=1)
    scene.cast(np.zeros(3, np.float32), np.array([[1.0, 0.0, 0.0]], np.float32))
    return time.perf_counter() - w0, _cpu_s() - c0


def _size(p: Path) -> int:
    return p.stat().st_size if p.is_file() else sum(q.stat().st_size for q in p.rglob("*") if q.is_file())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["tiny", "demo", "paper"])
    ap.add_argument("--seconds", type=float, default=None,
                    help="record only this long for every preset (default: full, paper 4 s)")
    ap.add_argument("--paper-seconds", type=float, default=4.0, help="recording length for the paper preset [s]")
    ap.add_argument("--workers", type=int, default=0, help="rendering processes (0: default, one per core, <= 2)")
    ap.add_argument("--width", type=int, help="override every preset's image width (e.g. 1280 for tracking)")
    ap.add_argument("--height", type=int, help="override the image height")
    ap.add_argument("--fps", type=float, help="override the frame rate")
    ap.add_argument("--out", type=Path, default=Path("/tmp/sim-bench"), help="where the recordings go")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    for noisy in ("sim.recording", "sim.orchard", "sim.scene"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.presets:
        seconds = args.seconds if args.seconds is not None else (args.paper_seconds if name == "paper" else None)
        rows.append(measure(name, seconds, args.workers, args.out, args.width, args.height, args.fps))
        r = rows[-1]
        log.info("%s done: %d frames in %.1f s", name, r["frames"], r["wall_s"])
    print(f"{'preset':<7} {'resolution':>11} {'fps':>4} {'frames':>7} {'workers':>7} {'wall s':>8} {'cpu s':>8} "
          f"{'frames/s':>8} {'cpu s/frame':>11} {'peak MB':>8}  full recording")
    for r in rows:
        full = (f"{r['frames_full']} frames: ~{r['extrapolated_full_wall_s'] / 60:.0f} min wall, "
                f"~{r['extrapolated_full_cpu_s'] / 3600:.1f} CPU-h (extrapolated)"
                if "extrapolated_full_wall_s" in r else "measured")
        print(f"{r['preset']:<7} {r['width_px']:>5}x{r['height_px']:<5} {r['fps']:>4g} {r['frames']:>7} "
              f"{r['workers'] or 'auto':>7} {r['wall_s']:>8.1f} {r['cpu_s']:>8.1f} {r['frames_per_s']:>8.2f} "
              f"{r['cpu_s_per_frame']:>11.3f} {max(r['peak_rss_mb_main'], r['peak_rss_mb_largest_worker']):>8.0f}  "
              f"{full}")
    loads = ", ".join(f"{r['load_avg']:.1f}" for r in rows)
    print(f"load average while measuring: {loads} (2 cores; other users' load slows the wall times)")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
