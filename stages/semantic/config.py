"""Configuration of the semantic stage: the LiDAR map, the extrinsic, the 2D evidence, the fusion and its outputs."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from stages.common.ground import CsfConfig
from stages.config import StageConfig


class MapConfig(StageConfig):
    """How scans become the LiDAR map (:mod:`stages.common.lidarmap`)."""

    voxel_m: float = Field(0.02, gt=0)
    """voxel side of the map [m]: 2 cm keeps a 7-9 cm apple as several points (the paper's clusters need 30)"""
    max_range_m: float = Field(6.0, gt=0)
    """returns farther than this from the LiDAR are left out [m]: the camera labels nothing beyond ~5 m, and far
    ground returns are most of a spinning LiDAR's points"""
    ground_voxel_m: float = Field(0.05, gt=0)
    """ground points are kept one per cube of this side [m]: the ground needs no 2 cm detail, and it is most of
    the returns"""
    max_pose_gap_ns: int = Field(200_000_000, gt=0)
    """a scan needs refined poses at most this far apart around its stamp [ns]"""
    sor_neighbours: int = Field(20, ge=1)
    """statistical outlier removal: neighbours per point [-] (Open3D's customary 20)"""
    sor_std_ratio: float = Field(2.0, gt=0)
    """statistical outlier removal: standard deviations above the mean neighbour distance [-]"""


class ExtrinsicConfig(StageConfig):
    """The camera-LiDAR extrinsic ``T_camera_lidar``: LiDAR points into the camera's optical frame."""

    translation_m: tuple[float, float, float]
    """the LiDAR origin in the camera optical frame (x right, y down, z forward) [m]"""
    rotation_quat_xyzw: tuple[float, float, float, float]
    """rotation of the LiDAR axes in the camera optical frame, quaternion (x, y, z, w) [-]"""


class ColorSegmenterConfig(StageConfig):
    """The weights-free colour/texture segmenter: per-pixel fruit / wood / leaf / background from chromaticity.

    Chosen on the twin's own colours (sim/appearance.py) and the tiny twin (seed 1001), not on the demo: redness
    ``q = (R - G) / (R + G + 1)`` separates red fruit from brown bark and soil; green dominance separates
    leaves; blue dominance and brightness mark sky. Pixel values are 8-bit sRGB after a box blur.
    """

    blur_px: int = Field(3, ge=1)
    """side of the box blur before classifying [px] (JPEG blocking noise)"""
    fruit_redness: float = Field(0.30, gt=0)
    """redness q above which a pixel is fruit [-]"""
    leaf_green: float = Field(0.02, ge=0)
    """green minus max(red, blue), over the channel sum, above which a pixel is leaf [-]"""
    sky_blue: float = Field(0.0, ge=-1)
    """blue minus max(red, green), over the channel sum, above which a pixel is background (sky) [-]"""
    dark_value: int = Field(18, ge=0)
    """pixels whose brightest channel is below this are background (too dark to tell) [0-255]"""
    texture_px: int = Field(5, ge=3)
    """window of the local contrast (texture) that tells leaf clutter from smooth bark [px]"""
    wood_max_texture: float = Field(14.0, gt=0)
    """brown pixels whose local grey standard deviation exceeds this are leaf shadow, not bark [0-255]"""
    confidence_gain: float = Field(12.0, gt=0)
    """slope of the confidence in the margin past each threshold: conf = 0.5 + 0.5 tanh(gain * margin) [-]"""


class OnnxSegmenterConfig(StageConfig):
    """A user-supplied ONNX segmentation model (nothing is shipped or downloaded; same loading rules as the
    ONNX detector: OpenCV DNN or onnxruntime, a missing file is an error naming the path)."""

    model_path: str | None = None
    """path of the .onnx file (required when semantic.segmenter.backend is 'onnx')"""
    runtime: Literal["opencv", "onnxruntime"] = "opencv"
    """inference engine"""
    input_size: tuple[int, int] = (512, 512)
    """network input width, height [px]: the frame is resized to it"""
    class_map: tuple[int, ...] = (0, 1, 2, 3)
    """for each model output channel, the class it scores: 0 background, 1 wood, 2 leaf, 3 fruit"""
    threads: int = Field(1, ge=1)
    """intra-op threads per task"""


class SegmenterConfig(StageConfig):
    """Which per-pixel segmenter gives the 2D masks."""

    backend: Literal["color", "onnx"] = "color"
    """``color`` (weights-free, default) or ``onnx`` (a user model)"""
    color: ColorSegmenterConfig = ColorSegmenterConfig()
    """parameters of the colour/texture segmenter"""
    onnx: OnnxSegmenterConfig = OnnxSegmenterConfig()
    """parameters of the ONNX segmenter"""


class FusionConfig(StageConfig):
    """Projection and Bayesian log-odds fusion (paper 004 Eq. 5-12)."""

    min_confidence: float = Field(0.55, gt=0, lt=1)
    """lower clamp of a detection or pixel confidence before its log-odds [-] (paper: 0.55)"""
    max_confidence: float = Field(0.95, gt=0, lt=1)
    """upper clamp [-] (paper: 0.95)"""
    max_depth_m: float = Field(3.5, gt=0)
    """points deeper than this in a frame get no evidence from it [m] (the paper treats distant objects as
    background): the row the camera faces, not the next one seen through its gaps (rows 3.5 m apart)"""
    depth_check: bool = True
    """per-frame z-buffer: a point farther than the nearest point on its z-buffer cell by more than
    depth_tolerance_m is hidden and gets no evidence"""
    zbuffer_cell_px: int = Field(6, ge=1)
    """z-buffer cell side [px]: LiDAR points are sparser than pixels, so occluders are gathered per cell"""
    depth_tolerance_m: float = Field(0.08, gt=0)
    """a point within this of its cell's nearest depth is visible [m] (about an apple's diameter)"""
    box_constraint: bool = True
    """the 3D box of each detection (Eq. 7-10) gates its fruit evidence"""
    box_centre_fraction: float = Field(0.5, gt=0, le=1)
    """the box's central region whose median point depth is Z_center, as a fraction of its width and height [-]"""
    box_mask: Literal["fruit_pixels", "box"] = "fruit_pixels"
    """which pixels of a detection box carry its fruit evidence: those the segmenter calls fruit (the paper's
    box-prompted mask) or the whole box, left to the 3D box constraint to cut to the fruit"""
    box_excludes_pixels: bool = True
    """a point that gets a detection's fruit evidence in a frame gets no wood/leaf pixel evidence from that frame
    (the paper labels a point from the one mask it falls in); False: both add up"""
    pixel_fruit: bool = False
    """pixels the segmenter calls fruit add fruit evidence like wood and leaf pixels do, also outside the
    detection boxes (apples the detector missed); False: fruit evidence comes from the boxes only (the paper)"""
    min_box_depth_m: float = Field(0.5, gt=0)
    """D3D = max(W3D, this) [m] (paper Eq. 8: 0.5 m)"""
    frame_stride: int = Field(1, ge=1)
    """fuse every this many frames [-] (1: all, as the paper); consecutive frames of a slow drive see nearly
    the same points"""
    row_groups_per_task: int = Field(2, ge=1)
    """frame row groups per partition (one Dask task each; ingest writes 64 frames per group); the partition
    sums add up exactly (integer log-odds)"""
    logodds_quantum: float = Field(2.0 ** -16, gt=0)
    """log-odds are summed as integers of this size [-] so that sums do not depend on order or partitioning"""


class GridConfig(StageConfig):
    """Multi-scale column-grid refinement (Eq. 13)."""

    enabled: bool = True
    """run the column-grid refinement"""
    resolutions_m: tuple[float, ...] = (1.0, 0.5, 0.2)
    """column sizes, coarse to fine [m] (paper: 1.0, 0.5, 0.2)"""
    gamma: float = Field(0.9, gt=0.5, le=1)
    """dominance threshold: a cell whose most common class has at least this share is relabelled [-]"""
    relabel: Literal["all", "unlabelled"] = "all"
    """``all``: every point of a dominated cell takes the dominant class (the paper); ``unlabelled``: only points
    without camera evidence do"""


class SmoothConfig(StageConfig):
    """KNN boundary smoothing (Eq. 14)."""

    enabled: bool = True
    """run the KNN boundary smoothing"""
    k: int = Field(10, ge=2)
    """neighbours per point [-]"""
    majority: float = Field(0.6, gt=0.5, le=1)
    """a boundary point takes its neighbours' majority class only above this share [-] (paper: 60 %)"""
    threads: int = Field(2, ge=1)
    """threads of the neighbour search [-] (each query is exact and independent: the labels do not depend on it)"""


class CompletionConfig(StageConfig):
    """Labels for the map points no camera labelled (:mod:`stages.semantic.completion`): not in the paper, which
    leaves them unlabelled, so off by default."""

    enabled: bool = False
    """fill the points still unlabelled after the column grid (height-band prior, trunk zone, ground band)"""
    trunk_height_m: float | None = Field(None, gt=0)
    """points lower than this above the ground that are not fruit become wood [m] (the clear trunk below the
    first branches); None: no trunk zone"""
    ground_height_m: float | None = Field(None, gt=0)
    """non-fruit points lower than this above the local ground become ground [m] (what the cloth filter
    bridged over); None: the CSF's ground only"""
    leader_radius_m: float | None = Field(None, gt=0)
    """non-fruit points closer than this in XY to a trunk found in the map become wood, at every height [m]: a
    trellised tree's central leader stands over its trunk, and the camera, which sees it through the leaves,
    calls it leaf; None: no leader zone"""
    height_bin_m: float = Field(0.2, gt=0)
    """height band of the class prior above the ground [m]"""
    min_band_points: int = Field(50, ge=1)
    """a band with fewer camera-labelled points uses the whole map's prior [-]"""


class ReflectanceConfig(StageConfig):
    """Intensity bands of the classes (:mod:`stages.semantic.reflectance`), in the LiDAR's intensity unit."""

    enabled: bool = False
    """relabel the points whose return intensity lies outside their class's band (not in the paper: off)"""
    wood: tuple[float, float] = (0.0, 65536.0)
    """intensities ``[low, high)`` of bark returns [sensor intensity unit]"""
    leaf: tuple[float, float] = (0.0, 65536.0)
    """intensities ``[low, high)`` of leaf returns [sensor intensity unit]"""
    fruit: tuple[float, float] = (0.0, 65536.0)
    """intensities ``[low, high)`` of fruit returns [sensor intensity unit]"""
    ground: tuple[float, float] = (0.0, 0.0)
    """intensities ``[low, high)`` of soil returns [sensor intensity unit]: a wood point lower than
    ``ground_max_height_m`` in this band is ground (what the cloth filter left above it); empty: none"""
    ground_max_height_m: float = Field(0.0, ge=0)
    """height above the local ground under which the ground band applies [m]"""
    prefer: tuple[Literal["wood", "leaf", "fruit"], ...] | None = None
    """the order in which a point outside its own band takes the classes its intensity allows (where two bands
    overlap); unset: the map's most common class first. A fixed order keeps the choice from flipping when the
    camera labels more fruit than wood (with better poses the projection finds more fruit: on calib the map's
    order turned fruit before wood and sent the upper half of the bark band to fruit, wood IoU 85 -> 55 %)"""

    @model_validator(mode="after")
    def _distinct(self) -> ReflectanceConfig:
        if self.prefer is not None and len(set(self.prefer)) != len(self.prefer):
            raise ValueError(f"reflectance.prefer names a class twice: {list(self.prefer)}")
        return self


class ClusterConfig(StageConfig):
    """Fruit clusters: DBSCAN on fruit points (paper 004 §3.3)."""

    eps_m: float = Field(0.05, gt=0)
    """DBSCAN neighbourhood radius [m]"""
    min_points: int = Field(30, ge=1)
    """least points of a cluster [-] (paper: 30)"""
    min_radius_m: float = Field(0.03, gt=0)
    """least cluster radius (half the largest extent) [m] (paper: 0.03)"""
    max_radius_m: float = Field(0.08, gt=0)
    """largest cluster radius [m] (paper: 0.08)"""
    centre_offset_m: float = Field(0.0, ge=0)
    """a cluster's centre is moved this far from its points' centroid, horizontally away from the nearest point of
    the drive [m]: the LiDAR sees the near face of a fruit only, whose centroid lies about half a radius in front
    of the fruit's centre (a uniformly sampled hemisphere: r / 2); 0: the centroid (the paper)"""


class CanopyConfig(StageConfig):
    """Per-tree canopy metrics from the labelled map."""

    voxel_m: float = Field(0.10, gt=0)
    """voxel side of the canopy volume [m]"""
    height_percentile: float = Field(99.9, gt=50, le=100)
    """a tree's canopy height is this percentile of its points' heights above the ground [%]: the top is sparse
    (a few hundred of a tree's ~20 000 points lie in its last 20 cm), so the 99th percentile stood ~20 cm low and
    the maximum ~5 cm high on the tuning twin (seed 1001)"""
    width_percentile: float = Field(99.5, gt=50, le=100)
    """a tree's canopy width is the spread between this percentile and its complement of its points' across-row
    offsets [%] (99.5: 0.5 to 99.5; 98-2 stood ~10 cm narrow on the tuning twin)"""
    tree_radius_m: float = Field(0.6, gt=0)
    """canopy points within this along-row distance of a tree's trunk belong to it [m] (half the ~1 m spacing
    plus overlap is cut at the midpoint between trunks)"""


class OccupancyConfig(StageConfig):
    """The 2D occupancy grid for motion planning."""

    cell_m: float = Field(0.10, gt=0)
    """grid cell side [m]"""
    min_height_m: float = Field(0.15, ge=0)
    """obstacles start this high above the local ground [m]"""
    max_height_m: float = Field(2.5, gt=0)
    """and end this high [m] (a robot passes under nothing taller)"""
    min_points: int = Field(2, ge=1)
    """a cell with at least this many obstacle points is occupied [-]"""


class SemanticConfig(StageConfig):
    """Semantic LiDAR map: LiDAR scans + refined poses + 2D evidence -> labelled map, fruit clusters, canopy,
    occupancy (paper 004 §2.2)."""

    map: MapConfig = MapConfig()
    """the LiDAR map build"""
    ground: CsfConfig = CsfConfig()
    """ground removal by the Cloth Simulation Filter"""
    baseline_plane_distance_m: float = Field(0.15, gt=0)
    """the single-plane ground baseline reported beside CSF: points within this of the RANSAC plane [m]"""
    extrinsic: ExtrinsicConfig | None = None
    """T_camera_lidar when the bag has no /tf_static (the bag's transform wins when both exist)"""
    extrinsic_file: str | None = None
    """a YAML file with translation_m and rotation_quat_xyzw (what `orchard calibrate-extrinsic` writes);
    relative to the run's raw folder unless absolute"""
    segmenter: SegmenterConfig = SegmenterConfig()
    """the per-pixel 2D evidence"""
    fusion: FusionConfig = FusionConfig()
    """projection and log-odds fusion"""
    grid: GridConfig = GridConfig()
    """multi-scale column-grid refinement"""
    completion: CompletionConfig = CompletionConfig()
    """labels for the points no camera labelled, after the grid and before the smoothing"""
    reflectance: ReflectanceConfig = ReflectanceConfig()
    """the LiDAR intensity's class bands, after the completion and before the smoothing"""
    smooth: SmoothConfig = SmoothConfig()
    """KNN boundary smoothing"""
    clusters: ClusterConfig = ClusterConfig()
    """fruit clusters by DBSCAN"""
    canopy: CanopyConfig = CanopyConfig()
    """per-tree canopy metrics"""
    occupancy: OccupancyConfig = OccupancyConfig()
    """the 2D occupancy grid"""
    ablation: bool = True
    """also label the map with the fusion's steps switched off one by one (projection only, + depth check,
    + 3D box, + grid), kept as columns of semantic_points for the report's ablation table"""
