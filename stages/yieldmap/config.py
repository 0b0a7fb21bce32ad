"""Configuration of the yield stage (run config section ``yieldmap``; the former name ``yield`` is accepted)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from stages.config import OrderedRange, StageConfig


class DensityConfig(StageConfig):
    """Bulk density of the fruit: nominal value from a reference fruit, and a sensitivity range (paper eq. 39)."""

    reference_diameter_m: float = Field(0.080, gt=0)
    """diameter of the reference fruit [m] (paper: 8.0 cm)"""
    reference_mass_kg: float = Field(0.200, gt=0)
    """mass of the reference fruit [kg] (paper: 200 g); nominal density = mass / (4/3 pi (d/2)^3) ~ 746 kg/m^3"""
    min_kg_m3: float = Field(650.0, gt=0)
    """lower end of the density sensitivity range [kg/m^3] (paper: 650)"""
    max_kg_m3: float = Field(850.0, gt=0)
    """upper end of the density sensitivity range [kg/m^3] (paper: 850)"""

    @model_validator(mode="after")
    def _ordered(self) -> "DensityConfig":
        if not self.min_kg_m3 < self.max_kg_m3:
            raise ValueError(f"density range is reversed or empty: min_kg_m3 {self.min_kg_m3} >= max_kg_m3 "
                             f"{self.max_kg_m3} [kg/m^3]")
        return self


class UncertaintyConfig(StageConfig):
    """Monte Carlo propagation of landmark covariance and box-size noise into radius, volume and mass."""

    samples: int = Field(200, ge=20)
    """Monte Carlo draws per apple [-]; the interval quantiles of a sum of many apples settle by ~200"""
    seed: int = 0
    """seed of the Monte Carlo generator (results are deterministic for a seed)"""
    level: float = Field(0.95, gt=0, lt=1)
    """two-sided probability of the measurement interval [-]"""
    box_sigma_px: float | None = Field(None, ge=0)
    """standard deviation of detected box width and height [px]; unset: estimated from the data as the pooled
    robust (MAD) scatter of every view's box size about the size its apple's radius and depth predict"""


class GridConfig(StageConfig):
    """The density / mass grid in the run's projected CRS (paper eq. 40: bin size Delta)."""

    size_m: float = Field(1.0, gt=0)
    """cell side Delta [m]; cells are aligned to multiples of it in the projected CRS"""
    survey_radius_m: float = Field(5.0, gt=0)
    """a cell counts as surveyed (0 rather than no-data) when its centre is within this distance of the refined
    trajectory [m] (paper: maximum camera-fruit distance 5 m)"""
    max_cells: int = Field(20_000_000, gt=0)
    """refuse grids larger than this many cells over the bounding box [-] (a too small size_m for the area)"""


Corner = Literal["south-west", "south-east", "north-west", "north-east"]


class RowsConfig(StageConfig):
    """Rows and trees: read from a layout file when given, otherwise inferred from the landmarks."""

    layout: str | None = None
    """the block's planting plan: a GeoPackage / GeoJSON of row lines or tree points, or a CSV of trees (row, tree,
    x, y) or of rows (row, the first and last tree's x, y, and the tree spacing or count); relative to the run's
    raw folder unless absolute (``${PROJECT}/...`` for the project root); unset: infer rows and trees from the
    landmarks (see :mod:`stages.yieldmap.layout`)"""
    layout_crs: str = "EPSG:4326"
    """CRS of a CSV layout's x/y columns (EPSG:4326: x longitude, y latitude [deg]; a projected CRS: metres)"""
    x_field: str = "x"
    """CSV layout column of a tree's x (longitude or easting); a row CSV has ``<x_field>_first`` and
    ``<x_field>_last``"""
    y_field: str = "y"
    """CSV layout column of a tree's y (latitude or northing); a row CSV has ``<y_field>_first``/``_last``"""
    spacing_field: str = "spacing_m"
    """row CSV column of the tree spacing [m] (or give a ``trees`` column: the number of trees)"""
    trunk_field: str = "trunk_diameter_mm"
    """layout column of the trunk diameter [mm] for the crop load (absent: crop load unknown)"""
    origin_corner: Corner = "south-west"
    """field numbering of inferred rows and trees: rows are numbered across the block starting at the row nearest
    this corner, trees along each row starting at this corner's end (south-west: rows west to east for rows
    running north-south, south to north for rows running east-west; trees from the south or west end)"""
    layout_layer: str | None = None
    """layer of the layout file to read (unset: its first layer)"""
    row_field: str = "row"
    """layout attribute holding the row label of a line or tree point (absent: rows numbered in order)"""
    tree_field: str = "tree"
    """layout attribute holding the tree label of a tree point (absent: numbered along the row)"""
    expected_spacing_m: float = Field(3.5, gt=0)
    """expected distance between neighbouring rows [m] (paper: ~3.5 m); peaks of the across-row apple density
    closer than half of it are one row"""
    angle_step_deg: float = Field(0.5, gt=0, le=5)
    """step of the coarse search for the row direction [deg]; refined ten times finer around the best"""
    profile_bin_m: float = Field(0.05, gt=0)
    """bin of the across-row profile used to find rows [m]"""
    profile_sigma_m: float = Field(0.3, gt=0)
    """Gaussian smoothing of that profile [m] (about half the canopy thickness of a fruit wall)"""
    min_row_apples: int = Field(10, ge=1)
    """an inferred row needs at least this many apples; fewer are merged into the nearest row [-]"""
    first_row_id: int = 1
    """inferred rows: id of the first row (rows are numbered across the block from there; rows without fruit in
    between keep their number)"""
    gap_rows: bool = True
    """inferred rows: add the rows the numbering skips (no fruit between fruit rows, e.g. harvested pollinator
    rows) with zero fruit and no trees, so the tables list every row between the first and the last"""
    reverse_numbering: bool = False
    """inferred rows: number the rows from the opposite side of the one origin_corner names"""
    max_row_distance_m: float | None = Field(None, gt=0)
    """apples farther than this from every row line get no row [m]; unset: every apple goes to its nearest row"""
    tree_spacing_m: float = Field(1.0, gt=0)
    """distance between trees along a row [m] (the site's planting: ~1 m; not given in the paper)"""
    end_tree_share: float = Field(0.25, ge=0, le=1)
    """inferred trees: a planting slot at a row's end is a tree only when it holds at least this share of the
    row's median apples per slot [-] (apples of the last canopy spill half a spacing beyond its trunk; slots
    between the first and last tree are kept, fruitless or not)"""
    max_tree_distance_m: float | None = Field(None, gt=0)
    """layout trees: apples farther than this from every tree of their row get no tree [m]; unset: no limit"""


class HarvestConfig(StageConfig):
    """An optional harvest CSV: per-row (or per-tree) counts and/or mass, compared like the paper's Table A1."""

    path: str | None = None
    """CSV file, relative to the run's raw folder unless absolute; unset: no harvest comparison"""
    row_column: str = "row"
    """CSV column with the row label (matched to rows.name, then to rows.row_id)"""
    tree_column: str | None = None
    """CSV column with the tree label for per-tree harvests (matched to trees.name); unset: per-row"""
    count_column: str | None = "apples"
    """CSV column with harvested apple counts (unset or absent column: no count comparison)"""
    mass_column: str | None = "kg"
    """CSV column with harvested mass in kg (unset or absent column: no mass comparison)"""


class SizeConfig(StageConfig):
    """Per-apple radius from box sizes and depths (paper eqs. 32-35)."""

    top_views: int = Field(15, ge=1)
    """views with the largest boxes whose per-view radius is median-combined [-] (paper: 15)"""
    rank_by: Literal["box", "depth"] = "box"
    """which views are the 'largest': by observed box area (the paper; noisy boxes bias the radius upwards because
    the selection favours boxes measured too large) or by smallest landmark depth (same intent, no such bias)"""
    views: Literal["inliers", "all"] = "inliers"
    """which observations may size an apple: RANSAC inliers of its triangulation, or all of them"""
    min_depth_m: float = Field(0.05, gt=0)
    """views where the apple is closer than this to the camera plane are not used for size [m]"""
    model: Literal["perspective", "paper"] = "perspective"
    """per-view size model: ``perspective`` inverts the exact silhouette of a sphere seen off the optical axis;
    ``paper`` is eq. 32-33, ``D = w z / fx``, its on-axis limit (it over-sizes fruit away from the image centre:
    by 10 % at 25 deg and 35 % at 45 deg off-axis)"""
    plausible_radius_mm: OrderedRange = (20.0, 60.0)
    """measured radii outside this range (fruit of 40-120 mm diameter) are not an apple's size: boxes merged over a
    cluster or cut by leaves; such landmarks keep their count and take the imputed radius [mm]"""
    border_px: float | None = Field(2.0, ge=0)
    """views whose box comes within this distance of the image border are not used for size: the border cuts
    the fruit [px]; unset: every view counts"""
    detected_only: bool = True
    """only views whose box a detection refreshed in that frame (the tracks' ``source`` 'detected') size an
    apple; a propagated box is an earlier frame's, moved by the flow. Needs the tracks (track.tracks); without
    them every view counts"""
    touch_gap_px: float | None = Field(1.0, ge=0)
    """views whose box comes within this distance of another tracked box of the same frame (a cluster's merged
    box, or one its neighbour cuts) are not used for size, unless the apple has no other view [px]; unset: off"""
    score_slope: float | None = None
    """the detector's box-size response to its score, ``d ln(box) / d score`` [1/score]: boxes are scaled to
    what they would be at score 1 (:mod:`stages.yieldmap.box_response`); unset: measured by the run itself as
    the within-apple slope of the view radius on the score (no truth needed); 0: no correction"""
    box_scale: float = Field(1.0, gt=0)
    """the detector's box over the fruit's silhouette at score 1 [-]: boxes are divided by it. 1 for boxes on
    the fruit's outline (the paper's YOLO); a setting of the detector, chosen on a calibration twin"""


class PlausibilityConfig(StageConfig):
    """Size outliers by the run's own size distribution (see :mod:`stages.yieldmap.plausibility`)."""

    max_robust_z: float | None = Field(5.0, gt=0)
    """measured apples whose log-volume lies more than this many robust standard deviations (1.4826 MAD) from
    the median take the imputed size [-]; unset: off. 5, not Iglewicz and Hoaglin's 3.5 for normal data: fruit
    radii are close to normal with a CV of ~9 %, which makes the log-volume's lower tail long (a 29 mm apple of
    a 40 +- 3.5 mm block has z = ln(29/40) / 0.0875 = -3.7, a real fruit); at 5 a normal block's false flags are
    below 1 in 10^4 (r < 26 mm, 4 sd), while a box merged over two fruit (1.5-2x the radius: ln-shift 0.4-0.7 in
    ln r) lies 5-8 sd out"""


class GradesConfig(StageConfig):
    """Size grades by fruit diameter, like a packing house's sizer (see :mod:`stages.yieldmap.grades`)."""

    edges_mm: tuple[float, ...] = (65.0, 70.0, 75.0, 80.0)
    """ascending bin edges of the diameter [mm]: grades < 65, 65-70, 70-75, 75-80 and > 80 mm by default"""
    fruit_cv: float | None = Field(None, gt=0, lt=1)
    """the block's fruit-size spread, robust CV of the diameters [-] (packing-house records); set: the summary
    also gives the block's grade distribution with the measurement noise removed; unset: only the measured one"""

    @model_validator(mode="after")
    def _ascending(self) -> "GradesConfig":
        e = self.edges_mm
        if not e or any(b <= a for a, b in zip(e[:-1], e[1:])):
            raise ValueError(f"grade edges must be one or more strictly ascending diameters [mm], got {list(e)}")
        return self


class ZonesConfig(StageConfig):
    """Yield zones: grid cells with fruit classed low / medium / high by kg per m^2 (:mod:`stages.yieldmap.zones`)."""

    method: Literal["quantiles", "jenks"] = "quantiles"
    """class breaks: equal-count 'quantiles' or Fisher-Jenks natural breaks 'jenks'"""


class CropLoadConfig(StageConfig):
    """Crop load per tree: apples per cm^2 of trunk cross-sectional area (:mod:`stages.yieldmap.cropload`)."""

    trunk_source: Literal["layout", "none"] = "layout"
    """where trunk diameters come from: the layout file's ``yieldmap.rows.trunk_field`` column, or nowhere"""


class EvaluationConfig(StageConfig):
    """Synthetic runs: comparison with the twin's ground truth."""

    min_visible_frames: int = Field(5, ge=1)
    """true apples labelled in at least this many frames are the reference of the count and mass evaluation
    [frames] (paper: minimum track length 5)"""
    match_radius_m: float = Field(0.25, gt=0)
    """a landmark matches a true apple closer than this [m] (about one fruit diameter)"""
    tree_tolerance_m: float = Field(0.2, gt=0)
    """a true tree counts as found when a map tree lies within this distance [m] (issue 16: 0.2 m)"""
    identity_min_iou: float = Field(0.1, gt=0, le=1)
    """identity evaluation: an observation's box is on the true apple whose labelled box in that frame it
    overlaps most, if at least at this IoU [1]. The twin's apple boxes are ~13 px: a tracked box shifted by
    half its width from the labelled one still has IoU 1/3, one by 0.8 widths about 0.1, and the majority
    over a landmark's observations (median ~18) decides; the MOT convention's 0.5 would call a landmark
    whose boxes trail its apple by 4 px (a third of a box) spurious"""


class YieldConfig(StageConfig):
    """Yield: radius, volume and mass per apple with intervals; grid, row and tree totals; harvest comparison."""

    size: SizeConfig = SizeConfig()
    """fruit radius from the largest-box views"""
    density: DensityConfig = DensityConfig()
    """bulk density from the reference fruit, and its sensitivity range"""
    uncertainty: UncertaintyConfig = UncertaintyConfig()
    """Monte Carlo propagation of landmark and box-size uncertainty"""
    grid: GridConfig = GridConfig()
    """the density / mass grid"""
    rows: RowsConfig = RowsConfig()
    """rows and trees: layout file or inference from the landmarks"""
    harvest: HarvestConfig = HarvestConfig()
    """comparison with harvest counts and calibrated estimate"""
    plausibility: PlausibilityConfig = PlausibilityConfig()
    """size outliers by the size distribution"""
    grades: GradesConfig = GradesConfig()
    """size grades by diameter"""
    zones: ZonesConfig = ZonesConfig()
    """yield zones of the grid"""
    crop_load: CropLoadConfig = CropLoadConfig()
    """crop load per tree (trunk cross-sectional area)"""
    evaluation: EvaluationConfig = EvaluationConfig()
    """evaluation against the synthetic twin's ground truth"""
