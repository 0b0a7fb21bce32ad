"""The report's grower sections: size grades, trees (field numbers, crop load), yield zones, and their truth
comparison on synthetic runs. Rows and trees carry the map's field numbers (``rows.row_id``, the tree's number
along its row), the numbering of the layout file or of the configured field convention."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from schemas.reports.yield_summary import YieldSummary
from stages.report.markup import kv, table


def _pct(v: float | None) -> str | None:
    return None if v is None else f"{v:+.1f}%"


def grades_section(s: YieldSummary, size_grades: pa.Table) -> str:
    """The block's grade distribution and every row's counts per grade."""
    if not s.grades:
        return "<p>No apples.</p>"
    n = max(sum(g.count for g in s.grades), 1)
    out = table(("grade [mm]", "apples", "share", "kg"),
                [(g.grade, g.count, f"{100 * g.count / n:.1f}%", g.mass_kg) for g in s.grades],
                total=("total", sum(g.count for g in s.grades), "", sum(g.mass_kg for g in s.grades)))
    rows = size_grades.filter(pa.compute.equal(size_grades.column("scope"), "row")).to_pydict()
    labels = [g.grade for g in s.grades]
    by_row: dict[int, dict[str, int]] = {}
    for r, g, c in zip(rows["row_id"], rows["grade"], rows["count"]):
        by_row.setdefault(int(r), {})[g] = int(c)
    if by_row:
        out += "<h3>Apples per grade and row</h3>"
        out += table(("row", *labels, "apples"), [(r, *(v.get(g, 0) for g in labels), sum(v.values()))
                                                  for r, v in sorted(by_row.items())])
    sz = s.diameter_mm
    if sz is not None:
        out += f'<p class="note">Diameter median {sz.median:.1f} mm (p05 {sz.p05:.1f}, p95 {sz.p95:.1f}); ' \
               f'{s.count_size_outliers} size outlier(s) by the size distribution and {s.count_implausible_size} ' \
               f'outside the plausible radius range took the median size.'
        cv = s.diameter_robust_cv
        if cv is not None:
            out += f' The measured diameters spread by a robust CV of {100 * cv:.1f} %: where a block\'s fruit ' \
                   f'spread less, the excess is measurement noise, and the grades spread with it.'
        out += '</p>'
    if s.grades_noise_corrected:
        out += "<h3>Grades with the measurement noise removed</h3>" + table(
            ("grade [mm]", "expected apples"), list(s.grades_noise_corrected.items())) + \
            '<p class="note">The block\'s distribution for its known fruit-size spread (yieldmap.grades.fruit_cv): ' \
            'each apple\'s grade probabilities given its measurement and that spread.</p>'
    return out


def trees_section(trees: pa.Table, limit: int) -> str:
    """Per tree in field order: apples, kg with interval, mean diameter, trunk, TCSA and crop load."""
    if trees.num_rows == 0:
        return "<p>No trees.</p>"
    t = trees.sort_by([("row_id", "ascending"), ("tree_id", "ascending")]).to_pydict()
    body = [(t["row_id"][i], t["tree_id"][i] % 10000, t["name"][i], t["count"][i], t["mass_kg"][i],
             t["mass_lo_kg"][i], t["mass_hi_kg"][i], t["diameter_mean_mm"][i], t["trunk_diameter_mm"][i],
             t["tcsa_cm2"][i], t["fruit_per_tcsa_cm2"][i]) for i in range(trees.num_rows)]
    header = ("row", "tree", "name", "apples", "kg", "kg low", "kg high", "mean diameter mm", "trunk mm",
              "TCSA cm2", "apples/cm2 TCSA")
    load = np.array([v if v is not None else np.nan for v in t["fruit_per_tcsa_cm2"]], float)
    note = (f'<p class="note">{int((np.asarray(t["count"]) == 0).sum())} of {trees.num_rows} trees bear no fruit '
            f'in the map. Crop load (apples per cm&sup2; of trunk cross-sectional area) for '
            f'{int(np.isfinite(load).sum())} trees with a trunk diameter'
            + (f': median {np.nanmedian(load):.2f}/cm&sup2;' if np.isfinite(load).any() else '') + ".</p>")
    shown = table(header, body[:limit], left=3)
    if len(body) > limit:
        shown += f"<details><summary>all {len(body)} trees</summary>{table(header, body, left=3)}</details>"
    return note + shown


def zones_section(s: YieldSummary) -> str:
    z = s.zones
    if z is None:
        return ""
    b = ", ".join(f"{v:.3f}" for v in z.breaks_kg_m2)
    return "<h3>Yield zones</h3>" + table(("zone", "cells", "kg"), [(k, z.cells[k], z.mass_kg[k]) for k in z.cells]) \
        + f'<p class="note">Grid cells with fruit classed by kg/m&sup2; ({z.method}); breaks {b} kg/m&sup2;; ' \
          f'cells without fruit have no zone.</p>'


def evaluation_section(s: YieldSummary) -> str:
    """Trees, grades and crop load against the twin's truth ('' without one)."""
    e = s.evaluation
    if e is None:
        return ""
    out = ""
    t = e.trees
    if t is not None:
        out += "<h3>Trees against the true trunks (field numbers)</h3>" + kv([
            ("map trees / true trees / true trees on fruit rows", f"{t.map_trees} / {t.truth_trees} / "
                                                                  f"{t.truth_fruit_row_trees}"),
            ("matched within half a spacing / with the truth's row and tree number",
             f"{t.matched} / {t.matched_same_id}"),
            ("fruit-row trees matched / with the truth's number", f"{t.matched_fruit_row} / "
                                                                 f"{t.matched_fruit_row_same_id}"),
            (f"fruit-row trees with a map tree within {t.tolerance_m} m", t.fruit_row_within_tolerance),
            ("phantom map trees / missing fruit-row trees", f"{t.phantom} / {t.missing_fruit_row}"),
            ("offset to the nearest map tree: median / p90 / max [m]",
             " / ".join("&mdash;" if v is None else f"{v:.3f}" for v in (t.offset_median_m, t.offset_p90_m,
                                                                          t.offset_max_m)))])
        c = t.crop_load
        if c is not None:
            out += "<h3>Crop load against the truth (same TCSA)</h3>" + kv([
                ("trees", c.trees), ("true mean [apples/cm2]", c.truth_mean_per_cm2),
                ("map mean [apples/cm2]", c.predicted_mean_per_cm2), ("bias [apples/cm2]", c.bias_per_cm2),
                ("mean absolute error [apples/cm2]", c.mae_per_cm2)])
    if e.grades:
        out += "<h3>Size grades against the truth (true diameters of the visible apples)</h3>"
        out += table(("grade [mm]", "map apples", "true visible", "true all", "count error", "map share",
                      "true share", "noise-corrected", "its error"),
                     [(g.grade, g.predicted, g.truth_visible, g.truth_all, _pct(g.count_error_pct),
                       f"{100 * g.share_predicted:.1f}%", f"{100 * g.share_truth:.1f}%", g.noise_corrected,
                       _pct(g.noise_corrected_error_pct)) for g in e.grades])
        if e.diameter_robust_cv_truth is not None and s.diameter_robust_cv is not None:
            out += f'<p class="note">Robust CV of the diameters: map {100 * s.diameter_robust_cv:.1f} %, visible ' \
                   f'true apples {100 * e.diameter_robust_cv_truth:.1f} %.</p>'
    return out
