"""Parameters of the synthetic twin: orchard, traversal, rig, sensors and their noise models.

Every model is frozen and rejects unknown keys. Defaults follow the paper's site
(Vacaria, Brazil; palmette Fuji rows 3.5 m apart, trees 1 m apart, ~5 km/h,
camera ~30 fps, GNSS 5 Hz, LiDAR 10 Hz); presets (``sim.presets``) change the
size of the block and the sensor resolutions.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

REFERENCE_DIAMETER_M = 0.080
"""diameter of the paper's reference fruit [m]"""
REFERENCE_MASS_KG = 0.200
"""mass of the paper's reference fruit [kg]"""


def _reference_density() -> float:
    r = REFERENCE_DIAMETER_M / 2
    return REFERENCE_MASS_KG / (4.0 / 3.0 * math.pi * r ** 3)


class SimModel(BaseModel):
    """Base of the simulator's parameter groups: frozen, unknown keys are errors."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class SiteParams(SimModel):
    """Where and when: the geodetic origin of the ENU frame, the start time and the ground shape."""

    latitude_deg: float = -28.51
    """latitude of the ENU origin (Vacaria, Brazil) [deg]"""
    longitude_deg: float = -50.88
    """longitude of the ENU origin [deg]"""
    altitude_m: float = 960.0
    """ellipsoidal height of the ENU origin [m]"""
    start_time_ns: int = 1_741_975_200_000_000_000
    """stamp of the first sample: 2025-03-14 18:00 UTC, mid-afternoon local time [ns since the Unix epoch]"""
    slope: tuple[float, float] = (0.012, -0.007)
    """mean ground gradient d(up)/d(east), d(up)/d(north) [m/m]"""
    undulation_m: float = 0.12
    """amplitude of the gentle ground undulation on top of the slope [m]"""
    undulation_wavelength_m: float = 22.0
    """wavelength of the undulation [m]"""


class OrchardParams(SimModel):
    """The block: palmette rows of Fuji trees alternating with harvested pollinator rows."""

    fruit_rows: int = Field(4, ge=1)
    """fruit (Fuji) rows; each sits between two near-empty rows, so the block has 2 * fruit_rows + 1 rows"""
    trees_per_row: int = Field(14, ge=2)
    """trees in every row"""
    row_spacing_m: float = 3.5
    """distance between neighbouring row centre lines [m]"""
    tree_spacing_m: float = 1.0
    """distance between neighbouring trees in a row [m]"""
    row_azimuth_deg: float = 12.0
    """bearing of the row direction (row 1 tree 0 towards its last tree), clockwise from north [deg]"""
    canopy_bottom_m: float = 0.5
    """lowest foliage above the ground [m]"""
    canopy_top_m: float = 3.0
    """canopy top above the ground [m]"""
    thickness_range_m: tuple[float, float] = (0.6, 0.8)
    """canopy thickness across the row at mid height, drawn per row from this range [m]"""
    leaves_per_tree: int = Field(4000, ge=0)
    """leaves of a nominal tree (each a flat kite-shaped blade of ~25 cm^2, so ~10 m^2 per tree: a leaf area
    index of ~2.9 over the 3.5 m x 1 m a tree occupies) [count]. With the wall this dense most fruit is seen
    from one side of the row only, as the paper reports for its palmettes (sec. 5.9); at 2400 leaves 65 % of
    the labelled apples were seen in >= 5 frames from both sides, at 4000 36 %"""
    leaf_length_m: float = 0.09
    """mean leaf blade length, tip to base [m]"""
    leaf_width_m: float = 0.055
    """mean leaf blade width [m]"""
    dense_row_leaf_factor: float = 1.5
    """leaf density multiplier of the last fruit row, trained denser as in the paper's last row [-]"""
    empty_row_leaf_factor: float = 0.85
    """leaf density multiplier of the pollinator rows [-]"""
    scaffold_tiers: int = 5
    """tiers of scaffold branches trained along the row (one each way per tier) [count]"""
    laterals_per_tree: int = 16
    """fruiting laterals growing out of the row plane per tree [count]"""
    trunk_base_diameter_m: float = 0.094
    """largest trunk diameter at the ground, drawn per tree from 80-100 % of it (branch paper: 6-94 mm) [m]"""
    leader_top_diameter_m: float = 0.025
    """leader diameter at the canopy top [m]"""
    scaffold_diameter_m: tuple[float, float] = (0.022, 0.050)
    """scaffold diameter range at the base [m]"""
    lateral_diameter_m: tuple[float, float] = (0.006, 0.018)
    """fruiting lateral diameter range at the base [m]"""
    apples_per_tree: float = 35.0
    """mean apples per fruit-row tree [count]"""
    load_cv: float = 0.35
    """coefficient of variation of the per-tree load (log-normal, smooth along the row plus per tree) [-]"""
    gap_trees: int = 2
    """length of a run of fruitless trees placed in the last fruit row (the paper's two-tree gap) [trees]"""
    fruitless_tree_probability: float = 0.03
    """chance that any other fruit-row tree bears no fruit [-]"""
    empty_row_apples_per_tree: float = 0.2
    """mean leftover apples per pollinator-row tree (harvested before the scan) [count]"""
    cluster_size_mean: float = 2.0
    """mean apples per cluster (spur), at least one [count]"""
    apple_diameter_mean_m: float = REFERENCE_DIAMETER_M
    """mean Fuji diameter [m]"""
    apple_diameter_sd_m: float = 0.007
    """standard deviation of the diameter [m]"""
    apple_diameter_range_m: tuple[float, float] = (0.060, 0.100)
    """diameters are clipped to this range [m]"""
    apple_density_kg_m3: float = Field(default_factory=_reference_density)
    """mean flesh density: the paper's reference fruit, 200 g at 80 mm, gives about 746 kg/m^3 [kg/m^3]"""
    apple_density_sd_kg_m3: float = 25.0
    """standard deviation of the density between apples [kg/m^3]"""


class TraversalParams(SimModel):
    """One continuous drive: every corridor next to a fruit row once, serpentine with headland U-turns."""

    speed_m_s: float = 5.0 / 3.6
    """speed along the corridors (5 km/h) [m/s]"""
    turn_speed_m_s: float = 1.0
    """speed in the headland U-turns [m/s]"""
    headland_m: float = 2.0
    """straight run beyond the first/last tree before a turn, so the row ends leave the view [m]"""
    lead_in_m: float = 3.0
    """straight run before the first corridor and after the last [m]"""
    camera_to_row_m: float = 1.85
    """horizontal distance from the camera to the centre plane of the scanned row [m]"""
    lateral_wander_m: float = 0.05
    """standard deviation of the driver's lateral wander about the corridor line [m]"""
    wander_wavelength_m: tuple[float, float] = (10.0, 40.0)
    """wavelength range of that wander [m]"""
    vibration_deg: tuple[float, float, float] = (0.3, 0.25, 0.12)
    """standard deviation of the mast's roll, pitch, yaw vibration [deg]"""
    vibration_period_s: tuple[float, float] = (0.5, 3.0)
    """period range of the vibration [s]"""
    bounce_m: float = 0.004
    """standard deviation of the vertical bounce [m]"""
    max_duration_s: float | None = None
    """stop the recording after this long (partial runs for benchmarks); None: the whole traversal [s]"""


class RigParams(SimModel):
    """Sensor placement on the vehicle (vehicle frame: x forward, y left, z up, origin on the ground)."""

    camera_position_m: tuple[float, float, float] = (0.0, 0.15, 1.75)
    """camera centre in the vehicle frame [m]"""
    camera_pitch_deg: float = 3.0
    """camera tilt above the horizontal; the camera looks left (+y), across the corridor [deg]"""
    lidar_position_m: tuple[float, float, float] = (0.25, 0.0, 1.9)
    """LiDAR origin in the vehicle frame [m]"""
    lidar_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """LiDAR roll, pitch, yaw relative to the vehicle axes [deg]"""
    lever_arm_m: tuple[float, float, float] = (0.05, -0.55, -0.30)
    """GNSS antenna in the camera optical frame (x right, y down, z forward) [m]"""


class CameraParams(SimModel):
    """The left rectified camera: pinhole, global shutter, JPEG output."""

    width_px: int = Field(640, ge=16)
    """image width [px]"""
    height_px: int = Field(400, ge=16)
    """image height [px]"""
    hfov_deg: float = 90.0
    """horizontal field of view; fx = fy = width / 2 / tan(hfov / 2) [deg]"""
    principal_offset: tuple[float, float] = (0.004, -0.003)
    """principal point offset from the image centre, as a fraction of the width and the height [-]"""
    fps: float = Field(30.0, gt=0)
    """frame rate [1/s]"""
    exposure_s: float = 0.004
    """exposure time, which sets the motion blur length [s]"""
    jpeg_quality: int = Field(90, ge=10, le=100)
    """JPEG quality of the CompressedImage messages [-]"""
    noise_dn: float = 1.8
    """standard deviation of the sensor noise added before encoding [8-bit digital numbers]"""
    info_every: int = Field(1, ge=1)
    """write CameraInfo with every n-th image (always with the first) [frames]"""


class LidarParams(SimModel):
    """A spinning multi-beam LiDAR, ray cast against the same scene as the camera."""

    rate_hz: float = 10.0
    """scan rate [1/s]"""
    channels: int = 16
    """beams [count]"""
    elevation_deg: tuple[float, float] = (-30.0, 15.0)
    """lowest and highest beam elevation [deg]"""
    azimuth_samples: int = 512
    """firings per revolution [count]"""
    min_range_m: float = 0.4
    """returns closer than this are dropped [m]"""
    max_range_m: float = 40.0
    """returns further than this are dropped [m]"""
    range_noise_m: float = 0.015
    """standard deviation of the range noise [m]"""
    dropout: float = 0.04
    """chance that a return is lost [-]"""
    leaf_dropout: float = 0.12
    """extra chance that a return from a leaf is lost (edge hits, low reflectance) [-]"""


class GnssParams(SimModel):
    """RTK GNSS fixes with multipath episodes under canopy and short dropouts."""

    rate_hz: float = 5.0
    """fix rate [1/s]"""
    rtk_sigma_m: tuple[float, float] = (0.012, 0.025)
    """RTK noise standard deviation, horizontal and vertical [m]"""
    rtk_walk_m: float = 0.008
    """standard deviation of the slowly wandering RTK error [m]"""
    degraded_per_min: float = 0.8
    """degraded (multipath) episodes per minute [1/min]"""
    degraded_duration_s: tuple[float, float] = (4.0, 14.0)
    """duration range of a degraded episode [s]"""
    degraded_bias_m: float = 0.35
    """standard deviation of the horizontal multipath bias during an episode [m]"""
    degraded_sigma_m: float = 0.10
    """extra white noise during an episode [m]"""
    degraded_status: int = 0
    """NavSatStatus.status written during an episode (0 plain fix; RTK fixes are 2)"""
    reported_sigma_m: tuple[float, float] = (0.02, 0.04)
    """standard deviation the receiver reports for RTK fixes (covariance type 2), horizontal and vertical [m]"""
    degraded_reported_sigma_m: tuple[float, float] = (0.5, 0.9)
    """reported standard deviation during an episode [m]"""
    dropouts_per_min: float = 0.5
    """dropouts (no messages) per minute [1/min]"""
    dropout_duration_s: tuple[float, float] = (1.0, 3.5)
    """duration range of a dropout [s]"""


class ImuParams(SimModel):
    """The camera's IMU: angular rate and specific force of the true motion plus bias and noise."""

    rate_hz: float = 200.0
    """sample rate [1/s]"""
    gyro_noise_rad_s: float = 0.0025
    """white noise standard deviation per sample [rad/s]"""
    gyro_bias_rad_s: float = 0.0015
    """standard deviation of the constant gyro bias per axis [rad/s]"""
    accel_noise_m_s2: float = 0.03
    """white noise standard deviation per sample [m/s^2]"""
    accel_bias_m_s2: float = 0.04
    """standard deviation of the constant accelerometer bias per axis [m/s^2]"""
    orientation_error_deg: tuple[float, float] = (0.3, 1.5)
    """standard deviation of the slowly varying error of the orientation output, roll/pitch and yaw [deg]"""


class FusedPoseParams(SimModel):
    """Corruption of the true camera poses into GNSS-VIO fusion output.

    The error is a slow drift (tens of cm, a few degrees) plus a faster jitter,
    both grown in and after turns, applied in the world frame:
    ``p_fused = p + dp(t)``, ``R_fused = R(dtheta(t)) @ R``.
    """

    drift_m: tuple[float, float, float] = (0.11, 0.11, 0.04)
    """standard deviation of the drifting translation error east, north, up [m]"""
    drift_deg: tuple[float, float, float] = (0.8, 0.8, 1.6)
    """standard deviation of the drifting rotation error about east, north, up (heading) [deg]"""
    drift_period_s: tuple[float, float] = (8.0, 90.0)
    """period range of the drift [s]"""
    jitter_m: float = 0.02
    """standard deviation of the translation jitter per axis [m]"""
    jitter_deg: float = 0.35
    """standard deviation of the rotation jitter per axis [deg]"""
    jitter_period_s: tuple[float, float] = (0.3, 3.0)
    """period range of the jitter [s]"""
    turn_gain: float = 1.2
    """error multiplier grows by this much at the full turn rate (1 + gain * turn activity) [-]"""
    turn_rate_deg_s: float = 30.0
    """yaw rate counted as full turn activity [deg/s]"""
    turn_memory_s: float = 6.0
    """time constant with which the turn activity decays after a turn [s]"""


class VioParams(SimModel):
    """Raw visual-inertial odometry: its own gravity-aligned odom frame, drifting without GNSS."""

    yaw_drift_deg_min: float = 3.0
    """heading drift rate [deg/min]"""
    yaw_walk_deg: float = 0.1
    """heading random walk [deg/sqrt(s)]"""
    scale_error: float = 0.015
    """relative error of the travelled distance [-]"""
    position_walk_m: float = 0.01
    """position random walk per axis [m/sqrt(s)]"""
    tilt_error_deg: float = 0.3
    """standard deviation of the slowly varying roll/pitch error [deg]"""


class TruthParams(SimModel):
    """The annotation rule: which apple boxes count as labelled truth (what an annotator would box)."""

    min_visibility: float = 0.2
    """least visible fraction of the whole projected apple (occlusion and border truncation) [-]"""
    min_visible_px: int = 12
    """least visible pixels [px]"""
    min_box_side_px: float = 3.0
    """least width and height of the visible box [px]"""


class RecordingParams(SimModel):
    """Which recording of the block: its own random seed and its date relative to the orchard's first date.

    The orchard seed (``generate(..., seed=)``) fixes the trees, wood, leaves and fruit; this recording seed fixes
    the drive's wander and vibration and every sensor's noise. At the defaults (recording seed = orchard seed,
    day 0, forward drive) a recording is the one the plain seed has always produced, byte for byte. A later date
    of the same block (``days_after > 0``) keeps every apple's id: fruit has grown, some has dropped (and is
    gone from the truth), the canopy has lost leaves, the sun stands elsewhere.
    """

    seed: int | None = Field(None, ge=0)
    """recording seed: the drive (wander, vibration) and all sensor noise; None: the orchard seed"""
    days_after: float = Field(0.0, ge=0)
    """days between the orchard's first date and this recording; shifts the start time by as many days [days]"""
    growth_mm_per_day: float = Field(0.3, ge=0)
    """fruit diameter growth per day: Fuji fruit grows ~0.2-0.4 mm/day in the last weeks before harvest
    (diameter grows linearly, density is kept, so mass follows the volume) [mm/day]"""
    drop_per_day: float = Field(0.002, ge=0, le=1)
    """chance per day that an apple drops (pre-harvest drop, ~0.1-0.3 %/day in late season); a dropped apple
    has left the tree and the truth; an apple dropped by day d stays dropped on every later date [1/day]"""
    leaf_loss_per_day: float = Field(0.01, ge=0, le=1)
    """share of the remaining leaves lost per day (a sparser canopy on later dates; leaves kept on day d are
    a subset of those of every earlier date) [1/day]"""
    clock_shift_h: float = 0.0
    """start later in the day by this much (moves the sun beyond what the date alone does) [h]"""
    start_at_far_end: bool = False
    """drive the corridors in the opposite order: the drive starts at the block's other end (each corridor is
    still driven in its usual direction, so the camera sees the same row faces) [-]"""
    reverse_rows: bool = False
    """drive every corridor the other way (the LiDAR sees each corridor from the opposite heading; the camera,
    which looks left, then faces the other neighbouring row) [-]"""

    @property
    def start_shift_ns(self) -> int:
        """How much later than the site's start time the recording starts [ns]."""
        return int(round(self.days_after * 86_400e9 + self.clock_shift_h * 3_600e9))


class SimParams(SimModel):
    """Everything that defines one synthetic recording except the seed."""

    name: str = "custom"
    """preset name: names the bag file and is written to the truth"""
    site: SiteParams = SiteParams()
    """geodetic origin, start time, ground shape"""
    orchard: OrchardParams = OrchardParams()
    """rows, trees, leaves and fruit"""
    traversal: TraversalParams = TraversalParams()
    """the drive: speeds, turns, distance to the canopy, vibration"""
    rig: RigParams = RigParams()
    """sensor mounting and the GNSS lever arm"""
    camera: CameraParams = CameraParams()
    """image size, field of view, frame rate, exposure, encoding"""
    lidar: LidarParams = LidarParams()
    """beam pattern, range limits and noise"""
    gnss: GnssParams = GnssParams()
    """fix rate, RTK noise, degraded episodes, dropouts"""
    imu: ImuParams = ImuParams()
    """sample rate, biases and noise"""
    fused: FusedPoseParams = FusedPoseParams()
    """corruption of the fused GNSS-VIO poses"""
    vio: VioParams = VioParams()
    """drift of the raw VIO poses"""
    truth: TruthParams = TruthParams()
    """the annotation rule of the MOT truth"""
    recording: RecordingParams = RecordingParams()
    """the recording seed and date of this recording of the block (defaults: the orchard seed, day 0)"""

    def recording_seed(self, orchard_seed: int) -> int:
        """The seed of the drive and the sensor noise for a block generated from ``orchard_seed``."""
        return orchard_seed if self.recording.seed is None else self.recording.seed


BagFormat = Literal["ros1", "mcap", "sqlite3"]
"""ROS 1 ``.bag`` file, or a ROS 2 bag folder with MCAP or sqlite3 storage"""
