"""The ``hazards`` layer of ``yield_map.gpkg``: the branch capsules whose clearance is below the hazard threshold.

Each hazard is its capsule's centreline, start to end, as a 2-D line in the run's projected CRS (heights stay in
the attributes ``start_z_m``/``end_z_m``, ENU); the attributes are the ``branch_capsules`` columns
(:data:`schemas.branches.CAPSULES`) but ``hazard``, with their units as field aliases. Its default style in
``layer_styles`` is graduated by ``clearance_m``: dark red for the branches deepest in the swept volume, lighter
up to the threshold (:func:`clearance_classes`).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from schemas.branches import CAPSULES
from stages.common.frames import RunFrames
from stages.export.colors import Classes, ramp
from stages.export.styles import (
    graduated_qml,
    graduated_sld,
    layer_style_rows,
    with_aliases,
)

log = logging.getLogger(__name__)

LAYER = "hazards"
GEOM = "geom"
LINE_MM = 1.4
"""line width of a hazard on screen [mm]"""


def clearance_classes(clearance_m: np.ndarray, margin_m: float) -> Classes:
    """Classes of the hazards' clearance d [m]: ``(min, -m]`` (the branch itself, not only its margin, inside
    the swept volume), ``(-m, -m/2]``, ``(-m/2, max]``; edges outside the data are dropped, colours dark red
    (deepest) to light (closest to the threshold)."""
    d = np.asarray(clearance_m, np.float64)
    d = d[np.isfinite(d)]
    if not len(d):
        return Classes(np.array([-margin_m, 0.0]), ramp("Reds", 1))
    lo, hi = float(d.min()), float(d.max())
    inner = [e for e in (-margin_m, -margin_m / 2) if lo < e < hi]
    edges = np.array([lo, *inner, hi]) if hi > lo else np.array([lo - 1e-6, hi + 1e-6])
    return Classes(edges, ramp("Reds", len(edges) - 1)[::-1])


def hazard_rows(capsules: pa.Table) -> pa.Table:
    """The capsules flagged ``hazard`` (clearance below ``branches.vehicle.hazard_clearance_m``), closest first
    (ties by capsule id), without the flag."""
    t = capsules.filter(pc.equal(capsules.column("hazard"), True))
    return t.sort_by([("clearance_m", "ascending"), ("capsule_id", "ascending")]).drop_columns(["hazard"])


def _lines(frames: RunFrames, t: pa.Table) -> pa.Array:
    import shapely

    if t.num_rows == 0:
        return pa.array([], pa.binary())
    ends = [frames.enu_to_projected(np.stack([t.column(f"{e}_{ax}_m").to_numpy() for ax in "xyz"], 1))
            for e in ("start", "end")]
    return pa.array(shapely.to_wkb(shapely.linestrings(np.stack(ends, 1))), pa.binary())


def _style(t: pa.Table, margin_m: float) -> tuple[str, str]:
    cls = clearance_classes(t.column("clearance_m").to_numpy(), margin_m)
    aliases = {c.name: f"{c.name} [{c.unit}]" for c in CAPSULES.columns if c.unit and c.name in t.column_names}
    qml = with_aliases(graduated_qml("clearance_m", cls, "line", size_mm=LINE_MM, label_unit="m"), aliases)
    return qml, graduated_sld(LAYER, "clearance_m", cls, "line", LINE_MM)


def append_hazards(gpkg: Path, frames: RunFrames, capsules: pa.Table, margin_m: float) -> int:
    """Append the ``hazards`` layer and its default style to an existing GeoPackage; returns its feature count.
    ``margin_m`` is the branches stage's margin m of Eq. 6 [m] (the style's class edges)."""
    import pyogrio

    t = hazard_rows(capsules)
    geom = pa.field(GEOM, pa.binary(), metadata={b"ARROW:extension:name": b"geoarrow.wkb"})
    layer = t.append_column(geom, _lines(frames, t))
    pyogrio.write_arrow(layer, gpkg, layer=LAYER, driver="GPKG", geometry_name=GEOM, geometry_type="LineString",
                        crs=f"EPSG:{frames.crs_epsg}", append=True, layer_options={"FID": "fid"})
    qml, sld = _style(t, margin_m)
    desc = ("branch hazards: capsule centrelines with clearance below the threshold, graduated by clearance_m "
            "(darker: deeper in the swept volume)")
    rows = layer_style_rows([(LAYER, qml, sld, desc)], GEOM)
    pyogrio.write_arrow(pa.Table.from_pylist(rows), gpkg, layer="layer_styles", driver="GPKG", append=True)
    log.info("export: %s gains hazards (%d of %d capsules)", Path(gpkg).name, t.num_rows, capsules.num_rows)
    return t.num_rows
