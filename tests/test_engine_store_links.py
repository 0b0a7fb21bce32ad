"""A run's artifacts folder may be a link to another disk (issue 17, item 8): file outputs still commit."""

from __future__ import annotations

import pyarrow as pa
import pytest

from pipeline.store import ArtifactStore
from schemas.table import Column, TableSchema

ROWS = TableSchema("rows", "test table", (Column("k", pa.int32(), "a number"),))


@pytest.mark.fault(item=8, case="data/artifacts/<RUN> is a symlink -> tables, JSON and files commit")
def test_tables_json_and_files_commit_through_a_linked_run_folder(tmp_path):
    disk = tmp_path / "other_disk" / "demo"
    disk.mkdir(parents=True)
    run = tmp_path / "proj" / "data" / "artifacts" / "demo"
    run.parent.mkdir(parents=True)
    run.symlink_to(disk, target_is_directory=True)
    store = ArtifactStore(run)
    st = store.staging("export")
    st.write_table("rows", ROWS.table({"k": [1, 2]}), ROWS)
    st.write_json("summary", {"n": 2})
    (st.dir / "work").mkdir()
    (st.dir / "work" / "map.kml").write_text("<kml/>")
    st.add_file("kml", st.dir / "work" / "map.kml")
    st.commit({"stage": "export"})
    man = store.manifest("export")
    assert {k: v["file"] for k, v in man["outputs"].items()} == {"rows": "rows.parquet", "summary": "summary.json",
                                                                 "kml": "work/map.kml"}
    assert (disk / "export" / "work" / "map.kml").read_text() == "<kml/>"
