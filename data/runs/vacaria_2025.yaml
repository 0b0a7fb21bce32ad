# Field run: EFCT orchard (Embrapa Uva e Vinho), Vacaria, Brazil, March 2025 — one continuous traversal of
# four palmette Fuji rows with a ZED X (left rectified stream), RTK-GNSS and ZED Fusion (GNSS-VIO) poses.
#
# Put the recording in data/raw/vacaria_2025/ (git-ignored):
#   data/raw/vacaria_2025/vacaria_2025.bag          a ROS 1 bag, or
#   data/raw/vacaria_2025/vacaria_2025/             a ROS 2 bag folder (metadata.yaml + .mcap or .db3)
# and set ingest.source.paths to match. Topic names below are the ZED ROS wrapper's defaults; check yours
# with `rosbags-info <bag>` (or `ros2 bag info`) and edit them here.
description: "Vacaria 2025, EFCT palmette Fuji block, ZED X + RTK-GNSS, single continuous run"
ingest:
  source:
    kind: bag
    paths: ["vacaria_2025.bag"]
    topics:
      image: /zed/zed_node/left/image_rect_color/compressed
      camera_info: /zed/zed_node/left/camera_info
      gnss: /gnss/fix
      poses: /zed/zed_node/fusion/camera_pose
      raw_vio: /zed/zed_node/pose
      imu: /zed/zed_node/imu/data
georef:
  align: se3
  rotation: yaw
  prior: gnss
detect:
  # the project's trained detector (stages/detect/weights/MODEL_CARD.md), exported for 1280x720 frames at gain 0.5
  # (640x368 input: 4 px of letterbox padding top and bottom), the scale its real training tiles were seen at; the
  # weights-free colour detector stays selectable with `backend: color`
  backend: onnx
  onnx:
    model_path: ${PROJECT}/stages/detect/weights/apple_det_640x368.onnx
    input_size: 640
    input_height: 368
  # the trained network's best F1 on its real validation photos is at score 0.39 (stages/detect/weights/MODEL_CARD.md)
  conf_threshold: 0.39
