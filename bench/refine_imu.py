"""The IMU factors of the refine stage on a twin with twice the demo's degraded-GNSS episodes (issue 11, item 6).

Generates (unless ``DIR`` already holds one) a twin of the demo preset whose GNSS has ``--degraded-factor``
times the demo's multipath episodes per minute (:func:`bench.gnss_priors.make_twin`), then runs ingest ->
georef -> truth tracks -> triangulate -> refine (:func:`bench.refine.run_demo`) without and with the
recording's IMU (``refine.imu``), on the twins' refine settings (data/runs/calib.yaml) plus ``--refine``,
and prints pose APE (evo, against the twin's true camera poses) of the fused and both refined trajectories
and the landmark error. A run's own artifacts (the detector's tracks) are measured by
``python -m bench.refine_rotation RUN --variant noimu='{"imu": {"enabled": false}}'``.

    python -m bench.refine_imu --dir /tmp/orchard-multipath --seed 2 --degraded-factor 2
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

TWIN_REFINE = {"landmark_prior_sigma_m": 1.0, "between_translation_sigma_m": 0.03}
"""the refine settings of the twins' run files (data/runs/demo.yaml, calib.yaml)"""
BEFORE: dict = {}
"""refine overrides of the refinement before the IMU factors (none: without an IMU the stage is main's)"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dir", type=Path, default=Path("/tmp/orchard-multipath"),
                    help="twin folder (bag + truth/); generated when absent (minutes of rendering)")
    ap.add_argument("--seed", type=int, default=2, help="seed of a generated twin (not the demo's 0 or calib's 1)")
    ap.add_argument("--degraded-factor", type=float, default=2.0,
                    help="degraded-GNSS episodes per minute of a generated twin, times the demo preset's")
    ap.add_argument("--refine", default="{}", help="refine overrides of both variants (JSON)")
    ap.add_argument("--before", default=json.dumps(BEFORE), help="refine overrides of the variant without IMU "
                    "(JSON)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname).1s %(name)s: %(message)s")
    from bench.gnss_priors import make_twin
    from bench.refine import _table, run_demo

    if not (a.dir / "truth").is_dir():
        make_twin(a.dir, a.seed, a.degraded_factor)
    scene = json.loads((a.dir / "truth" / "scene.json").read_text())
    over = {**TWIN_REFINE, **json.loads(a.refine)}
    rows = []
    before = {**over, **json.loads(a.before)}
    for label, imu, ov in (("refined without IMU", False, before), ("refined with IMU", True, over)):
        res = run_demo(a.dir, "lm", refine_overrides=ov, imu=imu)
        ev = res["evaluation"]["poses"]
        if not rows:
            rows.append({"poses": "fused", "APE t rmse [m]": ev["fused"]["translation_m"]["rmse"],
                         "APE R rmse [deg]": ev["fused"]["rotation_deg"]["rmse"], "landmark err median [m]": None,
                         "refine [s]": None})
        rows.append({"poses": label, "APE t rmse [m]": ev["refined"]["translation_m"]["rmse"],
                     "APE R rmse [deg]": ev["refined"]["rotation_deg"]["rmse"],
                     "landmark err median [m]": res["landmark_error_by_identity_m"]["refined"]["median"],
                     "refine [s]": res["refine_s"]})
    gnss = scene["params"]["gnss"]
    print(f"twin {a.dir} (seed {scene.get('seed')}, {gnss['degraded_per_min']} degraded-GNSS episodes per minute): "
          "truth tracks, pose APE by evo against the true camera poses")
    print(_table(rows, list(rows[0])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
