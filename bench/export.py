"""Benchmark: yield + export at paper scale (~10,000 apples, generated), target <= 30 s together.

Generates a synthetic orchard with the tests' world builder (tests.worlds.yieldmap: rows of
trees, a camera driving every corridor, exact boxes plus noise, landmark covariances), then times
the yield stage and every exporter on it. Prints one line per phase and the total; the generation
is not timed. Run it from the repository root as a module, so that ``tests`` is importable:

    python -m bench.export                      # ~10,000 apples
    python -m bench.export --apples 2000 --out /tmp/bench_export
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--apples", type=int, default=10_000, help="approximate number of apples (default 10000)")
    ap.add_argument("--rows", type=int, default=8, help="fruit rows (default 8)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="folder for the deliverables (default: a temp folder)")
    args = ap.parse_args(argv)

    from stages.common.frames import RunFrames
    from stages.export import ExportConfig
    from stages.export.base import ExportBundle
    from stages.export.map_layout import png_renderer, render_map
    from stages.export.registry import EXPORTERS
    from stages.yieldmap import YieldConfig, yield_map
    from tests.worlds.yieldmap import make_world

    per_tree = 12.0
    # about a tenth of the generated apples are seen in fewer than 5 frames and never become landmarks
    trees = max(2, math.ceil(args.apples / (0.9 * args.rows * per_tree)))
    t0 = time.perf_counter()
    w = make_world(rows=args.rows, trees_per_row=trees, apples_per_tree=per_tree, seed=args.seed, box_sigma_px=1.5,
                   position_sigma_m=0.02, displace=True)
    gen = time.perf_counter() - t0
    print(f"generated: {w.landmarks_refined.num_rows} landmarks, {w.observations.num_rows} observations, "
          f"{w.poses_refined.num_rows} poses in {gen:.1f} s (not counted)")

    t0 = time.perf_counter()
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    t_yield = time.perf_counter() - t0
    s = y["yield_summary"]
    print(f"yield:        {t_yield:6.2f} s  ({s.count} apples, {s.mass_kg.nominal:.1f} kg, "
          f"{y['grid'].num_rows} cells, {y['rows'].num_rows} rows, {y['trees'].num_rows} trees)")

    out = args.out or Path(tempfile.mkdtemp(prefix="bench_export_"))
    out.mkdir(parents=True, exist_ok=True)
    cfg = ExportConfig()
    import numpy as np

    def centres(t):
        return np.stack([t.sort_by("frame_id").column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)

    t0 = time.perf_counter()
    bundle = ExportBundle(y["apples"], y["grid"], y["rows"], y["trees"], centres(w.frame_poses),
                          centres(w.poses_refined), w.tracks, s,
                          RunFrames.from_origin(w.georef.origin, w.georef.crs_epsg), cfg, w.frame_poses,
                          w.poses_refined, w.camera, "bench")
    t_export = time.perf_counter() - t0
    for name, exporter in EXPORTERS.items():
        t1 = time.perf_counter()
        path = exporter.write(bundle, out / exporter.filename)
        dt = time.perf_counter() - t1
        t_export += dt
        print(f"export {name:<12s} {dt:6.2f} s  {path.stat().st_size / 1e6:7.2f} MB")
    # the map sheet: a fixed cost (a QGIS start and an A4 export, ~10 s on an idle core) that does not grow with
    # the apples, reported beside the scaling target of the table exporters rather than inside it
    t1 = time.perf_counter()
    sheet = render_map(bundle, out / EXPORTERS["gpkg"].filename, out, "bench")
    t_map = time.perf_counter() - t1
    print(f"export {'map':<12s} {t_map:6.2f} s  {sheet['map_pdf'].stat().st_size / 1e6:7.2f} MB  "
          f"({png_renderer(sheet['map_png'])}; not in the target)")
    total = t_yield + t_export
    print(f"total yield + export: {total:.2f} s (target <= 30 s) -> {out}")
    return 0 if total <= 30.0 else 1


if __name__ == "__main__":
    sys.exit(main())
