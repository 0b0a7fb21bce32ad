"""``docs/DATA.md``: the data dictionary of every artifact table, generated from the schemas in ``schemas/``.

Each :class:`schemas.table.TableSchema` of the schema modules becomes a section: its description, the stage
that writes it (from the DAG) and where, and a table of its columns (type, unit, frame, nullable,
description). ``orchard docs data`` writes the file; a test holds the checked-in file equal to
:func:`render`, so the dictionary cannot drift from the schemas.
"""

from __future__ import annotations

import importlib

import pyarrow as pa

from schemas.table import TableSchema

MODULES = ("schemas.sensors", "schemas.georef", "schemas.perception", "schemas.landmarks", "schemas.branches",
           "schemas.yieldmap",
           "schemas.ground_truth")
"""the schema modules whose tables the dictionary lists, in pipeline order"""

HEADER = """# Data dictionary

Generated from `schemas/` by `orchard docs data` (do not edit by hand; a test checks that it is current).

Every table below is a Parquet artifact under `data/artifacts/<RUN>/<stage>/<table>.parquet`, except the
ground-truth tables, which the twin writes under `data/artifacts/<RUN>/simulate/truth/`. Each file carries
the column descriptions, units and frames twice: in the Arrow schema (pyarrow shows them as field metadata)
and as plain Parquet key-value pairs `orchard.column.<name>.doc|unit|frame` that any Parquet reader shows,
for example DuckDB:

```sql
SELECT decode(key) AS key, decode(value) AS value FROM parquet_kv_metadata('rows.parquet');
```

Tables with WKB geometry columns (`*_wkb`) also carry GeoParquet 1.1 metadata (`geo`).

Frames: `enu` is the run's local East-North-Up frame (origin in `georef.json`); `projected` the run's
projected CRS (`crs_epsg` in `georef.json`); `wgs84` geodetic latitude/longitude and ellipsoidal height;
`camera` the camera frame (x right, y down, z forward); `image` pixel coordinates.
"""


def _type(t: pa.DataType) -> str:
    return str(t).replace("|", "\\|")


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def schemas() -> list[tuple[str, TableSchema]]:
    """Every table schema of :data:`MODULES` as ``(module, schema)``, in module then declaration order."""
    out, seen = [], set()
    for name in MODULES:
        mod = importlib.import_module(name)
        for value in vars(mod).values():
            if isinstance(value, TableSchema) and value.name not in seen:
                seen.add(value.name)
                out.append((name, value))
    return out


def producers() -> dict[str, list[str]]:
    """Schema name -> the ``stage.output`` artifacts written with it (from the DAG)."""
    from pipeline.graph import DAG

    out: dict[str, list[str]] = {}
    for spec in DAG.specs.values():
        for o in spec.outputs:
            if o.kind == "table":
                out.setdefault(o.schema.name, []).append(f"{spec.name}.{o.name}")
    return out


def render() -> str:
    """The text of ``docs/DATA.md``."""
    made = producers()
    parts = [HEADER]
    for module, s in schemas():
        where = ", ".join(f"`{a}`" for a in made.get(s.name, [])) or "the twin's truth folder (evaluation only)"
        parts.append(f"\n## `{s.name}`\n\n{_cell(s.doc)}\n\nWritten as: {where}. Declared in `{module}` "
                     f"(schema version {s.version}).\n\n| column | type | unit | frame | nullable | description |\n"
                     "|---|---|---|---|---|---|\n")
        parts.append("".join(f"| `{c.name}` | {_type(c.type)} | {c.unit} | {c.frame} | {'yes' if c.nullable else ''} "
                             f"| {_cell(c.doc)} |\n" for c in s.columns))
    return "".join(parts)
