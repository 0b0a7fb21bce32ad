"""Revisit relative pose (paper 002): masked SIFT + essential matrix with metric scale, and the LiDAR baselines.

``stages.revisit.camera_pose.relative_pose_sift`` is the paper's camera method; ``stages.revisit.lidar_pose``
holds the two LiDAR registrations it is compared with (Open3D point-to-plane ICP, FPFH + RANSAC). Every
function returns a :class:`stages.revisit.result.RelativePose` in one convention: ``X_b = R X_a + t`` maps a
point from camera a's optical frame to camera b's [m]. Importing this package stays light (config only).
"""

from stages.revisit.config import RevisitConfig

__all__ = ["RevisitConfig"]
