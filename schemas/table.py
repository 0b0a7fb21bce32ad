"""Arrow table schemas with units and frames, checked when an artifact is written and read.

A :class:`TableSchema` lists its columns in order; each :class:`Column` carries
its Arrow type, unit (``m``, ``px``, ``ns``, ``deg``...) and reference frame
(``enu``, ``camera``, ``image``...). The unit and frame travel into the Parquet
file as field metadata so other tools see them too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from schemas.errors import SchemaError


@dataclass(frozen=True)
class Column:
    """One column of an artifact table."""

    name: str
    type: pa.DataType
    doc: str
    unit: str = ""
    frame: str = ""
    nullable: bool = False

    def arrow_field(self) -> pa.Field:
        meta = {"doc": self.doc}
        if self.unit:
            meta["unit"] = self.unit
        if self.frame:
            meta["frame"] = self.frame
        return pa.field(self.name, self.type, nullable=self.nullable, metadata=meta)


def enu_xyz(what: str, prefix: str = "") -> tuple[Column, ...]:
    """The three float64 columns ``{prefix}x_m, y_m, z_m`` of a position in local ENU: '{what} east/north/up'."""
    return tuple(Column(f"{prefix}{a}_m", pa.float64(), f"{what} {d}", unit="m", frame="enu")
                 for a, d in (("x", "east"), ("y", "north"), ("z", "up")))


@dataclass(frozen=True)
class TableSchema:
    """The schema of one Parquet artifact: named, ordered, documented columns."""

    name: str
    doc: str
    columns: tuple[Column, ...]
    version: int = 1
    _by_name: Mapping[str, Column] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [c.name for c in self.columns]
        if len(set(names)) != len(names):
            raise SchemaError(f"schema {self.name!r} declares a column twice: {names}")
        object.__setattr__(self, "_by_name", {c.name: c for c in self.columns})

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]

    def column(self, name: str) -> Column:
        return self._by_name[name]

    def arrow(self) -> pa.Schema:
        """The Arrow schema, with this schema's name and version in its metadata."""
        return pa.schema(
            [c.arrow_field() for c in self.columns],
            metadata={"orchard.schema": self.name, "orchard.schema_version": str(self.version)},
        )

    def empty(self) -> pa.Table:
        return self.arrow().empty_table()

    def table(self, columns: Mapping[str, Any], where: str = "") -> pa.Table:
        """Build a validated table from a mapping of column name to array-like.

        Missing nullable columns are filled with nulls; extra keys are an error.
        """
        extra = set(columns) - set(self.names)
        if extra:
            raise SchemaError(f"{where or self.name}: unknown column(s) {sorted(extra)} for schema {self.name!r}")
        n = None
        for v in columns.values():
            n = len(v)
            break
        arrays = []
        for c in self.columns:
            if c.name in columns:
                arrays.append(_to_arrow(columns[c.name], c, where or self.name))
            elif c.nullable:
                arrays.append(pa.nulls(n or 0, type=c.type))
            else:
                raise SchemaError(f"{where or self.name}: missing required column {c.name!r} of schema {self.name!r}")
        return pa.Table.from_arrays(arrays, schema=self.arrow())

    def validate(self, table: pa.Table | pa.RecordBatch, where: str = "") -> pa.Table:
        """Return ``table`` conformed to this schema, or raise :class:`SchemaError`.

        Column names and order must match. A column whose type differs is cast
        when the cast is safe (no overflow, no truncation); otherwise the error
        names the column, both types and the artifact.
        """
        where = where or self.name
        if isinstance(table, pa.RecordBatch):
            table = pa.Table.from_batches([table])
        got = table.column_names
        if got != self.names:
            missing = [n for n in self.names if n not in got]
            extra = [n for n in got if n not in self.names]
            raise SchemaError(
                f"{where}: columns do not match schema {self.name!r}: missing {missing}, unexpected {extra}"
                + ("" if missing or extra else f", order {got} != {self.names}")
            )
        arrays = []
        for c, col in zip(self.columns, table.columns):
            if not col.type.equals(c.type):
                try:
                    col = col.cast(c.type, safe=True)
                except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
                    raise SchemaError(
                        f"{where}: column {c.name!r} has type {col.type}, schema {self.name!r} wants {c.type}: {exc}"
                    ) from None
            if not c.nullable and col.null_count:
                raise SchemaError(f"{where}: column {c.name!r} has {col.null_count} null value(s) but is not nullable")
            arrays.append(col)
        return pa.Table.from_arrays(arrays, schema=self.arrow())

    def check_file(self, schema: pa.Schema, where: str) -> None:
        """Check the schema stored in a Parquet file against this one (names and types)."""
        names = schema.names
        if names != self.names:
            raise SchemaError(f"{where}: file columns {names} do not match schema {self.name!r} columns {self.names}")
        for c in self.columns:
            t = schema.field(c.name).type
            if not t.equals(c.type):
                raise SchemaError(f"{where}: column {c.name!r} is stored as {t}, schema {self.name!r} wants {c.type}")


def _to_arrow(values: Any, col: Column, where: str) -> pa.Array:
    try:
        if isinstance(values, (pa.Array, pa.ChunkedArray)):
            arr = values
        elif isinstance(values, np.ndarray) and values.ndim == 2 and pa.types.is_fixed_size_list(col.type):
            flat = pa.array(np.ascontiguousarray(values).reshape(-1), type=col.type.value_type)
            arr = pa.FixedSizeListArray.from_arrays(flat, col.type.list_size)
        else:
            arr = pa.array(values, type=col.type)  # NaN stays NaN (a value), None becomes null
        if not arr.type.equals(col.type):
            arr = arr.cast(col.type, safe=True)
        return arr
    except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError, TypeError, ValueError) as exc:
        raise SchemaError(f"{where}: column {col.name!r} cannot be stored as {col.type}: {exc}") from None


@dataclass(frozen=True)
class TableRef:
    """A picklable handle to a validated Parquet artifact, read lazily in parts.

    Stages that process large tables (frames, LiDAR) receive a ``TableRef`` and
    read only the row groups or columns a partition needs, so the driver never
    holds the whole table and a Dask worker reads its own part.
    """

    path: str
    schema: TableSchema

    def _file(self) -> pq.ParquetFile:
        try:
            f = pq.ParquetFile(self.path)
        except (OSError, pa.ArrowInvalid) as exc:
            raise SchemaError(f"{self.path}: cannot read Parquet artifact {self.schema.name!r}: {exc}") from None
        self.schema.check_file(f.schema_arrow, self.path)
        return f

    @property
    def num_rows(self) -> int:
        return self._file().metadata.num_rows

    @property
    def num_row_groups(self) -> int:
        return self._file().metadata.num_row_groups

    def read(self, columns: Sequence[str] | None = None, row_groups: Sequence[int] | None = None) -> pa.Table:
        f = self._file()
        if row_groups is None:
            t = f.read(columns=list(columns) if columns else None)
        else:
            t = f.read_row_groups(list(row_groups), columns=list(columns) if columns else None)
        return t if columns else self.schema.validate(t, self.path)

    def iter_batches(self, batch_size: int = 256, columns: Sequence[str] | None = None) -> Iterator[pa.RecordBatch]:
        yield from self._file().iter_batches(batch_size=batch_size, columns=list(columns) if columns else None)


def read_table(path: str, schema: TableSchema) -> pa.Table:
    """Read a whole Parquet artifact and check it against its schema."""
    return TableRef(str(path), schema).read()
