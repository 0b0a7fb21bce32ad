"""A test stage ``deliver`` that publishes one file into reports/<RUN>/, beside the pipeline's stages (for the
faults of publishing: a full disk halfway through the copy)."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from pipeline.dag import Dag, Input, Output, StageSpec
from pipeline.graph import STAGES
from stages.report.config import ReportConfig


def deliver(imu: pa.Table, *, config: ReportConfig, workdir: Path) -> dict[str, Path]:
    """``note.txt``: the number of IMU rows (the report section's config is taken and not used)."""
    note = workdir / "note.txt"
    note.write_text(f"{imu.num_rows} imu rows\n")
    return {"note": note}


def dag_with_deliver() -> Dag:
    """The pipeline's DAG and ``deliver`` after ingest (config section: report)."""
    return Dag([*STAGES, StageSpec("deliver", "tests.worlds.deliver:deliver", section="report", workdir=True,
                                   inputs=(Input("ingest.imu", "imu"),),
                                   outputs=(Output("note", "file", publish=True),))])
