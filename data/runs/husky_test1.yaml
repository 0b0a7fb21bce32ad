# A real ROS 1 bag (Clearpath Husky, Cambridge MA, 2015): GNSS, wheel odometry and IMU, no camera.
# From cra-ros-pkg/robot_localization (test/test1.bag, BSD), kept outside the repo in ../shared/data/.
# Exercises ingest of a bag written by real ROS and the alignment of an odometry track to GNSS ENU.
description: "robot_localization test1.bag: GNSS + wheel odometry + IMU (no camera)"
ingest:
  source:
    kind: bag
    paths: ["${PROJECT}/../shared/data/ros1_bag_robot_localization/test1.bag"]
    topics:
      gnss: /fix
      poses: /husky_velocity_controller/odom
      imu: /imu/data
georef:
  # wheel odometry is planar and gravity-aligned: fit heading + translation, no scale
  align: se3
  rotation: yaw
  prior: gnss
  # wheel odometry, not fused GNSS-VIO poses: it drifts by metres over the 160 m drive (the residual is ~6.4 m),
  # so the residual bound allows for it
  pose_sigma_m: 2.0
