"""Schemas of the yield stage: apples with size and mass, the mass grid, rows and trees.

Three frames appear here. ``enu`` is the run's local East-North-Up frame (origin
in ``georef.json``); ``projected`` is the run's projected CRS (``crs_epsg`` in
``georef.json`` and ``yield_summary.json``, the UTM zone of the origin unless
configured), in which the grid is laid out and GIS layers are written;
``wgs84`` is geodetic latitude/longitude and ellipsoidal height.

Mass intervals (``*_lo_*``, ``*_hi_*``) combine the measurement interval of the
volume (Monte Carlo over landmark covariance and box-size noise) with the
bulk-density sensitivity range: ``lo = rho_min * V_lo`` and ``hi = rho_max * V_hi``
(see :mod:`stages.yieldmap.uncertainty`). Nominal masses use the reference density.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

_ENU = (
    Column("x_m", pa.float64(), "east", unit="m", frame="enu"),
    Column("y_m", pa.float64(), "north", unit="m", frame="enu"),
)
_PROJ = (
    Column("easting_m", pa.float64(), "easting in the run's projected CRS", unit="m", frame="projected"),
    Column("northing_m", pa.float64(), "northing in the run's projected CRS", unit="m", frame="projected"),
)
_LATLON = (
    Column("latitude_deg", pa.float64(), "geodetic latitude", unit="deg", frame="wgs84"),
    Column("longitude_deg", pa.float64(), "geodetic longitude", unit="deg", frame="wgs84"),
)


def _totals(what: str) -> tuple[Column, ...]:
    return (
        Column("count", pa.int64(), f"apples in the {what}"),
        Column("mass_kg", pa.float64(), f"nominal mass of the apples in the {what} (reference density)", unit="kg"),
        Column("mass_lo_kg", pa.float64(), f"lower end of the {what}'s mass interval", unit="kg"),
        Column("mass_hi_kg", pa.float64(), f"upper end of the {what}'s mass interval", unit="kg"),
    )


APPLES = TableSchema(
    "apples",
    "One row per refined apple landmark: position in three frames, radius, volume, mass with interval,"
    " and the row, tree and grid cell it belongs to.",
    (
        Column("apple_id", pa.int64(), "landmark id (landmarks_refined.track_id)"),
        *_ENU,
        Column("z_m", pa.float64(), "up", unit="m", frame="enu"),
        *_PROJ,
        *_LATLON,
        Column("altitude_m", pa.float64(), "height above the WGS84 ellipsoid", unit="m", frame="wgs84"),
        Column("radius_mm", pa.float64(), "radius: median over the size views of each box's radius (box scaled to the fruit's silhouette)", unit="mm"),
        Column("radius_sd_mm", pa.float64(), "standard deviation of the radius (Monte Carlo)", unit="mm"),
        Column("diameter_mm", pa.float64(), "fruit diameter, twice the radius (the packing house's size)", unit="mm"),
        Column("grade", pa.string(), "size grade of the diameter, labelled by its bin in mm ('<65', '65-70', ...,"
               " '>80'; bins yieldmap.grades.edges_mm)"),
        Column("radius_source", pa.string(), "'measured' (from its views), 'imputed' (no usable view), "
               "'implausible' (measured outside yield.size.plausible_radius_mm) or 'outlier' (measured, but its "
               "log-volume lies beyond yieldmap.plausibility.max_robust_z robust standard deviations of the run's "
               "measured apples); imputed radii, and those of implausible and outlier apples, are the median of "
               "the measured ones"),
        Column("size_z", pa.float64(), "robust z-score of the measured log-volume: (ln V - median) / (1.4826 MAD)"
               " over the measured apples (null: no measured size)", nullable=True),
        Column("n_size_views", pa.int32(), "views used for the radius (detected boxes clear of the border and of other boxes, in front of the camera)"),
        Column("depth_m", pa.float64(), "median depth of the landmark in the size views' cameras (null: no size "
               "view, radius imputed)", unit="m", frame="camera", nullable=True),
        Column("depth_sd_m", pa.float64(), "standard deviation of that depth from the landmark covariance (null: no "
               "size view)", unit="m", nullable=True),
        Column("volume_cm3", pa.float64(), "sphere volume 4/3 pi r^3", unit="cm^3"),
        Column("mass_g", pa.float64(), "nominal mass: reference density times volume", unit="g"),
        Column("mass_lo_g", pa.float64(), "lower end of the mass interval", unit="g"),
        Column("mass_hi_g", pa.float64(), "upper end of the mass interval", unit="g"),
        Column("n_obs", pa.int32(), "observations (reprojection factors) of the landmark"),
        Column("reproj_px", pa.float32(), "median reprojection error after refinement", unit="px"),
        Column("row_id", pa.int32(), "orchard row (rows.row_id); null when farther than the assignment limit",
               nullable=True),
        Column("tree_id", pa.int64(), "tree (trees.tree_id); null when not assigned", nullable=True),
        Column("cell_id", pa.int64(), "grid cell (grid.cell_id)"),
    ),
)

GRID = TableSchema(
    "grid",
    "Square cells of side size_m aligned to multiples of size_m in the projected CRS; every surveyed cell"
    " (within the survey radius of the trajectory, or holding an apple), empty ones included.",
    (
        Column("cell_id", pa.int64(), "ix * 2^32 + (iy mod 2^32): unique for the grid size"),
        Column("ix", pa.int64(), "column index: floor(easting / size_m)"),
        Column("iy", pa.int64(), "row index: floor(northing / size_m)"),
        Column("easting_min_m", pa.float64(), "west edge", unit="m", frame="projected"),
        Column("northing_min_m", pa.float64(), "south edge", unit="m", frame="projected"),
        Column("size_m", pa.float64(), "cell side", unit="m", frame="projected"),
        Column("latitude_deg", pa.float64(), "latitude of the cell centre", unit="deg", frame="wgs84"),
        Column("longitude_deg", pa.float64(), "longitude of the cell centre", unit="deg", frame="wgs84"),
        *_totals("cell"),
        Column("apples_per_m2", pa.float64(), "count / cell area", unit="1/m^2"),
        Column("kg_per_m2", pa.float64(), "nominal mass / cell area", unit="kg/m^2"),
        Column("zone", pa.string(), "yield zone of the cell: 'low', 'medium' or 'high' (classes of kg_per_m2 over"
               " the cells holding fruit, by yieldmap.zones.method); null for cells without fruit", nullable=True),
    ),
)

ROWS = TableSchema(
    "rows",
    "Orchard rows (from the layout file or inferred from the landmarks) with their totals and, when a"
    " harvest file is given, the harvest and the calibrated estimate.",
    (
        Column("row_id", pa.int32(), "row number, 1-based, in order across the rows"),
        Column("name", pa.string(), "row label (layout attribute, or 'row <id>' when inferred)"),
        Column("source", pa.string(), "'layout' or 'inferred'"),
        Column("x0_m", pa.float64(), "row start east", unit="m", frame="enu"),
        Column("y0_m", pa.float64(), "row start north", unit="m", frame="enu"),
        Column("x1_m", pa.float64(), "row end east", unit="m", frame="enu"),
        Column("y1_m", pa.float64(), "row end north", unit="m", frame="enu"),
        Column("length_m", pa.float64(), "row line length", unit="m"),
        Column("azimuth_deg", pa.float64(), "direction start -> end, clockwise from ENU north", unit="deg"),
        Column("geometry_wkb", pa.binary(), "row line as WKB LineString in the projected CRS", frame="projected"),
        *_totals("row"),
        Column("kg_per_m", pa.float64(), "nominal mass per metre of row", unit="kg/m"),
        Column("harvest_count", pa.int64(), "harvested apples (harvest file; null when not supplied)", nullable=True),
        Column("harvest_kg", pa.float64(), "harvested mass (harvest file; null when not supplied)", unit="kg",
               nullable=True),
        Column("calibrated_count", pa.float64(), "count times the scale fitted on the harvested rows (null without a"
               " harvest file)", nullable=True),
        Column("calibrated_kg", pa.float64(), "mass times the mass scale fitted on the harvested rows", unit="kg",
               nullable=True),
    ),
)

TREES = TableSchema(
    "trees",
    "Trees (from the layout file or placed along the rows at the tree spacing) with their totals.",
    (
        Column("tree_id", pa.int64(), "row_id * 10000 + position along the row (1-based)"),
        Column("row_id", pa.int32(), "rows.row_id"),
        Column("name", pa.string(), "tree label (layout attribute, or '<row>-<position>')"),
        Column("source", pa.string(), "'layout' or 'inferred'"),
        *_ENU,
        *_PROJ,
        *_LATLON,
        *_totals("tree"),
        Column("diameter_mean_mm", pa.float64(), "mean fruit diameter of the tree's apples (null: no apple)",
               unit="mm", nullable=True),
        Column("trunk_diameter_mm", pa.float64(), "trunk diameter (layout file column; null: unknown)", unit="mm",
               nullable=True),
        Column("tcsa_cm2", pa.float64(), "trunk cross-sectional area pi d^2 / 4 (null: trunk diameter unknown)",
               unit="cm^2", nullable=True),
        Column("fruit_per_tcsa_cm2", pa.float64(), "crop load: apples per cm^2 of trunk cross-sectional area (null:"
               " TCSA unknown)", unit="1/cm^2", nullable=True),
    ),
)

SIZE_GRADES = TableSchema(
    "size_grades",
    "Size-grade distribution of the apples like a packing house's: counts and mass per diameter bin, for the"
    " block and for each row (every grade of every row, empty ones included).",
    (
        Column("scope", pa.string(), "'block' (every apple of the run) or 'row' (the apples of row_id)"),
        Column("row_id", pa.int32(), "rows.row_id (null for the block)", nullable=True),
        Column("grade", pa.string(), "grade label: '<lo', 'lo-hi' or '>hi' in mm (apples.grade)"),
        Column("lo_mm", pa.float64(), "lower diameter bound, inclusive (null: open below)", unit="mm",
               nullable=True),
        Column("hi_mm", pa.float64(), "upper diameter bound, exclusive (null: open above)", unit="mm",
               nullable=True),
        Column("count", pa.int64(), "apples in the grade"),
        Column("mass_kg", pa.float64(), "nominal mass of those apples (reference density)", unit="kg"),
    ),
)
