"""A test stage ``boom`` that streams IMU counts and can fail halfway, and a runner with it beside the pipeline's."""

from __future__ import annotations

import pyarrow as pa

from pipeline.config import RunConfig, parse_run_config
from pipeline.dag import Dag, Input, Output, StageSpec
from pipeline.graph import STAGES
from pipeline.runner import Runner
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
    dag = Dag([*STAGES, StageSpec("boom", "tests.worlds.boom:boom", inputs=(Input("ingest.imu", "imu"),),
                                  outputs=(Output("counts", "table", COUNTS), Output("summary", "json", BoomSummary)))])
    base = parse_run_config(HUSKY_RUN.format(bag="test1.bag"))
    cfg = BoomRunConfig(**base.model_dump(), boom=BoomConfig(fail_after=fail_after))
    return Runner(RunPaths(project.root, "husky"), cfg, dag)
