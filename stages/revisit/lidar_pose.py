"""The LiDAR baselines paper 002 compares against: Open3D point-to-plane ICP and FPFH + RANSAC registration.

Both register the scan nearest frame a's time (source) onto the scan nearest frame b's (target), giving
``T_lb_la`` (LiDAR a to LiDAR b), and express it as the camera's relative pose through the extrinsic:
``T_cb_ca = T_camera_lidar T_lb_la T_camera_lidar^-1``. A scan's stamp is not its frame's: the optional
``scan_to_frame_*`` ``(4, 4)`` move camera a (b) from the scan's stamp to the frame's (from the run's fused
odometry over those few tens of milliseconds), so the result is between the frames. ICP starts from the identity (no odometry prior, like
the camera method); FPFH + RANSAC is global and refined by the same point-to-plane ICP (Open3D's recipe).
"""

from __future__ import annotations

import numpy as np

from schemas.errors import InputDataError
from stages.revisit.config import DEFAULT_CONFIG, RevisitConfig
from stages.revisit.result import RelativePose


def _cloud(xyz: np.ndarray, config: RevisitConfig, name: str):
    import open3d as o3d

    xyz = np.asarray(xyz, np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) < 3:
        raise InputDataError(f"revisit: LiDAR scan {name} must be (n >= 3, 3) [m], got shape {xyz.shape}")
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz)).voxel_down_sample(config.lidar_voxel_m)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=config.normal_radius_m, max_nn=30))
    return pc


_I4 = np.eye(4)


def _camera_pose(T_lb_la: np.ndarray, T_camera_lidar: np.ndarray, fitness: float, n_corr: int,
                 config: RevisitConfig, scan_to_frame_a: np.ndarray, scan_to_frame_b: np.ndarray) -> RelativePose:
    T = scan_to_frame_b @ T_camera_lidar @ T_lb_la @ np.linalg.inv(T_camera_lidar) @ np.linalg.inv(scan_to_frame_a)
    ok = fitness >= config.min_fitness
    return RelativePose(T[:3, :3].copy(), T[:3, 3].copy(), n_corr, ok,
                        "" if ok else f"fitness {fitness:.2f} below {config.min_fitness:g}")


def _icp(source, target, init: np.ndarray, config: RevisitConfig):
    import open3d as o3d

    reg = o3d.pipelines.registration
    return reg.registration_icp(source, target, config.icp_max_distance_m, init,
                                reg.TransformationEstimationPointToPlane(),
                                reg.ICPConvergenceCriteria(max_iteration=config.icp_iterations))


def relative_pose_icp(scan_a: np.ndarray, scan_b: np.ndarray, T_camera_lidar: np.ndarray,
                      config: RevisitConfig = DEFAULT_CONFIG, scan_to_frame_a: np.ndarray = _I4,
                      scan_to_frame_b: np.ndarray = _I4) -> RelativePose:
    """Camera pose b relative to a (``X_b = R X_a + t`` [m]) by point-to-plane ICP of scan a onto scan b
    (``(n, 3)`` [m, LiDAR frame]) from the identity."""
    src, tgt = _cloud(scan_a, config, "a"), _cloud(scan_b, config, "b")
    res = _icp(src, tgt, np.eye(4), config)
    return _camera_pose(np.asarray(res.transformation), T_camera_lidar, res.fitness,
                        len(res.correspondence_set), config, scan_to_frame_a, scan_to_frame_b)


def relative_pose_fpfh(scan_a: np.ndarray, scan_b: np.ndarray, T_camera_lidar: np.ndarray,
                       config: RevisitConfig = DEFAULT_CONFIG, scan_to_frame_a: np.ndarray = _I4,
                       scan_to_frame_b: np.ndarray = _I4, seed: int = 0) -> RelativePose:
    """As :func:`relative_pose_icp`, by FPFH features + RANSAC (mutual matches, edge-length and distance
    checks) refined by point-to-plane ICP; ``seed`` fixes Open3D's RANSAC sampling."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    o3d.utility.random.seed(seed)
    src, tgt = _cloud(scan_a, config, "a"), _cloud(scan_b, config, "b")
    feat = [reg.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=config.fpfh_radius_m,
                                                                               max_nn=100)) for pc in (src, tgt)]
    d = config.fpfh_max_distance_m
    coarse = reg.registration_ransac_based_on_feature_matching(
        src, tgt, feat[0], feat[1], True, d, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(d)],
        reg.RANSACConvergenceCriteria(config.fpfh_iterations, 0.999))
    res = _icp(src, tgt, np.asarray(coarse.transformation), config)
    return _camera_pose(np.asarray(res.transformation), T_camera_lidar, res.fitness,
                        len(res.correspondence_set), config, scan_to_frame_a, scan_to_frame_b)
