"""The artifact store: one folder per stage, written atomically, described by a manifest.

A stage's outputs are written into a staging folder; only when every output
and the manifest are complete is the staging folder swapped in for the old
stage folder (two renames). A stage that fails halfway leaves the previous
folder and manifest untouched. If a crash falls between the two renames the
old folder is restored from ``.trash`` the next time the store is opened.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import ArtifactError, SchemaError
from pipeline.hashing import file_sha256, path_sha256, stat_of
from pipeline.parquet_meta import file_metadata
from schemas.table import TableSchema

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
STORAGE_ERRNOS = frozenset({errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EFBIG})
"""OSErrors that are the machine's state, not a bug: a full, read-only or forbidden disk"""


class ArtifactStore:
    """The artifacts of one run: ``data/artifacts/<RUN>/<stage>/``."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self._recover()

    def stage_dir(self, stage: str) -> Path:
        return self.root / stage

    def manifest(self, stage: str) -> dict | None:
        f = self.stage_dir(stage) / MANIFEST
        if not f.is_file():
            return None
        try:
            return json.loads(f.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ArtifactError(f"{f}: unreadable manifest ({exc}); delete the folder or rerun with --force") from None

    def output_path(self, stage: str, entry: dict) -> Path:
        return self.stage_dir(stage) / entry["file"]

    def staging(self, stage: str) -> "Staging":
        return Staging(self, stage)

    def clear_staging(self) -> int:
        """Delete every staging folder (call only while holding the run's lock: a staging folder then belongs to
        a killed run); returns how many there were."""
        staging = self.root / ".staging"
        if not staging.is_dir():
            return 0
        dirs = [d for d in staging.iterdir()]
        for d in dirs:
            if d.is_dir() and not d.is_symlink():
                shutil.rmtree(d, ignore_errors=True)
            else:
                d.unlink(missing_ok=True)
        return len(dirs)

    def _recover(self) -> None:
        trash = self.root / ".trash"
        if not trash.is_dir():
            return
        for d in sorted(trash.iterdir()):
            stage = d.name.rsplit("-", 1)[0]
            if not self.stage_dir(stage).exists() and (d / MANIFEST).is_file():
                log.warning("restoring %s from an interrupted commit", stage)
                os.replace(d, self.stage_dir(stage))
            else:
                shutil.rmtree(d, ignore_errors=True)


class Staging:
    """Outputs of one stage execution, written under ``.staging/`` until :meth:`commit`."""

    def __init__(self, store: ArtifactStore, stage: str):
        self.store = store
        self.stage = stage
        self.dir = store.root / ".staging" / f"{stage}-{uuid.uuid4().hex[:12]}"
        self.dir.mkdir(parents=True)
        self.outputs: dict[str, dict] = {}
        self._writers: dict[str, tuple[pq.ParquetWriter, TableSchema, Path, list[int]]] = {}

    # tables ---------------------------------------------------------------
    def append_table(self, name: str, chunk: pa.Table | pa.RecordBatch, schema: TableSchema) -> None:
        """Append a chunk to table output ``name`` (one or more row groups)."""
        given = chunk.schema.metadata
        table = schema.validate(chunk, where=f"{self.stage}.{name}")
        if name not in self._writers:
            path = self.dir / f"{name}.parquet"
            arrow = schema.arrow().with_metadata(file_metadata(schema, given))
            writer = pq.ParquetWriter(path, arrow, **_parquet_options(schema))
            self._writers[name] = (writer, schema, path, [0])
        writer, _, _, rows = self._writers[name]
        if table.num_rows:
            writer.write_table(table, row_group_size=max(table.num_rows, 1))
            rows[0] += table.num_rows

    def write_table(self, name: str, table: pa.Table, schema: TableSchema) -> None:
        if name in self._writers or name in self.outputs:
            raise SchemaError(f"{self.stage}: output {name!r} written twice")
        given = table.schema.metadata
        table = schema.validate(table, where=f"{self.stage}.{name}")
        table = table.replace_schema_metadata(file_metadata(schema, given))
        path = self.dir / f"{name}.parquet"
        pq.write_table(table, path, row_group_size=1 << 20, **_parquet_options(schema))
        self._record(name, "table", path, rows=table.num_rows)

    def close_tables(self, expected: dict[str, TableSchema]) -> None:
        for name, (writer, _schema, path, rows) in self._writers.items():
            writer.close()
            self._record(name, "table", path, rows=rows[0])
        self._writers.clear()
        for name, schema in expected.items():
            if name not in self.outputs:  # a streamed output that produced nothing
                self.write_table(name, schema.empty(), schema)

    # json / files -----------------------------------------------------------
    def write_json(self, name: str, obj: Any) -> None:
        path = self.dir / f"{name}.json"
        try:
            text = json.dumps(_finite(obj), indent=2, sort_keys=True, allow_nan=False, default=_json_default)
        except (TypeError, ValueError) as exc:
            raise SchemaError(f"{self.stage}.{name}: not JSON-serialisable: {exc}") from None
        path.write_text(text + "\n")
        self._record(name, "json", path)

    def add_file(self, name: str, path: Path) -> None:
        path = Path(path).resolve()
        try:
            path.relative_to(self.dir.resolve())
        except ValueError:
            raise ArtifactError(f"{self.stage}: output {name!r} at {path} is outside the stage's work folder") from None
        if not path.exists():
            raise ArtifactError(f"{self.stage}: output {name!r} was declared but {path} does not exist")
        self._record(name, "file", path)

    def _record(self, name: str, kind: str, path: Path, rows: int | None = None) -> None:
        # both sides resolved: the run's folder may be a link to another disk (add_file resolves its path)
        rel = Path(path).resolve().relative_to(self.dir.resolve())
        entry = {"kind": kind, "file": str(rel), "hash": path_sha256(path), **stat_of(path)}
        if rows is not None:
            entry["rows"] = rows
        self.outputs[name] = entry

    # commit -----------------------------------------------------------------
    def commit(self, manifest: dict) -> None:
        """Write the manifest and swap the staging folder in for the stage folder."""
        for name, entry in self.outputs.items():  # stat after all writes, as the committed files will show
            entry.update(stat_of(self.dir / entry["file"]))
        manifest = {**manifest, "outputs": self.outputs}
        (self.dir / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        target = self.store.stage_dir(self.stage)
        trash = self.store.root / ".trash" / f"{self.stage}-{uuid.uuid4().hex[:12]}"
        if target.exists():
            trash.parent.mkdir(parents=True, exist_ok=True)
            os.replace(target, trash)
        os.replace(self.dir, target)
        if trash.exists():
            shutil.rmtree(trash, ignore_errors=True)

    def abort(self) -> None:
        for writer, *_ in self._writers.values():
            try:
                writer.close()
            except OSError:
                log.debug("closing an aborted writer failed", exc_info=True)
        self._writers.clear()
        shutil.rmtree(self.dir, ignore_errors=True)


def _parquet_options(schema: TableSchema) -> dict:
    # encoded images do not compress; everything else gets zstd
    binary = [c.name for c in schema.columns if pa.types.is_binary(c.type) or pa.types.is_large_binary(c.type)]
    comp: Any = {c.name: ("none" if c.name in binary else "zstd") for c in schema.columns}
    return {"compression": comp, "use_dictionary": [c.name for c in schema.columns if pa.types.is_string(c.type)]}


def plain_json(obj: Any, where: str = "") -> Any:
    """``obj`` as the plain JSON values :meth:`Staging.write_json` writes (numpy values as Python numbers, NaN
    and inf as null, paths as strings, tuples as lists); a pydantic model is returned unchanged."""
    from pydantic import BaseModel

    if isinstance(obj, BaseModel):
        return obj
    try:
        return json.loads(json.dumps(_finite(obj), allow_nan=False, default=_json_default))
    except (TypeError, ValueError) as exc:
        raise SchemaError(f"{where}: not JSON-serialisable: {exc}") from None


def _finite(o: Any) -> Any:
    """JSON has no NaN/inf: they become null."""
    import math

    import numpy as np

    if isinstance(o, dict):
        return {str(k): _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, np.ndarray):
        return _finite(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _json_default(o: Any):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON-serialisable")


def verify_entry(stage_dir: Path, entry: dict) -> bool:
    """Re-hash an output and compare with its manifest entry (``--verify``)."""
    p = stage_dir / entry["file"]
    return p.exists() and path_sha256(p) == entry["hash"]


def quick_check(stage_dir: Path, entry: dict) -> bool:
    """Size/mtime comparison of an output with its manifest entry (no hashing)."""
    p = stage_dir / entry["file"]
    if not p.exists():
        return False
    st = stat_of(p)
    return st["size"] == entry.get("size") and st["mtime_ns"] == entry.get("mtime_ns")


__all__ = ["ArtifactStore", "Staging", "file_sha256", "plain_json", "quick_check", "verify_entry"]

