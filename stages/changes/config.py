"""Parameters of the across-dates comparison: alignment of date B's apples onto date A's, matching, coverage."""

from __future__ import annotations

from pydantic import Field

from stages.config import StageConfig


class AlignConfig(StageConfig):
    """Date B's map moved onto date A's: one rigid yaw + translation for the block (GNSS puts both maps in
    one frame within its error, so the fit is held near identity by a prior), then a local offset field."""

    gates_m: tuple[float, ...] = (0.6, 0.3, 0.15)
    """mutual-nearest pair gates of the successive rigid fits, widest first: the first covers the two runs'
    GNSS disagreement (their fused poses err by ~0.3 m RMS each), the last the maps' own scatter [m]"""
    iterations: int = Field(4, ge=1)
    """Gauss-Newton steps per gate [count]"""
    prior_translation_sigma_m: float = Field(0.5, gt=0)
    """sigma of the prior holding the block translation at zero: both dates are georeferenced by GNSS [m]"""
    prior_yaw_sigma_deg: float = Field(1.0, gt=0)
    """sigma of the prior holding the block yaw at zero [deg]"""
    local_radius_m: float = Field(2.5, gt=0)
    """radius of the local offset field: date B's apples move by the median offset of the mutual pairs
    within it (each date's pose drift is smooth along a pass, apples ~0.1 m apart are not) [m]"""
    local_gate_m: float = Field(0.2, gt=0)
    """mutual-nearest gate of the pairs that vote in the local field [m]"""
    local_min_pairs: int = Field(6, ge=1)
    """least pairs within local_radius_m for a local offset; fewer: the block fit alone [count]"""


class MatchConfig(StageConfig):
    """One-to-one assignment of date B's apples to date A's after alignment."""

    gate_m: float = Field(0.1, gt=0)
    """largest distance of a matched pair after alignment [m]: half the typical spacing of fruit in a cluster
    plus the maps' residual scatter"""
    position_sigma_m: float = Field(0.04, gt=0)
    """position scatter of one apple between two aligned maps, the unit of the distance cost [m]"""
    size_weight: float = Field(0.25, ge=0)
    """weight of the size term ((growth - block growth) / its sigma)^2 beside the distance term [-]"""
    min_radius_sd_mm: float = Field(2.0, gt=0)
    """least sigma of one radius in the size term (the Monte Carlo sd leaves out the segmentation error) [mm]"""


class CoverageConfig(StageConfig):
    """Whether the other date's drive saw a place: an unmatched apple there is gone (or new), else unseen."""

    max_depth_m: float = Field(3.0, gt=0)
    """farthest depth at which the other date's camera counts as seeing an apple [m]"""
    min_frames: int = Field(5, ge=1)
    """least frames of the other date that see the apple's place in the image within max_depth_m [count]"""


class ChangesConfig(StageConfig):
    """The across-dates comparison of one block: align, match, classify."""

    align: AlignConfig = AlignConfig()
    match: MatchConfig = MatchConfig()
    coverage: CoverageConfig = CoverageConfig()
