# The semantic stage's tuning twin (issue 13): 15 s of the demo preset with orchard seed 1001, generated once with
#   orchard sim demo --out /tmp/semtune --seed 1001 --duration 15
# and read as a bag (its truth beside it in /tmp/semtune/truth). Never the evaluation: the demo is scored, not tuned.
description: "Semantic tuning twin: 15 s of the demo preset, seed 1001 (read as a bag from /tmp/semtune)"
ingest:
  source:
    kind: bag
    paths: [/tmp/semtune/demo.bag]
    topics:
      image: /camera/left/image_rect/compressed
      camera_info: /camera/left/camera_info
      gnss: /gnss/fix
      poses: /fusion/camera_pose
      raw_vio: /vio/camera_pose
      imu: /imu/data
      lidar: /lidar/points
georef:
  lever_arm_m: [0.05, -0.55, -0.30]
detect:
  nms_iou: 0.3
track:
  points:
    query_interval_frames: 4
    max_undetected_frames: 4
refine:
  landmark_prior_sigma_m: 1.0
