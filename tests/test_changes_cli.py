"""``orchard changes`` end to end on two dates of the tiny twin: outputs written whole, styled, consistent."""

from __future__ import annotations

import json
import shutil
import sqlite3

import pyarrow.parquet as pq
import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow  # two tiny runs up to the yield stage (a minute and more)


def test_two_dates_of_the_tiny_twin_give_a_styled_change_map(tmp_path, capsys):
    from pipeline.cli import main

    runs = tmp_path / "data" / "runs"
    runs.mkdir(parents=True)
    tiny = (ROOT / "data" / "runs" / "tiny.yaml").read_text()
    shutil.copy(ROOT / "data" / "runs" / "tiny.yaml", runs / "first.yaml")
    (runs / "later.yaml").write_text(tiny.replace("  seed: 0\n", "  seed: 0\n  recording_seed: 7\n  days_after: 20\n"))
    for run in ("first", "later"):
        assert main(["-q", "run", run, "--until", "yieldmap", "--root", str(tmp_path)]) == 0
    capsys.readouterr()
    assert main(["changes", "first", "later", "--root", str(tmp_path)]) == 0
    out = tmp_path / "reports" / "later"
    table = pq.read_table(out / "apple_changes.parquet")
    report = json.loads((out / "apple_changes.json").read_text())
    n_a = pq.read_table(tmp_path / "data" / "artifacts" / "first" / "yieldmap" / "apples.parquet").num_rows
    n_b = pq.read_table(tmp_path / "data" / "artifacts" / "later" / "yieldmap" / "apples.parquet").num_rows
    c = report["counts"]
    # every apple of either date is one row: A's rows are matched/gone/unseen_on_b, B's unmatched new/unseen_on_a
    assert c["matched"] + c["gone"] + c["unseen_on_b"] == n_a
    assert c["matched"] + c["new"] + c["unseen_on_a"] == n_b
    assert table.num_rows == n_a + c["new"] + c["unseen_on_a"]
    assert c["matched"] > 0
    # the same orchard 20 days later: the twin's fruit grew 0.3 mm/day in diameter, 3 mm in radius
    assert report["truth"]["true_growth_median_mm"] == pytest.approx(3.0)
    with sqlite3.connect(out / "apple_changes.gpkg") as db:
        n = db.execute("select count(*) from apple_changes").fetchone()[0]
        style = db.execute("select styleQML from layer_styles where f_table_name = 'apple_changes' and "
                           "useAsDefault").fetchone()[0]
    assert n == table.num_rows
    assert 'type="categorizedSymbol"' in style and 'attr="status"' in style
    assert not list(out.glob(".tmp-*"))
