"""Rows and trees of the yield map against the twin's truth: layout file vs inference vs the old inference.

Runs the yield stage's function on a finished run's refined landmarks three
ways and prints the truth's tree comparison for each (map trees, phantoms,
fruit-row trees within 0.2 m, ids equal to the truth's), the per-grade counts
and the crop load:

* ``layout``: the twin's planting plan (``orchard sim-layout``) as the layout file;
* ``rowplan``: the same plan as rows (first and last tree, tree count: ``--form rows``);
* ``inferred``: no layout, the run config's numbering and tree placement;
* ``baseline``: no layout, the previous inference (south-west numbering from row 1,
  every slot within half a spacing of the fruit kept: ``end_tree_share = 0``).

    python -m bench.yield_layout [--run demo]

Evaluation only: it reads the truth folder, which no stage's computation does.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from pipeline.config import load_run_config
from pipeline.runs import RunPaths
from schemas import landmarks as ls
from schemas import sensors as ss
from schemas.reports.georef import GeorefReport
from schemas.table import read_table


def _inputs(art: Path) -> dict:
    return {"landmarks_refined": read_table(str(art / "refine/landmarks_refined.parquet"), ls.LANDMARKS_REFINED),
            "observations": read_table(str(art / "refine/observations_refined.parquet"), ls.OBSERVATIONS),
            "poses_refined": read_table(str(art / "refine/poses_refined.parquet"), ls.POSES_REFINED),
            "camera": read_table(str(art / "ingest/camera.parquet"), ss.CAMERA),
            "georef": GeorefReport.model_validate_json((art / "georef/georef.json").read_text())}


def _line(name: str, e) -> str:
    t = e.trees
    return (f"{name:9s} map trees {t.map_trees:3d} (truth {t.truth_trees}, fruit rows {t.truth_fruit_row_trees}); "
            f"matched {t.matched:3d}, same id {t.matched_same_id:3d}; fruit-row trees within {t.tolerance_m} m: "
            f"{t.fruit_row_within_tolerance}/{t.truth_fruit_row_trees}, same id {t.matched_fruit_row_same_id}; "
            f"phantom {t.phantom}, missing {t.missing_fruit_row}; offset median {t.offset_median_m:.3f} "
            f"p90 {t.offset_p90_m:.3f} max {t.offset_max_m:.3f} m")


def main(argv: list[str] | None = None) -> int:
    from sim.planting import write_planting_plan
    from stages.yieldmap import yield_map

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default="demo")
    args = ap.parse_args(argv)
    root = Path.cwd()
    art = root / "data/artifacts" / args.run
    truth = art / "simulate/work/truth"
    cfg = load_run_config(RunPaths(root, args.run)).yieldmap
    inputs = _inputs(art)
    with tempfile.TemporaryDirectory() as tmp:
        layout = write_planting_plan(truth, Path(tmp) / "layout.csv")
        row_plan = write_planting_plan(truth, Path(tmp) / "rows.csv", form="rows")
        rows = cfg.rows
        variants = {
            "layout": (cfg.model_copy(update={"rows": rows.model_copy(update={"layout": str(layout)})}), layout),
            "rowplan": (cfg.model_copy(update={"rows": rows.model_copy(update={"layout": str(row_plan)})}), row_plan),
            "inferred": (cfg, None),
            "baseline": (cfg.model_copy(update={"rows": rows.model_copy(update={
                "origin_corner": "south-west", "first_row_id": 1, "end_tree_share": 0.0})}), None),
        }
        results, wall = {}, {}
        for k, (c, lay) in variants.items():
            t0 = time.perf_counter()
            results[k] = yield_map(**inputs, layout=lay, truth=truth, config=c)
            wall[k] = time.perf_counter() - t0
    for name, y in results.items():
        print(_line(name, y["yield_summary"].evaluation) + f"; yield stage {wall[name]:.2f} s")
    e = results["layout"]["yield_summary"].evaluation
    print("size grades (map apples vs visible true apples, true diameters):")
    for g in e.grades:
        corr = "" if g.noise_corrected is None else (f"  noise-corrected {g.noise_corrected:7.1f} error "
                                                      f"{g.noise_corrected_error_pct:+.1f} %")
        print(f"  {g.grade:6s} predicted {g.predicted:5d}  truth {g.truth_visible:5d}  error "
              f"{g.count_error_pct if g.count_error_pct is None else round(g.count_error_pct, 1)} %  share "
              f"{g.share_predicted:.3f} vs {g.share_truth:.3f}{corr}")
    c = e.trees.crop_load
    if c is not None:
        print(f"crop load (layout TCSA, {c.trees} trees): truth mean {c.truth_mean_per_cm2:.3f}/cm2, map "
              f"{c.predicted_mean_per_cm2:.3f}/cm2, bias {c.bias_per_cm2:+.3f}, MAE {c.mae_per_cm2:.3f}/cm2")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
