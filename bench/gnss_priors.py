"""GNSS prior weighting of the refine stage on twins with more degraded-GNSS episodes (issue 11, item 3).

Generates a twin of the demo preset whose GNSS has ``--degraded-factor`` times the demo's multipath
episodes per minute (``sim.params.GnssParams.degraded_per_min``), unless ``DIR`` already holds one, then
runs ingest -> georef -> truth tracks -> triangulate -> refine (:func:`bench.refine.run_demo`) twice on it:
with the paper's priors (0.50 m each, no robust loss) and with the stage's defaults (each prior weighted by
its fix's status and reported covariance, Cauchy loss), and prints pose APE (evo, against the twin's true
poses) of the fused and the refined trajectory for both, and the landmark error.

With ``--run NAME`` it instead takes a synthetic run's own artifacts (the detector's tracks, triangulated:
``data/artifacts/NAME/``, after ``orchard run NAME``), refines them both ways with the run's refine config
and prints pose APE and the yield stage's identity table (recall, duplicates, spurious, per-apple error)
for both: the before -> after of the prior weighting on the product's path.

    python -m bench.gnss_priors --dir /tmp/orchard-multipath --seed 2 --degraded-factor 2
    python -m bench.gnss_priors --dir data/artifacts/demo/simulate/work     # an existing twin: the demo's
    python -m bench.gnss_priors --run demo                                   # the demo run's detector tracks
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from bench.run_inputs import refine_lidar_inputs

PAPER = {"gnss": {"weighting": "fixed", "loss": "gaussian"}}
"""the paper's ENU priors: every prior at enu_translation_sigma_m (0.50 m), no robust loss (Table A2)"""


def make_twin(folder: Path, seed: int, factor: float) -> None:
    """The demo preset with ``factor`` times its degraded-GNSS episodes per minute, written to ``folder``."""
    from sim import generate, preset

    p = preset("demo")
    gnss = p.gnss.model_copy(update={"degraded_per_min": factor * p.gnss.degraded_per_min})
    generate(p.model_copy(update={"gnss": gnss}), folder, seed=seed)


def run_artifacts(name: str) -> int:
    """Paper priors vs the stage's defaults on run ``name``'s triangulated detector tracks (see the docstring)."""
    import pyarrow.parquet as pq

    from bench.refine import _table
    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas.reports.georef import GeorefReport
    from stages.refine import RefineConfig, refine
    from stages.yieldmap import yield_map

    paths = RunPaths(Path.cwd(), name)
    cfg = load_run_config(paths)
    art = paths.artifacts
    truth = art / "simulate" / "work" / "truth"

    def table(stage: str, t: str):
        return pq.read_table(art / stage / f"{t}.parquet")

    geo = GeorefReport.model_validate_json((art / "georef" / "georef.json").read_text())
    rows = []
    for label, over in (("paper priors", PAPER), ("status + covariance, Cauchy", {})):
        rc = RefineConfig.model_validate({**cfg.refine.model_dump(), **over})
        ref = refine(table("georef", "frame_poses"), table("ingest", "camera"), table("triangulate", "landmarks_init"),
                     table("triangulate", "observations_init"), truth, config=rc, georef=geo,
                     imu=table("ingest", "imu"), tracks=table("track", "tracks"), **refine_lidar_inputs(art))
        y = yield_map(ref["landmarks_refined"], ref["observations_refined"], ref["poses_refined"],
                      table("ingest", "camera"), geo, truth=truth, tracks=table("track", "tracks"), config=cfg.yieldmap)
        ev, ident = ref["refine_report"]["evaluation"]["poses"], y["yield_summary"].evaluation.identity
        rows.append({"priors": label,
                     "APE t fused [m]": ev["fused"]["translation_m"]["rmse"],
                     "APE t refined [m]": ev["refined"]["translation_m"]["rmse"],
                     "APE R fused [deg]": ev["fused"]["rotation_deg"]["rmse"],
                     "APE R refined [deg]": ev["refined"]["rotation_deg"]["rmse"],
                     "landmarks": ident.landmarks, "recall": ident.recall,
                     "duplicates": ident.duplicates_share, "same pass": ident.duplicates_same_pass,
                     "other side": ident.duplicates_other_side, "spurious": ident.spurious_share,
                     "position err median [m]": ident.position_error_median_m,
                     "p90 [m]": ident.position_error_p90_m,
                     "cross-side median [m]": ident.cross_side_distance_median_m})
    print(f"run {name}: the detector's tracks (data/artifacts/{name}/triangulate), refined with the run's config")
    print(_table(rows, list(rows[0])))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dir", type=Path, default=Path("/tmp/orchard-bench-gnss"),
                    help="twin folder (bag + truth/); generated when absent (~1 min of rendering)")
    ap.add_argument("--seed", type=int, default=2, help="seed of a generated twin (not the demo's 0)")
    ap.add_argument("--degraded-factor", type=float, default=2.0,
                    help="degraded-GNSS episodes per minute of a generated twin, times the demo preset's")
    ap.add_argument("--refine", default="{}", help="refine overrides of both variants (JSON), e.g. the run's")
    ap.add_argument("--run", help="instead: a synthetic run's artifacts (detector tracks), e.g. demo or calib")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname).1s %(name)s: %(message)s")
    if a.run:
        return run_artifacts(a.run)
    from bench.refine import _table, run_demo

    if not (a.dir / "truth").is_dir():
        make_twin(a.dir, a.seed, a.degraded_factor)
    scene = json.loads((a.dir / "truth" / "scene.json").read_text())
    base = {"landmark_prior_sigma_m": 1.0, **json.loads(a.refine)}  # the demo run's value (data/runs/demo.yaml)
    rows = []
    for name, over in (("paper priors", PAPER), ("status + covariance, Cauchy", {})):
        res = run_demo(a.dir, "lm", refine_overrides={**base, **over})
        ev = res["evaluation"]["poses"]
        lm = res["landmark_error_by_identity_m"]["refined"]
        for which in ("fused", "refined"):
            rows.append({"priors": name, "poses": which, "APE translation rmse [m]": ev[which]["translation_m"]["rmse"],
                         "APE rotation rmse [deg]": ev[which]["rotation_deg"]["rmse"],
                         "landmark error median [m]": lm["median"] if which == "refined" else None})
    print(f"twin {a.dir} (seed {scene.get('seed')}): truth tracks, pose APE by evo against the true camera poses")
    print(_table(rows, list(rows[0])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
