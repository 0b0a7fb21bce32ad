"""docs/DATA.md is generated from schemas/ and checked in: it must equal what `orchard docs data` writes now."""

from __future__ import annotations

from pathlib import Path

from pipeline.data_dictionary import render, schemas

ROOT = Path(__file__).resolve().parents[1]


def test_the_checked_in_data_dictionary_is_current():
    current = (ROOT / "docs" / "DATA.md").read_text(encoding="utf-8")
    assert current == render(), "docs/DATA.md is out of date: run `orchard docs data` and commit it"


def test_every_column_of_every_schema_is_listed_with_its_unit_and_frame():
    text = render()
    for _, s in schemas():
        section = text.split(f"\n## `{s.name}`\n", 1)[1].split("\n## ", 1)[0]
        lines = {ln.split(" | ")[0][3:-1]: ln.split(" | ") for ln in section.splitlines() if ln.startswith("| `")}
        assert list(lines) == [c.name for c in s.columns], s.name
        for c in s.columns:
            assert (lines[c.name][2], lines[c.name][3]) == (c.unit, c.frame), (s.name, c.name)


def test_the_check_command_fails_on_a_stale_file(tmp_path, capsys):
    from pipeline.cli import main

    stale = tmp_path / "DATA.md"
    stale.write_text("# old\n")
    assert main(["docs", "data", "--out", str(stale), "--check"]) == 1
    assert "out of date" in capsys.readouterr().err
    assert main(["docs", "data", "--out", str(stale)]) == 0
    assert main(["docs", "data", "--out", str(stale), "--check"]) == 0
