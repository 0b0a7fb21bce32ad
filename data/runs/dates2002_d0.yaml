# A later date of a twin block for `orchard changes` (issue 11, item 5): the pipeline settings are calib's (it extends
# data/runs/calib.yaml).
description: "Across-dates evaluation twin, first date (orchard seed 2002, first 60 s): never tuned on"
extends: calib
simulate:
  preset: demo
  seed: 2002
  recording_seed: 2002
  days_after: 0
  max_duration_s: 60
