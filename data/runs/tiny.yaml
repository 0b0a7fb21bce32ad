# A tiny synthetic twin for smoke tests: every stage runs in seconds.
# The simulate stage writes the bag into data/artifacts/tiny/simulate/; ingest reads it like a field bag.
description: "Tiny synthetic twin (a few trees, seconds): a smoke test of every stage"
simulate:
  preset: tiny
  seed: 0
ingest:
  source:
    kind: synthetic
georef:
  # the twin's GNSS antenna sits on the mast: 5 cm right, 55 cm above and 30 cm behind the camera
  # (camera optical frame: x right, y down, z forward; sim.params RigParams.lever_arm_m)
  lever_arm_m: [0.05, -0.55, -0.30]
semantic:
  # the demo's completion, so that the end-to-end tests (Dask byte identity included) run it
  completion:
    enabled: true
    trunk_height_m: 0.5
    ground_height_m: 0.1
