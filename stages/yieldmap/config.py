"""Configuration of the yield stage (run config section ``yieldmap``; the former name ``yield`` is accepted)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from stages.config import StageConfig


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
        if self.min_kg_m3 > self.max_kg_m3:
            raise ValueError(f"density range is empty: min_kg_m3 {self.min_kg_m3} > max_kg_m3 {self.max_kg_m3}")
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


class RowsConfig(StageConfig):
    """Rows and trees: read from a layout file when given, otherwise inferred from the landmarks."""

    layout: str | None = None
    """GeoPackage / GeoJSON of row lines or tree points, relative to the run's raw folder unless absolute;
    unset: infer rows and trees from the landmarks"""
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
    """inferred rows: id of the first row (rows are numbered across the block from there)"""
    reverse_numbering: bool = False
    """inferred rows are numbered from west to east when they run within 45 deg of north-south, from south to
    north otherwise; true numbers them the other way"""
    max_row_distance_m: float | None = Field(None, gt=0)
    """apples farther than this from every row line get no row [m]; unset: every apple goes to its nearest row"""
    tree_spacing_m: float = Field(1.0, gt=0)
    """distance between trees along a row [m] (the site's planting: ~1 m; not given in the paper)"""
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
    plausible_radius_mm: tuple[float, float] = (20.0, 60.0)
    """measured radii outside this range (fruit of 40-120 mm diameter) are not an apple's size: boxes merged over a
    cluster or cut by leaves; such landmarks keep their count and take the imputed radius [mm]"""
    border_px: float | None = Field(2.0, ge=0)
    """views whose box comes within this distance of the image border are not used for size: the border cuts
    the fruit [px]; unset: every view counts"""


class EvaluationConfig(StageConfig):
    """Synthetic runs: comparison with the twin's ground truth."""

    min_visible_frames: int = Field(5, ge=1)
    """true apples labelled in at least this many frames are the reference of the count and mass evaluation
    [frames] (paper: minimum track length 5)"""
    match_radius_m: float = Field(0.25, gt=0)
    """a landmark matches a true apple closer than this [m] (about one fruit diameter)"""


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
    evaluation: EvaluationConfig = EvaluationConfig()
    """evaluation against the synthetic twin's ground truth"""
