"""Configuration of the refine stage (paper 003, section 3.9, Tables 2 and A2)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from stages.config import StageConfig


class FragmentsConfig(StageConfig):
    """Pairing the two landmarks of one apple whose track broke within a pass (:mod:`stages.refine.pairing`).

    Judged on the refined poses, not before the first solve: under the fused poses (rotation error ~3 deg)
    the landmarks of one apple's time-disjoint fragments lay a median 0.35 m apart on the calibration twin,
    further than neighbouring apples, against 0.14 m after one solve (``python -m bench.dedup calib``)."""

    enabled: bool = True
    """pair fragments in every association round, after the reprojection-based merging"""
    search_radius_m: float = Field(0.6, gt=0)
    """landmarks farther apart are not tested; only bounds the work (on the calibration twin 90 % of the
    same-pass second landmarks left after one solve lay within 0.46 m) [m]"""
    confidence: float = Field(0.99, gt=0, lt=1)
    """the squared Mahalanobis distance of the two points under the sum of their refined marginal
    covariances lies within the chi-square quantile of 3 degrees of freedom at this probability
    (0.99: 11.34) [1]"""
    max_log_size_ratio: float = Field(0.69, gt=0)
    """the two landmarks' median box diameters (box size x depth / focal length) differ by at most this
    in log (0.69: a factor 2). Loose on purpose: one apple's two landmarks differed by a median 0.20 in
    log on the calibration twin, as much as two neighbouring apples, so size only refuses gross mismatches
    (a leaf-cut box beside a whole apple) [ln]"""
    max_increase_px: float = Field(1.0, ge=0)
    """the union's DLT point may raise each landmark's median reprojection error by at most this [px]
    (the refine association's 1 px)"""
    max_median_px: float = Field(6.0, gt=0)
    """... and leave it at most this: three times a landmark's median error after a solve (~2 px),
    still under the ~10 px by which two touching apples differ at 2 m [px]"""
    max_views: int = Field(48, ge=2)
    """views of each landmark in the union's DLT, spread over time [views]"""
    ambiguity_ratio: float = Field(4.0, ge=1)
    """a mutual best pair is taken only if each member's next candidate (one that passed every test) has
    a squared Mahalanobis distance at least this many times larger (1: no such test): the safeguard for
    clusters of touching apples. On the calibration twin after one solve the rule's pairs were 20 of one
    apple, 9 of two (touching) apples and 3 with a spurious landmark; without this test 24, 10 and 3
    (``python -m bench.dedup calib --rules``) [1]"""


class SwitchesConfig(StageConfig):
    """Splitting a landmark whose track switched from one apple to its neighbour (:mod:`stages.refine.switches`),
    at the start of every association round, on the solved poses.

    After refinement 151 of the calibration twin's 1,154 landmarks had more than a fifth of their inlier
    observations on another apple, and 106 visible apples without a landmark had 5 or more observations
    inside another apple's landmark. Split on geometry alone, such landmarks gave as many second landmarks
    as lost apples (recall 83.5 -> 85.4 %, duplicates 14.6 -> 16.7 %, spurious 0.8 -> 1.0 %): many of the
    parts were a track drifting on boxes the tracker carried on without a detection. Requiring detections
    (``min_detected_share`` 0.8): recall 83.5 -> 84.3 %, duplicates 14.6 -> 14.5 %, spurious 0.8 -> 0.8 %
    (``python -m bench.dedup calib --variants 'off={"switches": {"enabled": false}}' 'on={}'``)."""

    enabled: bool = True
    """test every landmark with at least ``2 * min_views`` observations"""
    min_views: int = Field(5, ge=2)
    """observations each part keeps at least (triangulate's ``min_observations``) [views]"""
    min_parallax_deg: float = Field(1.2, ge=0)
    """each part's first and last rays to its point differ by at least this (triangulate's
    ``min_parallax_deg``) [deg]"""
    min_separation_box_ratio: float = Field(0.5, ge=0)
    """the two parts' points project at least this times the landmark's median box size apart (median over
    its views): two touching apples' images lie a fruit diameter apart (calibration twin: a median 1.15 for
    splits into two apples, 0.85 for splits of one apple) [1]"""
    max_separation_box_ratio: float = Field(2.0, gt=0)
    """... and at most this: a tracker hands a track over to an apple whose box is beside the one it
    followed; farther apart, a part's point is ill-placed (a few views at the run's end), not a neighbour [1]"""
    min_detected_share: float = Field(0.8, ge=0, le=1)
    """each part's share of boxes that are detections, not boxes the tracker carried on without one. On the
    calibration twin the parts that became an apple's first landmark had a median share of 1.0, those that
    became a second landmark 0.67 and those on no apple 0.47; 0.6 kept more splits of both kinds (recall
    85.1 %, duplicates 15.3 %), 1.0 fewer (83.9 %, 14.4 %) [1]"""
    max_part_median_px: float = Field(3.0, gt=0)
    """each part's observations reproject at its own point with a median error of at most this (the
    association's ``max_median_px``: one apple's landmark after a solve) [px]"""
    min_rise_px: float = Field(2.5, gt=0)
    """the point of both parts raises one part's median error by more than this: well above the fragment
    rule's ``max_increase_px`` (1 px), so that it does not join the two parts again. On the calibration
    twin the splits of one apple rose a median 2.3 px, those into two apples 3.1 px [px]"""
    max_views: int = Field(48, ge=2)
    """views of each part in its DLT, spread over time [views]"""
    max_cuts: int = Field(48, ge=1)
    """cuts tested per landmark, evenly spread over its observations (a long track is cut at this many
    places, not at every observation) [cuts]"""
    clip_px: float = Field(10.0, gt=0)
    """reprojection errors count up to this in a cut's squared error (triangulate's 10 px inlier gate): a
    few wrong boxes do not choose the cut [px]"""


class CrossSideConfig(StageConfig):
    """Pairing the landmarks of one apple seen from both sides of its row (:mod:`stages.refine.pairing`)."""

    enabled: bool = True
    """pair cross-side landmarks (as loop closures, or merged: ``mode``). Merging is unsafe at today's pose
    accuracy: on the calibration twin one apple's two passes' landmarks lie a median 0.19 m apart after a
    solve, as far as neighbouring apples, and only 53 of the rule's 126 pairs were one apple
    (``python -m bench.dedup calib --rules``). As robust loop closures they align the passes instead:
    cross-side distance 0.19 -> 0.10 m, pose APE 0.061 -> 0.051 m and 2.53 -> 2.28 deg, landmark error
    0.080 -> 0.067 m (``python -m bench.dedup calib --variants fragments closures``)"""
    search_radius_m: float = Field(0.6, gt=0)
    """candidates farther apart are not tested [m] (calibration twin: 90 % of cross-side pairs within 0.34 m
    after one solve)"""
    offset_search_m: float = Field(0.4, gt=0)
    """mutual nearest cross-side landmarks within this estimate the local misalignment [m]"""
    window_m: float = Field(1.5, gt=0)
    """the misalignment at a candidate is the median offset of the mutual nearest pairs within this of it:
    under half the 3.5 m row spacing, so that one row's two passes are not mixed with the next row's [m]"""
    min_support: int = Field(5, ge=1)
    """... of at least this many pairs; fewer estimate no misalignment, and no pair is taken there [pairs]"""
    confidence: float = Field(0.99, gt=0, lt=1)
    """the offset minus the local misalignment lies within the chi-square quantile of 3 degrees of freedom
    at this probability under both marginals and the misalignment's own variance [1]"""
    ambiguity_ratio: float = Field(2.0, ge=1)
    """a mutual best pair is taken only if each member's next candidate has a Mahalanobis distance squared
    at least this many times larger: among touching apples several fit alike and none is taken [1]"""
    max_log_size_ratio: float = Field(0.69, gt=0)
    """as :attr:`FragmentsConfig.max_log_size_ratio` [ln]"""
    max_views: int = Field(48, ge=2)
    """views of each landmark in the union's DLT reported with a merge, spread over time [views]"""
    mode: Literal["closure", "merge"] = "closure"
    """'closure': each pair becomes a loop-closure factor (zero offset between the two landmarks, their
    summed marginal covariance, a Cauchy loss) that aligns the passes; both landmarks stay, so a wrong pair
    costs no apple; 'merge': each pair becomes one landmark"""
    alignment_rounds: int = Field(2, ge=0)
    """'closure' mode: solves with the closures found at the previous solve, before the association rounds
    (each finds its pairs again on the better aligned passes) [rounds]"""
    closure_loss_k: float = Field(2.3849, gt=0)
    """threshold of the closures' Cauchy loss in sigmas (95 % efficiency on Gaussian residuals, as the GNSS
    priors' loss) [sigma]"""


class DuplicatesConfig(StageConfig):
    """Merging landmarks that are one apple, judged on the refined poses (:mod:`stages.refine.duplicates`).

    Not in the paper, whose count keeps every track's landmark: on the demo twin a fifth of the landmarks
    were second landmarks of an apple (a broken track, a detection split in two, the row's other side)."""

    rounds: int = Field(2, ge=0)
    """association rounds, each followed by a new solve with the merged landmarks (0: never merge): a
    merge across two passes ties their poses, which brings other apples of that stretch together for the
    next round [rounds]"""
    search_radius_m: float = Field(0.3, gt=0)
    """refined landmarks closer than this are tested as one apple [m]: on the demo twin 90 % of second
    landmarks of an apple lay within 0.26 m of the first after one solve when seen in the same pass
    (0.45 m across passes)"""
    max_median_px: float = Field(3.0, gt=0)
    """the union of the two landmarks' observations must reproject, through the refined poses, with a
    median error of at most this [px] (a landmark's own median after refinement is ~2 px on the twin; two
    apples a fruit diameter apart at 2 m differ by 10 px at fx 256 px); with IMU factors
    ``refine.imu.association_max_median_px``"""
    max_increase_px: float = Field(1.0, ge=0)
    """... and at most this much above the worse of the two landmarks' own medians [px]"""
    max_views: int = Field(48, ge=2)
    """views of a union used for its DLT point, spread over time [views]"""
    fragments: FragmentsConfig = FragmentsConfig()
    """mutual-best pairing of a broken track's two landmarks, after the merging above in each round"""
    cross_side: CrossSideConfig = CrossSideConfig()
    """mutual-best pairing of one apple's landmarks from the two sides of its row, in each round"""
    switches: SwitchesConfig = SwitchesConfig()
    """splitting landmarks whose track switched apples, before the merging of each round"""


class GnssPriorsConfig(StageConfig):
    """Weighting the ENU translation priors by what the receiver says of each fix, and a robust loss for
    the episodes where it says too little (multipath under the canopy with an RTK-like covariance).

    Not in the paper, which gives every prior 0.50 m and no robust loss (Table A2: --robust-enu=False): its
    priors come from one RTK receiver with few outages. A twin or a field bag with degraded episodes gets
    priors that are metres off for seconds; at 0.50 m they pull the poses sideways and the fused rotation
    with them (demo: refined rotation APE 3.17 -> 3.32 deg with the detector's tracks)."""

    weighting: Literal["reported", "fixed"] = "reported"
    """'reported': a prior's sigma is the larger of its fixes' reported standard deviation and the
    status's least sigma (``status_min_sigma_m``), combined in quadrature with ``floor_m``; 'fixed': every
    prior gets ``enu_translation_sigma_m`` (the paper)"""
    floor_m: float = Field(0.05, ge=0)
    """added in quadrature to the reported sigma [m]: the prior is the antenna's fix moved to the camera
    through the fused rotation (georef's lever arm), so a fused rotation error of a few degrees moves it by
    the lever arm times that angle (the twin's 0.63 m mast at 3 deg: 3.3 cm), which no receiver reports"""
    status_min_sigma_m: dict[int, float] = {0: 1.5, 1: 0.5, 2: 0.0}
    """least sigma of a prior per NavSatStatus.status of its worse fix [m]: 0 (a plain GNSS fix, no
    correction: GPS SPS horizontal accuracy is about 3.6 m at 95 %, i.e. sigma ~1.5 m), 1 (SBAS: ~1 m at 95 %,
    sigma 0.5 m), 2 (GBAS/RTK: the receiver's own covariance); a status not listed uses its covariance alone"""
    loss: Literal["gaussian", "huber", "cauchy"] = "cauchy"
    """robust loss on every prior factor: a prior far outside its sigma (a multipath episode whose receiver
    still reports centimetres) keeps a bounded (Huber) or vanishing (Cauchy) pull; 'gaussian': none"""
    loss_k: float = Field(2.3849, gt=0)
    """threshold of the loss in sigmas [sigma]: Cauchy's 2.3849 (and Huber's 1.345) give 95 % efficiency on
    Gaussian residuals; the fused poses start within a few sigma of honest priors, so the non-convex Cauchy
    loss does not lose them"""


class GroundTiltConfig(StageConfig):
    """The level reference from the LiDAR's ground (:mod:`stages.refine.ground_tilt`): the first solve's tilt,
    measured on the ground beside the vehicle, corrects the estimated camera-IMU rotation. Used only when that
    rotation is estimated (``camera_imu_rotation`` unset), the run has LiDAR scans and /tf_static chains the
    LiDAR to the camera. Defaults: the twins' 16-beam LiDAR, 1.9 m up, lowest beam 30 deg down (ground from
    3.3 m out). Calibration twin (seed 1), ``python -m bench.refine_rotation calib --variant
    'off={"imu": {"ground_tilt": {"enabled": false}}}'``: rotation APE 0.48 -> 0.33 deg with one levelling,
    0.29 deg with two (about the driving direction 0.41 -> 0.25 -> 0.19 deg; with the true camera-IMU rotation
    0.28 and 0.19 deg), landmark error median 3.0 -> 2.8 cm; the band and thresholds were set on that twin's
    scans."""

    enabled: bool = True
    """correct the estimated camera-IMU rotation's tilt by the ground's"""
    across_m: tuple[float, float] = (2.5, 9.0)
    """the ground band's distance across the driving direction, each side [m]"""
    along_m: float = Field(4.0, gt=0)
    """... and its half length along it [m]"""
    low_percentile: float = Field(3.0, ge=0, lt=100)
    """each side's ground level: this percentile of its band's heights [%] (below it: noise, ditches)"""
    ground_band_m: float = Field(0.10, gt=0)
    """returns within this height above the ground level are the ground [m] (grass, the plane's slope)"""
    min_points: int = Field(40, ge=3)
    """a scan's plane needs this many ground returns (half of them on each side) [-]"""
    min_scans: int = Field(50, ge=1)
    """straight scans needed in each driving direction [-]"""
    max_heading_deg: float = Field(10.0, gt=0, le=90)
    """a scan is straight driving when its direction is within this of the passes' axis [deg]"""
    min_speed_m_s: float = Field(0.3, gt=0)
    """... and the vehicle moves at least this fast [m/s]"""
    heading_baseline_s: float = Field(0.5, gt=0)
    """the driving direction is the pose's displacement over this much before and after the scan [s]"""
    max_pose_gap_ns: int = Field(200_000_000, gt=0)
    """a scan needs poses at most this far apart around its stamp [ns]"""
    row_group_stride: int = Field(1, ge=1)
    """every n-th row group of the LIDAR table is read (1: every scan)"""
    rounds: int = Field(2, ge=1)
    """levellings: the first on the first solve's poses; each further one measures the tilt the IMU solve's poses
    kept (the first solve's tilt varies along the run, so one constant from it is rough) and solves again"""
    min_correction_deg: float = Field(0.05, ge=0)
    """a further round solves again only for a tilt at least this large [deg]"""
    max_correction_deg: float = Field(5.0, gt=0)
    """a measured tilt larger than this is not trusted (the lowest returns are then not the ground, or the
    extrinsic is wrong): the stage warns and keeps the alignment's tilt [deg]. The tiny CI twin's first solve,
    the worst seen, measured 2.5 deg"""

    @field_validator("across_m")
    @classmethod
    def _band(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0 <= v[0] < v[1]:
            raise ValueError(f"across_m {list(v)} must be [near, far] with 0 <= near < far")
        return v


class ImuConfig(StageConfig):
    """The IMU in the refinement (:mod:`stages.refine.imu_align`, :mod:`stages.refine.imu_factors`): the gyro's
    rotation between consecutive frames and the AHRS's roll/pitch as factors, after the camera-IMU rotation
    is estimated from the data or given. Not in the paper. A run whose ``imu`` table is empty refines without
    them, exactly as with ``enabled: false``.

    Defaults are the twins' IMU (sim.params ImuParams: a MEMS AHRS's datasheet figures); a field IMU's
    datasheet gives its own."""

    enabled: bool = True
    """use the IMU when the recording has samples"""
    gyro: bool = True
    """gyro factors between consecutive frames"""
    attitude: bool = True
    """roll/pitch factors from the AHRS orientation"""
    camera_imu_rotation: tuple[tuple[float, float, float], tuple[float, float, float],
                               tuple[float, float, float]] | None = None
    """``R_ci``, the IMU's axes in the camera's optical axes (x right, y down, z forward), as three rows [1];
    None: estimated from the first solve's poses and the gyro (:func:`stages.refine.imu_align.align_camera_imu`).
    The bag's /tf_static usually has no IMU frame (the twins' has none)"""
    align_window_s: float = Field(1.0, gt=0)
    """the alignment compares the rotation over windows of this length [s]: longer windows average the
    poses' jitter, shorter ones keep the rotation vectors of a turn additive (calibration twin, no-IMU
    refined poses, rates alone: the turn axis within 0.4 deg at 1 s, the rotation about it 0.2 / 2.8 / 7.9
    deg off at 1 / 2 / 4 s)"""
    align_gravity: bool = True
    """after the rates, the AHRS's mean up direction sets the tilt (calibration twin, no-IMU refined poses: the
    turn axis 0.38 -> 0.16 deg from the true rotation's, the rotation about it 0.18 -> 0.19 deg)"""
    min_excitation_deg_s: float = Field(2.0, ge=0)
    """the alignment's windows must turn the camera by at least this RMS about their main axis (the
    headland turns) [deg/s]; with less the stage logs a warning and refines without IMU factors"""
    max_frame_interval_s: float = Field(0.5, gt=0)
    """alignment windows with a mean frame interval above this are left out [s]"""
    max_sample_gap_s: float = Field(0.05, gt=0)
    """no gyro factor spans an IMU sample gap longer than this [s] (10 samples at 200 Hz)"""
    estimate_bias: bool = True
    """subtract the gyro bias the alignment estimates (the mean rate difference to the first solve's poses);
    False: integrate the raw rates and let ``gyro_bias_sigma_rad_s`` cover the whole bias"""
    gyro_noise_rad_s: float = Field(0.0025, gt=0)
    """white noise of one gyro sample [rad/s] (per axis)"""
    gyro_bias_sigma_rad_s: float = Field(0.003, ge=0)
    """uncertainty of the constant gyro bias left after the alignment's estimate [rad/s] (per axis). Twice
    the datasheet's bias spread (0.0015): the estimate from the first solve's poses was off by 5-10e-4 rad/s
    on the calibration twin, and the sigma must also cover the integrated rotation's small model errors.
    Calibration twin, rotation APE at 0.0015 / 0.003 / 0.006 rad/s: 0.40 / 0.38 / 0.40 deg
    (``python -m bench.refine_rotation calib``)"""
    attitude_sigma_deg: float = Field(0.3, gt=0)
    """standard deviation of the AHRS's roll and pitch [deg]"""
    attitude_correlation_s: float = Field(0.0, ge=0)
    """correlation time of the AHRS's roll/pitch error [s]: each frame's factor sigma is widened by the square
    root of the frames per correlation time, so that the frames within one correlation time carry one
    measurement's information (0: every frame independent). The twins' AHRS error varies over 10-120 s, yet
    on the calibration twin 0 did best: rotation APE 0.38 / 0.46 / 0.52 deg at 0 / 1 / 10 s; the gyro chain
    already averages the attitude over its stiffness, and the widened factors left roll to the landmarks"""
    gauge_rotation_sigma_deg: float = Field(3.0, gt=0)
    """with IMU factors, the rotation sigma of the first pose's gauge prior (instead of
    ``first_pose_rotation_sigma_deg``) [deg]: the gyro chain ties every frame's rotation to the first one's,
    so a gauge held at the fused first pose carries its error (a few degrees) to the whole run; the GNSS
    priors, landmarks and attitude factors fix the rotation without it. About the fused rotation's error"""
    gauge_translation_sigma_m: float = Field(0.5, gt=0)
    """... and its translation sigma (instead of ``first_pose_translation_sigma_m``) [m]: the ENU priors'"""
    association_max_median_px: float = Field(2.5, gt=0)
    """with IMU factors, ``association.max_median_px`` (instead of its 3 px) [px]: on the better poses a
    landmark's own median is ~1.5 px, and 3 px merged more pairs, some of two apples (calibration twin, the
    yield stage's identity before its visible-part labelling: recall 76.7 % without IMU, with IMU 76.3 % at
    3 px and 76.7 % at 2.5 px; duplicates 14.8 -> 12.8 / 13.9 %)"""
    ground_tilt: GroundTiltConfig = GroundTiltConfig()
    """the estimated camera-IMU rotation's tilt corrected by the LiDAR's ground"""
    attitude_huber_k: float = Field(1.345, gt=0)
    """Huber threshold of the attitude factors [sigma] (95 % efficiency on Gaussian residuals); an AHRS's tilt
    is disturbed by sustained acceleration (a turn's centripetal one)"""

    @field_validator("camera_imu_rotation")
    @classmethod
    def _rotation(cls, R):
        if R is not None:
            M = np.asarray(R, float)
            if not (np.allclose(M @ M.T, np.eye(3), atol=1e-6) and np.linalg.det(M) > 0):
                raise ValueError(f"camera_imu_rotation {M.round(6).tolist()} is not a rotation matrix "
                                 "(orthonormal rows, determinant +1)")
        return R


class RefineConfig(StageConfig):
    """Factor-graph refinement of frame poses and apple landmarks (GTSAM), diagnostics and evaluation."""

    solver: Literal["lm", "isam2-batch", "isam2-incremental", "isam2-fixed-lag"] = "lm"
    """'lm': Levenberg-Marquardt on the whole graph; 'isam2-batch': one iSAM2 update with every factor, then
    extra updates until converged; 'isam2-incremental': one iSAM2 update per frame (the paper's online mode),
    then polished like isam2-batch; 'isam2-fixed-lag': iSAM2 updates every isam2_lag_update_frames frames,
    marginalising what no factor has needed for isam2_lag_frames frames (:mod:`stages.refine.solvers.
    isam2_fixed_lag`). The first three reach the same optimum, the fixed-lag one a cost slightly above it
    (the lag's docstring); lm is the default because it is as fast as isam2-batch and, with isam2-fixed-lag,
    within 2 GB at paper scale (bench/refine.py --paper-graph: lm 15 s / 0.8 GB, isam2-batch 14 s / 6.9 GB,
    isam2-incremental 118 s / 10.8 GB; a full iSAM2 keeps a dense separator factor per clique)"""
    reprojection_sigma_px: float = Field(10.0, gt=0)
    """standard deviation of a projection factor (Table 2: 10 px) [px]"""
    robust_reprojection: bool = True
    """Huber loss on projection factors (Table A2: --robust-reproj=True)"""
    huber_k: float = Field(1.345, gt=0)
    """Huber threshold of projection factors, in standard deviations (Table 2: 1.345) [sigma]"""
    warm_start: bool = True
    """every solve after the first starts where the solve before it left the poses and landmarks (a new
    landmark at its prior point); False: each starts from the fused poses and the prior points, as the
    first does. The optimum is the same; the re-solves need fewer iterations"""
    observations: Literal["all", "inliers"] = "all"
    """observations that become projection factors: every observation of an accepted landmark (the paper's
    refinement gates at 100,000 px, Table A2, i.e. keeps all and relies on the Huber loss: with fused-pose
    errors of a few degrees many true observations lie outside the 10 px triangulation gate), or only the
    triangulation's RANSAC inliers"""
    between_translation_sigma_m: float = Field(0.01, gt=0)
    """translation sigma of the between factor of consecutive frames (Table 2: 0.01 m); a gap of g frame
    ids (frames without a pose) widens it by sqrt(g) [m]. GTSAM measures it in the first pose's camera frame,
    so a sigma tighter than the fused displacement's real error turns the refined rotations after the fused
    positions' drift; the twins' run files use the error measured on the calibration twin, 3 cm per frame
    (``python -m bench.refine_rotation calib`` prints its growth over 1-120 frames)"""
    between_rotation_sigma_deg: float = Field(0.3, gt=0)
    """rotation sigma of the between factor of consecutive frames (Table 2: 0.3 deg), widened likewise [deg]"""
    enu_translation_sigma_m: float = Field(0.5, gt=0)
    """translation sigma of the per-pose ENU prior (Table 2: 0.50 m): every prior's with ``gnss.weighting:
    fixed``, and that of a prior whose fixes reported no covariance otherwise [m]"""
    enu_rotation_sigma_deg: float = Field(180.0, gt=0)
    """rotation sigma of the per-pose ENU prior (Table 2: 180 deg, i.e. translation only) [deg]"""
    gnss: GnssPriorsConfig = GnssPriorsConfig()
    """how each ENU prior is weighted by its fix's status and reported covariance, and the robust loss on
    the priors (:mod:`stages.refine.gnss`)"""
    first_pose_translation_sigma_m: float = Field(1e-4, gt=0)
    """translation sigma of the gauge prior on the first pose (Table 2: 1e-4 m) [m]"""
    first_pose_rotation_sigma_deg: float = Field(1e-3, gt=0)
    """rotation sigma of the gauge prior on the first pose (Table 2: 1e-3 deg) [deg]"""
    landmark_prior_sigma_m: float = Field(0.05, gt=0)
    """sigma of the prior holding each landmark near its DLT point (Table 2: 0.05 m) [m]. The DLT points are
    triangulated through the fused poses, so this prior also holds the map to the fused drift against the
    0.5 m ENU priors; on the twin's demo 1.0 m lowered pose APE from 0.26 to 0.11 m (bench/refine.py --demo)"""
    ordering: Literal["colamd", "metis", "landmarks-first"] = "colamd"
    """elimination ordering of the lm solver: GTSAM's COLAMD or METIS, or every landmark before any pose
    (the Schur order of classic bundle adjustment). At paper scale (bench/refine.py --variants) METIS
    matched COLAMD within the noise of a shared machine, and landmarks-first was about 2x slower: with ~36
    landmarks per frame and more poses than landmarks it fills the reduced camera system over each track's
    ~40 poses"""
    linear_solver: Literal["multifrontal-cholesky", "multifrontal-qr", "sequential-cholesky"] = \
        "multifrontal-cholesky"
    """sparse linear solver of the lm solver; iSAM2 always eliminates multifrontally (Cholesky). At paper
    scale sequential Cholesky was 1.4x and multifrontal QR 14x slower (6.5 GB) than multifrontal Cholesky"""
    max_iterations: int = Field(100, ge=1)
    """largest number of LM iterations, or of extra iSAM2 updates after the last new factors [iterations]"""
    relative_error_tol: float = Field(1e-5, gt=0)
    """converged when an iteration lowers the total error by less than this fraction [1]"""
    isam2_relinearize_threshold: float = Field(0.001, gt=0)
    """iSAM2 relinearises a variable whose tangent-space update exceeds this [rad or m]; it bounds how close
    the extra updates get to the optimum (0.01 stopped 4e-4 short in relative error on a small world,
    0.001 within 1e-7; GTSAM's default 0.1)"""
    isam2_relinearize_skip: int = Field(1, ge=1)
    """iSAM2 checks for relinearisation every this many updates [updates]"""
    isam2_online_relinearize_threshold: float = Field(0.1, gt=0)
    """relinearisation threshold of isam2-incremental's per-frame pass (GTSAM's default); a tight one
    re-eliminates most of the tree at every frame (0.001: 643 s for the demo's 2,286 frames, 0.1: 96 s).
    The pass's estimate is then polished by a batch iSAM2 with isam2_relinearize_threshold [rad or m]"""
    isam2_online_relinearize_skip: int = Field(10, ge=1)
    """isam2-incremental's per-frame pass checks for relinearisation every this many frames (GTSAM's
    default) [updates]"""
    isam2_lag_frames: int = Field(600, ge=1)
    """isam2-fixed-lag: a variable is marginalised (its estimate final) once this many frames have passed
    since the last factor that needs it arrived (20 s at 30 fps). On the quarter-scale paper graph
    (bench/refine.py --scale 0.25 --paper-graph) 300 / 450 / 600 frames ended 0.12 % / 0.01 % / 3e-6 above
    LM's optimum; at paper scale 600 frames ended 1.46 % above it (0.82 GB peak) and 1500 frames still 1.25 %
    (1.39 GB), so there the gap is not the lag's alone (issue 18; the module's docstring) [frames]"""
    isam2_lag_update_frames: int = Field(60, ge=1)
    """isam2-fixed-lag: the factors of this many frames go into one update (1: the paper's per-frame
    online mode). Each update re-eliminates most of the window, so fewer updates are cheaper: on the
    quarter-scale paper graph 10 / 30 / 60 / 120 frames took 30 / 11 / 9 / 7 s of CPU (LM 4 s) at the
    same cost [frames]"""
    isam2_lag_relinearize_threshold: float = Field(0.001, gt=0)
    """isam2-fixed-lag: relinearisation threshold of the window [rad or m]; 0.01 ended 1e-4 above LM's cost
    on the quarter-scale paper graph, 0.001 and 0.0001 within 3e-6"""
    isam2_lag_relinearize_skip: int = Field(1, ge=1)
    """isam2-fixed-lag: the window checks for relinearisation every this many updates [updates]"""
    worst_frames: int = Field(10, ge=0)
    """frames listed in the report with the largest median reprojection error after refinement [frames]"""
    association: DuplicatesConfig = DuplicatesConfig()
    """merging landmarks that are one apple after the solve, then solving again"""
    imu: ImuConfig = ImuConfig()
    """the gyro and the AHRS's roll/pitch as factors (:class:`ImuConfig`)"""
    truth_match_radius_m: float = Field(0.25, gt=0)
    """evaluation: a landmark matches a true apple (one-to-one) only within this distance [m]"""
    truth_max_offset_m: float = Field(5.0, gt=0)
    """evaluation: when no georef origin is given, truth and run are assumed to share the ENU frame; if the
    median distance between fused and true camera centres exceeds this, the frames differ and the evaluation
    is skipped with that reason [m]"""
    truth_min_frames: int = Field(5, ge=1)
    """evaluation: true apples visible in at least this many frames are the count to compare with [frames]"""
