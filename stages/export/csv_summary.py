"""CSV deliverable ``summary.csv``: one line per row, one for apples outside every row, and the total.

Columns: scope (row / unassigned / total), row_id, name, count, mass_kg,
mass_lo_kg, mass_hi_kg (interval of that line), length_m, kg_per_m,
harvest_count, harvest_kg, calibrated_count, calibrated_kg (empty when not
available). The row masses and the unassigned line add up to the total.
Text cells (row names from the layout file) pass :func:`stages.export.sanitise.csv_text`, so a name such as
``=HYPERLINK(...)`` is text in a spreadsheet, not a formula.
"""

from __future__ import annotations

import csv
import logging
from pathlib import Path

import numpy as np

from stages.export.base import ExportBundle
from stages.export.sanitise import csv_text

log = logging.getLogger(__name__)

COLUMNS = ("scope", "row_id", "name", "count", "mass_kg", "mass_lo_kg", "mass_hi_kg", "length_m", "kg_per_m",
           "harvest_count", "harvest_kg", "calibrated_count", "calibrated_kg")


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}" if np.isfinite(v) else ""
    if isinstance(v, str):
        return csv_text(v)
    return str(v)


class SummaryCsvExporter:
    """``summary.csv``."""

    filename = "summary.csv"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        rows = bundle.rows.select([c for c in COLUMNS if c in bundle.rows.column_names]).to_pylist()
        a = bundle.apples
        unassigned = np.asarray(a.column("row_id").is_null().to_numpy(zero_copy_only=False))
        mass = a.column("mass_g").to_numpy() / 1000.0
        s = bundle.summary
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for r in rows:
                w.writerow(["row"] + [_fmt(r.get(c)) for c in COLUMNS[1:]])
            w.writerow(["unassigned", "", "", int(unassigned.sum()), _fmt(float(mass[unassigned].sum()))]
                       + [""] * (len(COLUMNS) - 5))
            iv = s.mass_kg.interval
            w.writerow(["total", "", "", s.count, _fmt(s.mass_kg.nominal), _fmt(iv[0]), _fmt(iv[1])]
                       + [""] * (len(COLUMNS) - 7))
        log.info("export: wrote %s (%d rows)", Path(path).name, len(rows))
        return Path(path)
