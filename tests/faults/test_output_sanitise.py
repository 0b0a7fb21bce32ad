"""Issue 17, item 11: user strings (row names from the grower's layout file) in every output format.

Control characters must not make the KML or the KMZ's document ill-formed (XML 1.0 cannot carry them, even
escaped), and a name a spreadsheet would run as a formula (``=HYPERLINK(...)``, ``+``, ``-``, ``@``) must reach
``summary.csv`` as text. The export runs on the small synthetic orchard of ``tests.worlds.yieldmap`` with the
rows renamed as a hostile layout would name them; the matplotlib map keeps each case quick.
"""

from __future__ import annotations

import csv
import zipfile

import pyarrow as pa
import pytest
from lxml import etree

from stages.export import ExportConfig, export
from stages.export.sanitise import REPLACEMENT
from stages.yieldmap import YieldConfig, yield_map
from tests.worlds.yieldmap import make_world

KML = "{http://www.opengis.net/kml/2.2}"
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


@pytest.fixture(scope="module")
def world_yield():
    w = make_world(rows=3, trees_per_row=3, seed=11)
    return w, yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())


def _export_with_row_names(world_yield, tmp_path, names: list[str]):
    w, y = world_yield
    rows = y["rows"]
    assert rows.num_rows == len(names)
    rows = rows.set_column(rows.column_names.index("name"), "name", pa.array(names, pa.string()))
    trees = y["trees"]
    tree_names = [f"{names[0]}-{i}" for i in range(trees.num_rows)]
    trees = trees.set_column(trees.column_names.index("name"), "name", pa.array(tree_names, pa.string()))
    files = export(y["apples"], y["grid"], rows, trees, w.poses_refined, w.frame_poses, w.tracks, w.georef,
                   y["yield_summary"], w.camera, config=ExportConfig(map_renderer="matplotlib"), workdir=tmp_path)
    return files


def _kml_docs(files) -> list[etree._Element]:
    strict = etree.XMLParser(recover=False)  # a well-formedness error raises XMLSyntaxError
    with zipfile.ZipFile(files["kmz"]) as zf:
        kmz_doc = etree.fromstring(zf.read("doc.kml"), strict)
    return [etree.parse(str(files["kml"]), strict).getroot(), kmz_doc]


def _placemark_names(doc, folder: str) -> list[str]:
    for f in doc.iter(f"{KML}Folder"):
        if f.findtext(f"{KML}name") == folder:
            return [pm.findtext(f"{KML}name") for pm in f.iter(f"{KML}Placemark")]
    raise AssertionError(f"no folder {folder!r}")


@pytest.mark.fault(item=11, case="control characters (\\x01, \\x1b, \\x0b) in layout row names -> KML and KMZ "
                                  "stay well-formed (lxml), each character replaced by U+FFFD")
def test_control_characters_in_row_names_keep_the_kml_well_formed(world_yield, tmp_path):
    names = ["row\x01one", "\x1b[31mrow two\x1b[0m", "row\x0bthree\x00"]
    files = _export_with_row_names(world_yield, tmp_path, names)
    for doc in _kml_docs(files):
        rows = _placemark_names(doc, "rows")
        assert [r.split(":")[0] for r in rows] == [f"row{REPLACEMENT}one", f"{REPLACEMENT}[31mrow two{REPLACEMENT}[0m",
                                                   f"row{REPLACEMENT}three{REPLACEMENT}"]
        texts = "".join(doc.itertext())
        assert not any(c in texts for c in "\x00\x01\x0b\x1b")
        assert all(n.startswith(f"tree row{REPLACEMENT}one-") for n in _placemark_names(doc, "trees"))


@pytest.mark.fault(item=11, case="markup and quotes in row names ('<b>&amp;\"</b>') -> escaped in the KML, read "
                                  "back unchanged")
def test_markup_in_row_names_is_escaped_and_reads_back_unchanged(world_yield, tmp_path):
    names = ['<b>row & "1"</b>', "row 2 ]]> <!--", "row 3 'x'"]
    files = _export_with_row_names(world_yield, tmp_path, names)
    for doc in _kml_docs(files):
        assert [r.rsplit(":", 1)[0] for r in _placemark_names(doc, "rows")] == names


def _csv_cells(path) -> list[list[str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.reader(fh))


@pytest.mark.fault(item=11, case="=HYPERLINK(...), +cmd, -2+3, @SUM(A1) as row names -> summary.csv holds them as "
                                  "text: no cell starts with = + - @, the name follows an apostrophe")
def test_formula_row_names_reach_the_csv_as_text(world_yield, tmp_path):
    names = ['=HYPERLINK("http://evil.example/?x="&A1,"click")', "+cmd|' /C calc'!A0", "@SUM(A1:A9)"]
    files = _export_with_row_names(world_yield, tmp_path, names)
    cells = _csv_cells(files["summary_csv"])
    header, body = cells[0], cells[1:]
    text_cells = [c for row in body for c in row]
    assert not [c for c in text_cells if c.startswith(FORMULA_START)]
    col = header.index("name")
    assert [r[col] for r in body if r[0] == "row"] == ["'" + n for n in names]


@pytest.mark.fault(item=11, case="a row name starting with '-' or a tab ('-2+3', '\\tx') -> CSV text cell; the "
                                  "numbers of the CSV stay numbers")
def test_minus_and_tab_names_are_text_while_numbers_stay_numbers(world_yield, tmp_path):
    names = ["-2+3", "\tx", "row 3"]
    files = _export_with_row_names(world_yield, tmp_path, names)
    cells = _csv_cells(files["summary_csv"])
    header, body = cells[0], cells[1:]
    col = header.index("name")
    assert [r[col] for r in body if r[0] == "row"] == ["'-2+3", "'\tx", "row 3"]
    mass = header.index("mass_kg")
    assert all(float(r[mass]) >= 0 for r in body)  # numbers are written as numbers, not quoted or prefixed
