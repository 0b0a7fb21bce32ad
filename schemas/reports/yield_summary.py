"""The ``yield_summary.json`` report: totals with intervals (paper Table 3), diagnostics, harvest, evaluation."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.reports.base import Report, Section
from schemas.reports.common import GeodeticOrigin, OptFloat, Spread

Pair = tuple[OptFloat, OptFloat]
"""a ``[low, high]`` interval (null where undefined)"""


class Density(Section):
    """Fruit density [kg/m^3]: the nominal value from the reference fruit and the sensitivity range."""

    nominal: float = Field(description="rho_ref = reference mass / reference sphere volume [kg/m^3]")
    min: float = Field(description="lower end of the density range [kg/m^3]")
    max: float = Field(description="upper end of the density range [kg/m^3]")
    reference_diameter_m: float = Field(description="diameter of the reference fruit [m]")
    reference_mass_kg: float = Field(description="mass of the reference fruit [kg]")


class Mass(Section):
    """Total mass [kg] with its intervals."""

    nominal: OptFloat = Field(description="sum of the apples' nominal masses [kg]")
    interval: Pair = Field(description="combined interval [rho_min V_lo, rho_max V_hi] [kg]")
    measurement_interval: Pair = Field(description="Monte Carlo interval at rho_ref [kg]")
    density_range: Pair = Field(description="[rho_min V, rho_max V] at the nominal volume [kg]")
    level: float = Field(description="central probability of the Monte Carlo interval (0-1)")
    samples: int = Field(description="Monte Carlo draws")
    method: str = Field(description="how radius, mass and interval are computed, in words")


class Radius(Spread):
    """Apple radius [mm] over the apples (measured or imputed)."""

    sd_median: OptFloat = Field(description="median per-apple Monte Carlo radius sd [mm]")


class Size(Section):
    """How the apples were sized."""

    top_views: int = Field(description="largest-box views used per apple")
    views: Literal["inliers", "all"] = Field(description="yield.size.views: which observations size an apple")
    views_per_apple: Spread = Field(description="size views per apple")
    box_sigma_px: float = Field(description="box-size noise sigma of the Monte Carlo [px]")
    box_sigma_source: Literal["config", "estimated"]
    covariances_not_finite: int = Field(description="landmarks whose covariance was ignored")
    depth_sd_m: Spread = Field(description="landmark depth sd along the size views [m]")
    score_slope: OptFloat = Field(None, description="the detector's box-size response to its score used, d ln(box) / "
                                  "d score [1/score] (0: none; null: no scores)")
    box_scale: float = Field(1.0, description="yield.size.box_scale: boxes over the fruit's silhouette at score 1 [-]")


class GradeTotal(Section):
    """Apples of one size grade."""

    grade: str = Field(description="grade label ('<65', '65-70', ... mm)")
    lo_mm: OptFloat = Field(description="lower diameter bound, inclusive (null: open) [mm]")
    hi_mm: OptFloat = Field(description="upper diameter bound, exclusive (null: open) [mm]")
    count: int
    mass_kg: float = Field(description="nominal mass [kg]")


class ZonesSummary(Section):
    """Grid cells with fruit classed low / medium / high by kg per m^2."""

    method: Literal["quantiles", "jenks"]
    breaks_kg_m2: list[float] = Field(description="the two class breaks [kg/m^2]; a cell on a break is in the class above")
    cells: dict[str, int] = Field(description="cells per zone")
    mass_kg: dict[str, float] = Field(description="nominal mass per zone [kg]")


class GridSummary(Section):
    """The mass grid in the projected CRS."""

    size_m: float = Field(description="cell side [m]")
    crs_epsg: int = Field(description="EPSG code of the grid's CRS")
    cells: int = Field(description="surveyed cells")
    cells_with_apples: int
    surveyed_area_m2: float = Field(description="cells x cell area [m^2]")
    survey_radius_m: float = Field(description="cells within this distance of the trajectory are surveyed [m]")
    max_count_per_cell: int


class RowsSummary(Section):
    """The rows: where they come from and, for inferred rows, the fitted geometry."""

    source: Literal["inferred", "layout"]
    count: int
    unassigned_apples: int = Field(description="apples farther than max_row_distance_m from every row")
    reason: str | None = Field(None, description="why no rows were inferred")
    azimuth_deg: float | None = Field(None, description="row direction [deg], counter-clockwise from east")
    azimuth_profile_deg: float | None = Field(None, description="coarse azimuth of the profile search [deg]")
    spacing_m: float | None = Field(None, description="row spacing [m]")
    offsets_m: list[float] | None = Field(None, description="row offsets across the rows [m]")
    apples_per_row: list[int] | None = None


class TreesSummary(Section):
    """The trees: from the layout or placed along the rows."""

    source: Literal["inferred", "layout"]
    count: int
    unassigned_apples: int
    fruitless: int = Field(description="trees with no apple")
    spacing_m: float | None = Field(None, description="tree spacing along a row (inferred trees) [m]")
    with_tcsa: int = Field(0, description="trees with a trunk diameter (and so a crop load)")
    crop_load_per_cm2: Spread | None = Field(None, description="apples per cm^2 of TCSA over the trees with one")
    diameter_mean_mm: Spread | None = Field(None, description="per-tree mean fruit diameter over the trees with fruit")
    clustering_R: dict[str, OptFloat] | None = Field(
        None, description="per row name: mean resultant length of the apples' phase along the row (0-1)")


class A1Row(Section):
    """One harvest unit of paper Table A1."""

    unit: str = Field(description="row or tree name")
    gt: float = Field(description="harvested value (apples or kg)")
    predicted: float
    abs_error: float
    pct_error: OptFloat = Field(description="abs_error / gt [%]")


class A1Total(Section):
    gt: float
    predicted: float
    abs_error: float
    pct_error: OptFloat


class TableA1(Section):
    rows: list[A1Row]
    total: A1Total


class LeaveOneOut(Section):
    """Scale fitted without one row, applied to it."""

    row: str
    scale: float
    estimate: float
    gt: float
    error: float
    pct_error: OptFloat = Field(description="|error| / gt [%]")


class Calibration(Section):
    """Ratio calibration sum(GT) / sum(predicted) on the harvested units; values in the quantity's unit."""

    scale: OptFloat
    harvested_rows: list[str]
    loo: list[LeaveOneOut]
    loo_mean_abs_pct_error: OptFloat = Field(description="[%]")
    loo_rmse: OptFloat
    unharvested_predicted: float | None = None
    unharvested_calibrated: float | None = None
    block_calibrated: float | None = Field(None, description="harvest + calibrated rest")
    block_scaled: float | None = Field(None, description="scale x every row")


class HarvestComparison(Section):
    table_a1: TableA1
    calibration: Calibration


class Harvest(Section):
    """The map against a harvest file: Table A1 and calibration for the apple count and/or the mass."""

    file: str = Field(description="path of the harvest CSV")
    unit: Literal["row", "tree"]
    unmatched: list[str] = Field(description="harvest labels matching no row/tree of the map")
    count: HarvestComparison | None = None
    mass_kg: HarvestComparison | None = None


class TruthTotals(Section):
    truth_count: int
    truth_mass_kg: float
    count_error_pct: OptFloat = Field(description="(predicted - truth) / truth [%]")
    mass_error_pct: OptFloat = Field(description="(predicted - truth) / truth [%]")
    truth_mass_in_interval: bool | None = Field(None, description="true mass inside the combined interval")


class Predicted(Section):
    count: int
    mass_kg: float


class TruthRow(Section):
    """Predicted apples given to the nearest true row line, against that row's truth."""

    row: int
    fruit_row: bool
    predicted: int
    predicted_kg: float
    truth_visible: int
    truth_visible_kg: float
    truth_all: int
    truth_all_kg: float


class HalfRowCalibration(Calibration):
    unharvested_truth: float | None = None
    unharvested_error_pct: OptFloat = None


class Matched(Section):
    """Landmarks matched one-to-one to true apples within ``radius_m``, nearest pairs first (by position alone:
    in a cluster a landmark can pair with the neighbouring apple; :class:`IdentityRadius` pairs by identity)."""

    radius_m: float
    pairs: int
    unmatched_predicted: int
    position_error_median_m: OptFloat
    position_error_p90_m: OptFloat
    radius_bias_mm: OptFloat
    radius_mae_mm: OptFloat
    mass_bias_g: OptFloat
    mass_mae_g: OptFloat
    matched_truth_visible_share: OptFloat


class CropLoadEvaluation(Section):
    """Crop load of the matched trees with a TCSA against the true apples of those trees per the same TCSA."""

    trees: int
    truth_mean_per_cm2: float = Field(description="[1/cm^2]")
    predicted_mean_per_cm2: float = Field(description="[1/cm^2]")
    bias_per_cm2: float = Field(description="mean predicted - truth [1/cm^2]")
    mae_per_cm2: float = Field(description="mean |predicted - truth| [1/cm^2]")


class TreeEvaluation(Section):
    """The map's trees against the true trunk bases (matched one to one within half the tree spacing)."""

    map_trees: int
    truth_trees: int
    truth_fruit_row_trees: int
    matched: int
    matched_same_id: int = Field(description="matched pairs with the truth's row and tree number")
    matched_fruit_row: int
    matched_fruit_row_same_id: int
    phantom: int = Field(description="map trees matching no true tree")
    missing_fruit_row: int = Field(description="fruit-row trees matching no map tree")
    tolerance_m: float = Field(description="offset tolerance of the acceptance [m]")
    fruit_row_within_tolerance: int = Field(description="fruit-row trees with a map tree within tolerance_m")
    offset_median_m: OptFloat = Field(description="fruit-row tree to nearest map tree [m]")
    offset_p90_m: OptFloat
    offset_max_m: OptFloat
    crop_load: CropLoadEvaluation | None = None


class GradeEvaluation(Section):
    """Apples of one size grade: the map (its diameters) against the truth (true diameters)."""

    grade: str
    predicted: int
    truth_visible: int
    truth_all: int
    count_error_pct: OptFloat = Field(description="(predicted - truth_visible) / truth_visible [%]")
    share_predicted: float = Field(description="the grade's share of the map's apples (0-1)")
    share_truth: float = Field(description="the grade's share of the visible true apples (0-1)")
    noise_corrected: OptFloat = Field(None, description="expected apples of the noise-corrected distribution")
    noise_corrected_error_pct: OptFloat = Field(None, description="(noise_corrected - truth_visible) / "
                                                                  "truth_visible [%]")


class Identity(Section):
    """Each landmark given the true apple whose boxes hold most of its observations (the twin's visible-part box
    of every apple in every frame it shows a pixel in, labelled by the annotation rule or not, matched per frame
    by box overlap): recall, second landmarks of an apple by cause, spurious ones."""

    box_iou: float = Field(description="an observation's box is on a true apple at IoU >= this with its box [1]")
    landmarks: int = Field(description="landmarks evaluated")
    visible_apples: int = Field(description="true apples labelled in >= min_visible_frames frames")
    apples_found: int = Field(description="visible apples with at least one landmark")
    recall: OptFloat = Field(description="apples_found / visible_apples [1]")
    landmarks_on_apples: int = Field(description="landmarks whose majority is a true apple (visible or not)")
    landmarks_on_rarely_seen: int = Field(description="landmarks on true apples labelled in fewer frames than "
                                                      "min_visible_frames (first landmark of such an apple)")
    duplicates: int = Field(description="landmarks that are a second (third, ...) landmark of an apple")
    duplicates_share: OptFloat = Field(description="duplicates / landmarks [1]")
    duplicates_same_pass: int = Field(description="duplicates seen from the same row side as the apple's first "
                                                  "landmark (the same pass: a broken or doubled track)")
    duplicates_other_side: int = Field(description="duplicates seen from the row's other side (the other pass)")
    spurious: int = Field(description="landmarks whose observations are mostly on no apple (no true apple's "
                                      "visible-part box)")
    spurious_share: OptFloat = Field(description="spurious / landmarks [1]")
    majority_share_median: OptFloat = Field(description="median share of a landmark's observations on its "
                                                        "majority apple [1]")
    position_error_median_m: OptFloat = Field(description="per apple: its first landmark (most observations) "
                                                          "to the true centre, median [m]")
    position_error_p90_m: OptFloat = Field(description="... 90th percentile [m]")
    cross_side_apples: int = Field(description="apples with landmarks from both row sides")
    cross_side_distance_median_m: OptFloat = Field(description="distance between the two sides' first landmarks "
                                                               "of those apples, median [m]")


class RadiusBin(Section):
    """The identity-paired radius error of the pairs in one bin."""

    bin: str = Field(description="the bin: a half-open range of the split's quantity")
    pairs: int
    radius_mae_mm: OptFloat = Field(description="mean |map - true radius| [mm]")
    radius_bias_mm: OptFloat = Field(description="mean (map - true radius) [mm]")


class IdentityRadius(Section):
    """Each true apple's first landmark by identity (:class:`Identity`: the landmark with most observations on
    the apple's labelled boxes) against that apple: radius and mass errors, one pair per apple found."""

    pairs: int = Field(description="apples paired with their first landmark")
    radius_mae_mm: OptFloat = Field(description="mean |map - true radius| [mm]")
    radius_bias_mm: OptFloat = Field(description="mean (map - true radius) [mm]")
    radius_median_abs_mm: OptFloat = Field(description="median |map - true radius| [mm]")
    mass_mae_g: OptFloat = Field(description="mean |map - true mass| [g]")
    mass_bias_g: OptFloat = Field(description="mean (map - true mass) [g]")
    by_max_visibility: list[RadiusBin] = Field(description="split by the apple's largest visible fraction in any "
                                                           "frame (the twin's z-buffer) [1]")
    by_size_views: list[RadiusBin] = Field(description="split by the landmark's number of size views")
    by_radius_source: list[RadiusBin] = Field(description="split by the map's radius source (measured, imputed, ...)")


class Evaluation(Section):
    """The yield map against the synthetic twin's truth (synthetic runs only)."""

    min_visible_frames: int = Field(description="a true apple counts as visible from this many frames")
    visible: TruthTotals
    all_apples: TruthTotals = Field(description="every apple on the trees (the harvest view)")
    predicted: Predicted
    rows: list[TruthRow]
    calibrated_half_rows: dict[Literal["count", "mass_kg"], HalfRowCalibration] | None = None
    matched: Matched | None = None
    trees: TreeEvaluation | None = None
    grades: list[GradeEvaluation] | None = None
    diameter_robust_cv_truth: OptFloat = Field(None, description="robust CV of the visible true apples' diameters "
                                               "(1.4826 MAD of ln d), beside the map's diameter_robust_cv")
    identity: Identity | None = Field(None, description="null when the truth has no MOT boxes")
    radius_by_identity: IdentityRadius | None = Field(None, description="radius and mass errors paired by "
                                                      "identity; null when the truth has no MOT boxes")


class CrossCheckRow(Section):
    """One row: camera landmarks beside LiDAR fruit clusters."""

    row: str
    landmarks: int
    lidar_clusters: int


class CrossCheckTree(Section):
    """One tree: camera landmarks beside LiDAR fruit clusters."""

    tree: str
    landmarks: int
    lidar_clusters: int


class LidarCrossCheck(Section):
    """The semantic map's fruit clusters beside the landmark count: a diagnostic, never averaged in."""

    clusters: int = Field(description="LiDAR fruit clusters of the semantic map")
    landmarks: int = Field(description="camera landmarks placed on a row")
    clusters_outside_rows: int
    per_row: list[CrossCheckRow]
    per_tree: list[CrossCheckTree]


class YieldSummary(Report):
    """``yield_summary.json``: every figure of the run's yield."""

    count: int = Field(description="apples (refined landmarks)")
    count_measured: int = Field(description="apples sized from their views")
    count_imputed: int = Field(description="apples given the median radius")
    count_implausible_size: int = Field(description="measured radius outside yield.size.plausible_radius_mm")
    count_size_outliers: int = Field(0, description="measured radius inside the range but beyond "
                                     "yieldmap.plausibility.max_robust_z robust sd of the log-volume (imputed)")
    diameter_mm: Spread | None = Field(None, description="fruit diameter [mm] over the apples")
    diameter_robust_cv: OptFloat = Field(None, description="robust coefficient of variation of the measured "
                                         "diameters: 1.4826 MAD of ln d (0-1); a spread much wider than the "
                                         "block's fruit is measurement noise, which spreads the grades too")
    grades: list[GradeTotal] = Field(default_factory=list, description="the block's size-grade distribution")
    grades_noise_corrected: dict[str, float] | None = Field(
        None, description="grade label -> expected apples with the measurement noise removed (yieldmap.grades."
                          "fruit_cv set; null otherwise)")
    zones: ZonesSummary | None = Field(None, description="yield zones of the grid")
    density_kg_m3: Density
    volume_m3: float = Field(description="total nominal volume [m^3]")
    mass_kg: Mass
    radius_mm: Radius
    size: Size
    grid: GridSummary
    rows: RowsSummary
    trees: TreesSummary
    harvest: Harvest | None = Field(description="null without a harvest file")
    evaluation: Evaluation | None = Field(description="null without the twin's truth")
    origin: GeodeticOrigin
    crs_epsg: int = Field(description="EPSG code of the projected CRS")
    lidar_crosscheck: LidarCrossCheck | None = Field(None, description="null without the semantic stage's clusters")
