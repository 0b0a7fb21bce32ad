"""A stage that fails halfway leaves the previous artifacts and manifest untouched."""

from __future__ import annotations

import pytest

from pipeline.runner import RunOptions
from schemas.errors import StageError
from tests.worlds.boom import make_runner


@pytest.mark.fault(item=0, case="a stage fails halfway -> previous artifacts and manifest byte-identical")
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


@pytest.mark.fault(item=0, case="the bag truncated in place -> one line, previous ingest kept")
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
