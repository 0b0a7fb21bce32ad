# A later date of a twin block for `orchard changes` (issue 11, item 5): the pipeline settings are calib's (it extends
# data/runs/calib.yaml).
description: "Calibration twin 20 days later (orchard seed 1, recording seed 101, first 60 s): for choosing the across-dates matching, with calib as its first date"
extends: calib
simulate:
  preset: demo
  seed: 1
  recording_seed: 101
  days_after: 20
  max_duration_s: 60
