"""Parquet artifacts carry docs, units and GeoParquet metadata that readers other than pyarrow see."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet  # noqa: F401  (pa.parquet)
import pytest

from pipeline.parquet_meta import CRS_KEY, file_metadata
from pipeline.store import ArtifactStore
from schemas import yieldmap as ys


def _rows_table(n: int = 2) -> pa.Table:
    import shapely

    cols = {}
    for c in ys.ROWS.columns:
        if c.name == "geometry_wkb":
            cols[c.name] = [shapely.to_wkb(shapely.linestrings([[500000.0 + i, 6.8e6], [500000.0 + i, 6.8e6 + 9]]))
                            for i in range(n)]
        elif c.nullable:
            continue
        elif pa.types.is_string(c.type):
            cols[c.name] = [f"row {i + 1}" for i in range(n)]
        elif pa.types.is_integer(c.type):
            cols[c.name] = np.arange(1, n + 1)
        else:
            cols[c.name] = np.linspace(0.0, 1.0, n)
    return ys.ROWS.table(cols)


def test_every_column_doc_and_unit_is_a_plain_key_value_pair():
    kv = file_metadata(ys.APPLES)
    for c in ys.APPLES.columns:
        assert kv[f"orchard.column.{c.name}.doc".encode()] == c.doc.encode()
        assert kv.get(f"orchard.column.{c.name}.unit".encode(), b"") == c.unit.encode()
    assert b"geo" not in kv and kv[b"orchard.schema"] == b"apples"


@pytest.mark.parametrize("epsg", [None, 32722])
def test_geoparquet_readers_see_the_geometry_and_its_crs(tmp_path, epsg):
    import geopandas as gpd

    table = _rows_table()
    if epsg is not None:  # the runner tags a WKB table with the run's CRS from georef.json
        table = table.replace_schema_metadata({CRS_KEY: str(epsg).encode()})
    st = ArtifactStore(tmp_path).staging("yieldmap")
    st.write_table("rows", table, ys.ROWS)
    path = st.dir / "rows.parquet"
    geo = json.loads(pa.parquet.read_schema(path).metadata[b"geo"])
    assert geo["primary_column"] == "geometry_wkb" and geo["version"] == "1.1.0"
    df = gpd.read_parquet(path)
    assert (df.crs.to_epsg() if df.crs else None) == epsg
    assert list(df.geometry.geom_type) == ["LineString", "LineString"] and df.geometry.length.tolist() == [9.0, 9.0]
    st.abort()
