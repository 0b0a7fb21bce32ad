"""A stage that fails halfway leaves the previous artifacts and manifest untouched."""

from __future__ import annotations

import pyarrow as pa
import pytest

from pipeline.config import RunConfig, parse_run_config
from pipeline.dag import Dag, Input, Output, StageSpec
from pipeline.graph import STAGES
from pipeline.runner import RunOptions, Runner
from pipeline.runs import RunPaths
from schemas.errors import StageError
from schemas.reports.base import Report
from schemas.table import Column, TableSchema
from stages.config import StageConfig
from tests.conftest import HUSKY_RUN

COUNTS = TableSchema("counts", "test table", (Column("chunk", pa.int32(), "chunk index"),
                                               Column("rows", pa.int64(), "rows in the chunk")))


class BoomConfig(StageConfig):
    fail_after: int | None = None
    """chunks to write before raising (None: never raise)"""


class BoomRunConfig(RunConfig):
    boom: BoomConfig = BoomConfig()


class BoomSummary(Report):
    """The boom stage's JSON output."""

    chunks: int


def boom(imu: pa.Table, *, config: BoomConfig):
    """Streams one row group per 1000 IMU rows, raising after ``fail_after`` of them."""
    for i, start in enumerate(range(0, imu.num_rows, 1000)):
        if config.fail_after is not None and i >= config.fail_after:
            raise StageError(f"deliberate failure after {i} chunks")
        yield "counts", COUNTS.table({"chunk": [i], "rows": [min(1000, imu.num_rows - start)]})
    yield "summary", {"chunks": i + 1}


def make_runner(project, fail_after):
    dag = Dag([*STAGES, StageSpec("boom", "tests.test_engine_atomic:boom", inputs=(Input("ingest.imu", "imu"),),
                                  outputs=(Output("counts", "table", COUNTS), Output("summary", "json", BoomSummary)))])
    base = parse_run_config(HUSKY_RUN.format(bag="test1.bag"))
    cfg = BoomRunConfig(**base.model_dump(), boom=BoomConfig(fail_after=fail_after))
    return Runner(RunPaths(project.root, "husky"), cfg, dag)


def test_failing_stage_leaves_previous_outputs_untouched(husky_project):
    p = husky_project
    make_runner(p, None).run(RunOptions(only=("ingest", "boom")))
    assert p.manifest("husky", "boom")["outputs"]["counts"]["rows"] == 12  # ceil(11865 / 1000)
    before = p.snapshot("husky")
    with pytest.raises(StageError, match="stage boom: deliberate failure after 5 chunks"):
        make_runner(p, 5).run(RunOptions(only=("boom",)))
    after = p.snapshot("husky")
    assert after == before  # no half-written counts.parquet, same manifest, no staging leftovers
    assert not list((p.root / "data" / "artifacts" / "husky" / ".staging").iterdir())
    # the unchanged old artifacts are still trusted for the old parameters
    assert make_runner(p, None).check("boom").ok


def test_failing_ingest_keeps_previous_ingest(husky_project):
    p = husky_project
    assert p.cli("run", "husky")[0] == 0
    before = p.snapshot("husky")
    bag = p.root / "data" / "raw" / "husky" / "test1.bag"
    data = bag.read_bytes()
    bag.write_bytes(data[: len(data) // 2])  # truncate the raw input in place
    rc, _, err = p.cli("run", "husky")
    assert rc == 1
    assert "test1.bag" in err and len(err.strip().splitlines()) == 1
    assert p.snapshot("husky") == before
