"""Configuration of the track stage: which tracker, its parameters, the motion prior and the partitioning."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from stages.config import StageConfig, require_ordered

TrackerName = Literal["points", "hungarian", "sort", "bytetrack", "cotracker3"]


class MotionPriorConfig(StageConfig):
    """Image motion predicted from the fused camera poses and each track's depth estimate."""

    mode: Literal["poses", "velocity", "none"] = "poses"
    """'poses': step each track's points and anchor by the relative camera pose at the track's depth;
    'velocity': by the track's image velocity; 'none': no step (zero flow guess, no anchor gate, lost
    tracks stay where they were last seen)"""
    initial_depth_m: float = Field(1.75, gt=0)
    """depth of a new track before its own observations triangulate it [m]: the camera-to-row distance,
    half the paper site's 3.5 m row spacing (the camera drives between two rows)"""
    min_parallax_deg: float = Field(1.2, gt=0, lt=90)
    """the running triangulation replaces the depth estimate once the track's viewing rays span at least
    this angle [deg] (the paper's minimum triangulation parallax)"""
    min_depth_m: float = Field(0.2, gt=0)
    """a triangulated depth closer than this is not trusted and the old depth kept [m] (nearer than the
    camera focuses; such a triangulation comes from noisy rays or a swinging apple)"""
    max_depth_m: float = Field(5.0, gt=0)
    """triangulated depths are clamped to at most this [m] (the paper's maximum camera-fruit distance)"""
    min_consensus_tracks: int = Field(3, ge=1)
    """a frame's pose error (and camera vibration) is measured from the offsets between the flow and the
    step over the followed tracks (see ``consensus``), and corrects every anchor, when at least this many
    tracks are followed (fewer: no correction) [tracks]"""
    coast_depth_error: tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]] = (0.1, 0.3)
    """relative error of a track's depth allowed for while it coasts, (depth triangulated from its own
    rays, initial depth) [1]: the anchor is uncertain along the image motion by the displacement that
    this error would have added up to since the last detection, and detections are matched within the
    match radius of that segment. 0.1: the running triangulation under fused poses with centimetre
    frame-to-frame jitter; 0.3: apples hang across the canopy's depth, not at the row distance (0, 0:
    the anchor is a point)"""
    consensus: Literal["depth", "shift"] = "depth"
    """how the frame's pose error is measured from the followed tracks: 'depth' fits the offsets between
    flow and pose step as a shift plus a term in inverse depth (a rotation error moves every apple alike,
    a translation error moves a near apple more than a far one); 'shift': their median, one shift for
    every track"""
    gate_px: float = Field(34.0, gt=0)
    """a flow that takes a track further than this from its anchor (the expected position) is rejected
    [px at the reference width]: it follows an occluding leaf or a neighbour (the match radius)"""


    @model_validator(mode="after")
    def _depths_ordered(self) -> MotionPriorConfig:
        require_ordered(self, "min_depth_m", "max_depth_m", "m")
        return self


class PointsConfig(StageConfig):
    """Online point tracking (the paper's CoTracker3 protocol) with pyramidal Lucas-Kanade flow."""

    query_interval_frames: int = Field(10, ge=1)
    """new queries (track births) from the detections of every n-th frame [frames] (paper: 10)"""
    isolated_birth_px: float = Field(100.0, ge=0)
    """between query frames, a detection farther than this from every live track's expected position
    (its coasting segment) starts a track at once instead of waiting for the next query [px at the
    reference width] (about two apple widths at the paper's 1920 px: no drifted track can explain it;
    0: births at query frames only, the paper's protocol). The periodic queries bound CoTracker3's cost;
    with Lucas-Kanade a late birth only loses the apple's first frames, and a partly hidden apple
    detected in a few frames between queries, all of them"""
    min_query_score: float = Field(0.55, ge=0, le=1)
    """detections below this score never start a track (paper: 0.55)"""
    duplicate_radius_px: float = Field(17.0, gt=0)
    """a query within this distance of an existing track's centre is a duplicate [px at the reference width]
    (paper: 17 px)"""
    fold_separation_m: float = Field(0.08, ge=0)
    """two visible tracks whose centres stay within the duplicate radius while the camera moves far enough
    across their viewing ray that two apples this far apart in depth would have parted by the radius
    follow one apple: the younger is folded into the older and its rows relabelled [m] (default: one
    fruit diameter, the paper's 8 cm reference fruit, i.e. two touching apples one behind the other;
    0: never fold). Needs poses: the baseline is the fused poses' translation"""
    visibility_threshold: float = Field(0.6, ge=0, le=1)
    """a track is visible in a frame when its visibility score reaches this (paper: 0.6)"""
    fb_sigma_px: float = Field(1.0, gt=0)
    """scale of the forward-backward error in a point's visibility score exp(-e^2 / (2 sigma^2)) [px of the
    tracking image]: a point whose flow, tracked back, misses its start by sigma scores 0.61"""
    match_radius_px: float = Field(34.0, gt=0)
    """a detection refreshes a track when its centre lies within this distance of the tracked (or
    expected) centre [px at the reference width]: two duplicate radii (on the demo twin with truth boxes
    HOTA is flat for 30-94 px at the reference width and falls at 17 px)"""
    match_min_iou: float = Field(0.1, ge=0, le=1)
    """a detection refreshes a track only if its box overlaps the track's box (at the tracked centre) by
    at least this IoU: a neighbouring apple's box overlaps far less than the apple's own (0: the
    distance alone decides)"""
    match_cascade: bool = True
    """detections are offered to the tracks in order of frames since their last detection, freshest first
    (DeepSORT's matching cascade): a coasting track, whose expected position is the least certain, only
    takes a detection that no recently detected track explains; False: one minimum-distance matching over
    all tracks, which lets a coasting track swap apples with a detected neighbour"""
    point_offset: float = Field(0.5, ge=0, le=0.9)
    """the four points around the centre sit at this fraction of the box half-size along each diagonal
    (0.5: inside the inscribed disc of a round fruit) [fraction of the box half-size]"""
    max_lost_frames: int = Field(10, ge=0)
    """a track invisible for more than this many consecutive frames ends [frames] (one query interval:
    longer gaps are re-queried as new apples anyway)"""
    max_undetected_frames: int = Field(10, ge=1)
    """a track followed by flow alone for more than this many frames (no detection refreshed it) is
    treated as lost [frames] (one query interval)"""
    tracking_width_px: int = Field(640, ge=16)
    """the flow runs on the grey image downscaled to at most this width [px] (CoTracker3 itself works at
    512x384): a 1280x720 frame is halved, frames up to this width are used as they are"""
    lk_window_px: int = Field(15, ge=5)
    """Lucas-Kanade window side on the scaled image [px]"""
    lk_levels: int = Field(2, ge=0)
    """pyramid levels above the base image: the prior's step seeds the flow, so a point starts within a few
    pixels of its match and two levels (a capture range of about lk_window_px * 2^2 px) suffice; a third
    level, coarser than the apples themselves, cost a quarter of the flow's time (issue 18) and moved the
    calib run's tracks by under 0.5 % of their rows"""
    lk_iterations: int = Field(20, ge=1)
    """Lucas-Kanade iterations per level"""
    border_px: float = Field(2.0, ge=0)
    """a track whose centre leaves the image by more than this margin ends [px]"""


class BoxTrackerConfig(StageConfig):
    """IoU + Hungarian frame-to-frame matching (the simplest baseline)."""

    iou_threshold: float = Field(0.3, ge=0, le=1)
    """a detection continues a track when its IoU with the track's last box reaches this"""
    max_age_frames: int = Field(0, ge=0)
    """a track unmatched for more than this many frames ends [frames] (0: the next frame must match)"""


class SortConfig(StageConfig):
    """SORT (Bewley et al. 2016): constant-velocity Kalman filter on (u, v, area, aspect) + IoU Hungarian."""

    iou_threshold: float = Field(0.3, ge=0, le=1)
    """minimum IoU between a prediction and a detection (SORT: 0.3)"""
    max_age_frames: int = Field(1, ge=0)
    """a track unmatched for more than this many frames is deleted [frames] (SORT: 1)"""
    min_hits: int = Field(3, ge=0)
    """consecutive matches before a track is reported (SORT: 3)"""


class ByteTrackConfig(StageConfig):
    """ByteTrack (Zhang et al. 2022): two-stage association of high- and low-score detections."""

    track_threshold: float = Field(0.5, ge=0, le=1)
    """detections at or above this score are 'high' and enter the first association (ByteTrack: 0.5)"""
    low_threshold: float = Field(0.1, ge=0, le=1)
    """detections between this and track_threshold enter the second association (ByteTrack: 0.1)"""
    new_track_margin: float = Field(0.1, ge=0, le=1)
    """a new track needs score >= track_threshold + this (ByteTrack: 0.1)"""
    match_threshold: float = Field(0.8, ge=0, le=1)
    """largest 1 - IoU (score-fused) cost of the first association (ByteTrack: 0.8)"""
    low_match_threshold: float = Field(0.5, ge=0, le=1)
    """largest 1 - IoU cost of the second association (ByteTrack: 0.5)"""
    unconfirmed_match_threshold: float = Field(0.7, ge=0, le=1)
    """largest cost matching a track born in the previous frame (ByteTrack: 0.7)"""
    track_buffer_frames: int = Field(30, ge=0)
    """a lost track is kept this many frames for re-association [frames] (ByteTrack: 30 at 30 fps)"""
    fuse_score: bool = True
    """multiply IoU by the detection score in the first association (ByteTrack's MOT17 setting)"""

    @model_validator(mode="after")
    def _thresholds_ordered(self) -> ByteTrackConfig:
        require_ordered(self, "low_threshold", "track_threshold", "score", strict=False)
        return self


class CoTracker3Config(StageConfig):
    """Optional CoTracker3 online plug-in; its weights are CC-BY-NC, so it is never a default."""

    checkpoint: str | None = None
    """local path of a CoTracker3 online checkpoint (scaled_online.pth); never downloaded"""
    window_len: int = Field(16, ge=2)
    """CoTracker3 online window [frames]; the model steps by half of it"""
    device: str = "cpu"
    """torch device the model runs on (cpu, cuda, cuda:0)"""


class WindowConfig(StageConfig):
    """Time windows that split tracking into Dask partitions, stitched by identity in their overlap."""

    frames: int = Field(600, ge=0)
    """frames owned by one partition [frames]; 0 tracks the whole run in one partition"""
    overlap_frames: int = Field(30, ge=0)
    """frames a partition tracks before the frames it owns, to match its identities to the previous
    partition's [frames] (three query intervals)"""
    min_shared_frames: int = Field(3, ge=1)
    """two tracks of adjacent partitions are one when at least this many overlap frames put their
    centres within the (scaled) duplicate radius [frames]"""


class TrackConfig(StageConfig):
    """Track: detections -> apple identities across frames."""

    tracker: TrackerName = "points"
    """which tracker runs: points (default), hungarian, sort, bytetrack, or cotracker3 (optional plug-in)"""
    reference_width_px: int = Field(1920, ge=1)
    """image width at which the pixel radii and gates are given [px]: the paper's 1920x1200 frames; for
    another width they scale by width / reference_width_px (17 px becomes 4.5 px at 512 px wide)"""
    min_track_length: int = Field(5, ge=1)
    """tracks visible in fewer frames are dropped (paper: L_min = 5 frames)"""
    motion_prior: MotionPriorConfig = MotionPriorConfig()
    """motion prior from the fused poses (seeds the flow, gates associations)"""
    points: PointsConfig = PointsConfig()
    """parameters of the points (Lucas-Kanade, CoTracker3 protocol) tracker"""
    hungarian: BoxTrackerConfig = BoxTrackerConfig()
    """parameters of the IoU + Hungarian baseline"""
    sort: SortConfig = SortConfig()
    """parameters of the SORT baseline"""
    bytetrack: ByteTrackConfig = ByteTrackConfig()
    """parameters of the ByteTrack baseline"""
    cotracker3: CoTracker3Config = CoTracker3Config()
    """the optional CoTracker3 plug-in (local checkpoint only)"""
    windows: WindowConfig = WindowConfig()
    """overlapping time windows that partition tracking across Dask tasks"""


def pixel_scale(config: TrackConfig, width_px: int) -> float:
    """Factor from the config's reference-width pixels to pixels of images ``width_px`` wide."""
    return float(width_px) / config.reference_width_px
