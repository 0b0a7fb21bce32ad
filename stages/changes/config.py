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
    """One-to-one assignment of date B's apples to date A's after alignment.

    A landmark's error is largest along the camera's depth (across the row for a side-looking camera): each
    pair's offset is split into depth, lateral and vertical parts, each in units of its own scatter, measured
    on the mutual-nearest pairs of the two aligned maps (robust sd per axis)."""

    gate_sigmas: float = Field(3.37, gt=0)
    """largest Mahalanobis distance of a matched pair in those per-axis sigmas [sigma]: 3.37 would keep 99 % of
    the true pairs (chi-square, 3 degrees of freedom) if the sigmas were theirs; the mutual-nearest pairs they
    come from are the closer ones, so they run ~0.6x the true pairs' and the gate is tighter than it reads
    (on the calibration pair: precision 0.87, recall 0.73 at 3.37; 0.82, 0.76 at 4)"""
    max_gate_m: float = Field(0.3, gt=0)
    """largest distance of a matched pair whatever the sigmas [m]"""
    min_position_sigma_m: float = Field(0.01, gt=0)
    """least per-axis sigma (a near-perfect pair of maps would otherwise gate out their own noise) [m]"""
    sigma_pairs_gate_m: float = Field(0.15, gt=0)
    """mutual-nearest gate of the pairs whose offsets give the per-axis sigmas [m]"""
    size_weight: float = Field(1.0, ge=0)
    """weight of the size term ((growth - block growth) / its sigma)^2 beside the distance term [-]; chosen on
    the calibration pair (calib, calib_d20: F1 of re-identification 0.793 at 1.0, 0.790 at 0.25, 0.783 at 0)"""
    min_radius_sd_mm: float = Field(2.0, gt=0)
    """least sigma of one radius in the size term (the Monte Carlo sd leaves out the segmentation error) [mm]"""
    second_gate_sigmas: float | None = Field(8.0, gt=0)
    """second pass (None: none): an apple unmatched on both dates pairs with its least-cost counterpart of
    the other date, among all of that date's apples, when that is mutual and the cost (distance and size terms)
    is within this [sigma]. The misses of the first pass were one date's poorly placed landmarks: on the
    calibration pair (calib, calib_d20) the apples on both dates left unmatched lay a median 8 cm apart (depth
    6.6, lateral 4.0, up 2.5 cm) against 1.9 cm for the correct pairs. Chosen there by F1 of re-identification
    (precision / recall): none 0.974 / 0.839; 5: 0.970 / 0.884; 6: 0.959 / 0.899; 8: 0.952 / 0.910; 10: 0.950 /
    0.910; 15: 0.947 / 0.910. Widening the first pass's gate instead: 5: 0.951 / 0.892; 6: 0.924 / 0.901; 8:
    0.907 / 0.921; scaling each pair's sigmas by the landmarks' depth sd lost precision (0.84-0.94)"""


class CoverageConfig(StageConfig):
    """Whether the other date's drive saw a place: an unmatched apple there is gone (or new), else unseen."""

    max_depth_m: float = Field(3.0, gt=0)
    """farthest depth at which the other date's camera counts as seeing an apple [m]"""
    min_frames: int = Field(5, ge=1)
    """least frames of the other date that see the apple's place in the image within max_depth_m [count]"""


class ChangesConfig(StageConfig):
    """The across-dates comparison of one block: align, match, classify."""

    align: AlignConfig = AlignConfig()
    """date B's map moved onto date A's"""
    match: MatchConfig = MatchConfig()
    """the one-to-one re-identification"""
    coverage: CoverageConfig = CoverageConfig()
    """whether the other date's drive saw a place"""
