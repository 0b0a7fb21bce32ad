"""File-level Parquet metadata every artifact carries: column docs and units, and GeoParquet for WKB columns.

Arrow keeps a field's metadata (``doc``, ``unit``, ``frame`` of :class:`schemas.table.Column`) only inside
the serialised Arrow schema (``ARROW:schema``), which pyarrow reads but DuckDB, Spark or parquet-tools do
not. So the writer adds plain key-value pairs to the file footer, derived from the same Column definitions:

- ``orchard.table.doc``: the table's description;
- ``orchard.column.<name>.doc`` / ``.unit`` / ``.frame``: each column's description, unit and frame (unit
  and frame only where declared);
- ``geo``: GeoParquet 1.1 metadata for binary columns named ``*_wkb`` (WKB geometries), with the CRS as
  PROJJSON when the table says which EPSG code its ``projected`` frame is (schema metadata
  ``orchard.crs_epsg``, which the runner sets from the run's ``georef.json``), else ``null`` (GeoParquet's
  "undefined CRS").

DuckDB shows them with ``SELECT decode(key), decode(value) FROM parquet_kv_metadata('file.parquet')``.
"""

from __future__ import annotations

import json

import pyarrow as pa

from schemas.table import TableSchema

CRS_KEY = b"orchard.crs_epsg"
GEOPARQUET_VERSION = "1.1.0"


def _projjson(epsg: int) -> dict:
    from pyproj import CRS

    return CRS.from_epsg(epsg).to_json_dict()


def geo_columns(schema: TableSchema) -> list:
    """The schema's WKB geometry columns (binary, named ``*_wkb``)."""
    return [c for c in schema.columns if c.name.endswith("_wkb") and pa.types.is_binary(c.type)]


def geo_metadata(schema: TableSchema, crs_epsg: int | None) -> dict | None:
    """GeoParquet metadata of the table's WKB columns, or None when it has none."""
    cols = geo_columns(schema)
    if not cols:
        return None
    crs = _projjson(crs_epsg) if crs_epsg is not None else None
    return {"version": GEOPARQUET_VERSION, "primary_column": cols[0].name,
            "columns": {c.name: {"encoding": "WKB", "geometry_types": [], "crs": crs,
                                 "description": c.doc} for c in cols}}


def file_metadata(schema: TableSchema, given: dict[bytes, bytes] | None = None) -> dict[bytes, bytes]:
    """The key-value metadata of an artifact of ``schema``: the schema's own keys plus docs, units and geo.

    ``given``: the schema metadata of the table the stage returned (its ``orchard.crs_epsg`` is kept).
    """
    kv: dict[str, str] = {k.decode(): v.decode() for k, v in (schema.arrow().metadata or {}).items()}
    kv["orchard.table.doc"] = schema.doc
    for c in schema.columns:
        kv[f"orchard.column.{c.name}.doc"] = c.doc
        if c.unit:
            kv[f"orchard.column.{c.name}.unit"] = c.unit
        if c.frame:
            kv[f"orchard.column.{c.name}.frame"] = c.frame
    epsg = None
    if given and CRS_KEY in given:
        epsg = int(given[CRS_KEY])
        kv[CRS_KEY.decode()] = str(epsg)
    geo = geo_metadata(schema, epsg)
    if geo is not None:
        kv["geo"] = json.dumps(geo)
    return {k.encode(): v.encode() for k, v in kv.items()}
