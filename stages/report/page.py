"""The sections of the HTML report, each built from the yield summary, the tables and the provenance."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from schemas.reports.base import report_json
from schemas.reports.refine import RefineReport
from schemas.reports.yield_summary import YieldSummary
from stages.report.markup import esc, kv, pre_json, table


def _f(v, nd: int = 1) -> str:
    return "&mdash;" if v is None else f"{v:,.{nd}f}"


def cards(s: YieldSummary) -> str:
    m, d = s.mass_kg, s.density_kg_m3
    items = [
        ("Apples", f"{s.count:,}", f"{s.count_measured:,} sized from their views, {s.count_imputed:,} imputed"),
        ("Total mass", f"{_f(m.nominal)} kg", f"at {d.nominal:.0f} kg/m&sup3;"),
        ("Interval", f"{_f(m.interval[0])} &ndash; {_f(m.interval[1])} kg",
         f"{100 * m.level:.0f}% measurement &times; density {d.min:.0f}&ndash;{d.max:.0f} kg/m&sup3;"),
        ("Rows / trees", f"{s.rows.count} / {s.trees.count}", f"{s.rows.source} rows"),
    ]
    return '<div class="cards">' + "".join(f'<div class="card"><div class="s">{k}</div><div class="v">{v}</div>'
                                           f'<div class="s">{n}</div></div>' for k, v, n in items) + "</div>"


def table3(s: YieldSummary) -> str:
    m, d = s.mass_kg, s.density_kg_m3
    rows = [
        ("Number of apples (N)", f"{s.count:,}", "refined landmarks"),
        ("Nominal density (rho_ref)", f"{d.nominal:.1f} kg/m3",
         f"reference fruit {100 * d.reference_diameter_m:.1f} cm, {1000 * d.reference_mass_kg:.0f} g"),
        ("Density range", f"{d.min:.0f}&ndash;{d.max:.0f} kg/m3", "sensitivity interval"),
        (f"Total mass M({d.nominal:.0f})", f"{_f(m.nominal, 3)} kg", "nominal estimate"),
        (f"Total mass range M({d.min:.0f})&ndash;M({d.max:.0f})",
         f"{_f(m.density_range[0], 3)}&ndash;{_f(m.density_range[1], 3)} kg", "density sensitivity"),
        (f"Measurement interval at rho_ref ({100 * m.level:.0f}%)",
         f"{_f(m.measurement_interval[0], 3)}&ndash;{_f(m.measurement_interval[1], 3)} kg",
         f"Monte Carlo, {m.samples} draws"),
        ("Combined interval", f"{_f(m.interval[0], 3)}&ndash;{_f(m.interval[1], 3)} kg",
         "[rho_min V_lo, rho_max V_hi]"),
    ]
    return table(("quantity", "value", "notes"), rows, left=1, raw=True)


def rows_section(rows: pa.Table, limit: int) -> str:
    if rows.num_rows == 0:
        return "<p>No rows.</p>"
    d = rows.sort_by("row_id").to_pydict()
    body = [(d["row_id"][i], d["name"][i], d["source"][i], d["count"][i], d["mass_kg"][i], d["mass_lo_kg"][i], d["mass_hi_kg"][i],
             d["length_m"][i], d["kg_per_m"][i], d["harvest_count"][i], d["harvest_kg"][i],
             d["calibrated_count"][i], d["calibrated_kg"][i]) for i in range(rows.num_rows)]
    header = ("row", "name", "source", "apples", "kg", "kg low", "kg high", "length m", "kg/m", "harvest apples",
              "harvest kg", "calibrated apples", "calibrated kg")
    total = ("total (rows)", "", "", int(np.sum(d["count"])), float(np.sum(d["mass_kg"])), None, None,
             float(np.sum(d["length_m"])), None, None, None, None, None)
    shown = table(header, body[:limit], left=3, total=total if len(body) <= limit else None)
    if len(body) <= limit:
        return shown
    return shown + f"<details><summary>all {len(body)} rows</summary>{table(header, body, left=3, total=total)}" \
                   "</details>"


def _a1(block: dict, unit: str, what: str) -> str:
    t = block["table_a1"]
    body = [(r["unit"], r["gt"], r["predicted"], r["abs_error"],
             None if r["pct_error"] is None else f"{r['pct_error']:.2f}%") for r in t["rows"]]
    tot = t["total"]
    total = ("Total", tot["gt"], tot["predicted"], tot["abs_error"],
             None if tot["pct_error"] is None else f"{tot['pct_error']:.2f}%")
    out = f"<h3>{what}: {unit}-wise harvest vs map (paper Table A1)</h3>"
    out += table((unit, "GT", "predicted", "abs. error", "% error"), body, total=total)
    c = block["calibration"]
    if c.get("scale") is not None:
        out += kv([("scale fitted on the harvested rows (sum GT / sum predicted)", c["scale"]),
                   ("harvested rows", ", ".join(c["harvested_rows"])),
                   ("calibrated estimate of the rows without harvest", c.get("unharvested_calibrated")),
                   ("block estimate: harvest + calibrated rest", c.get("block_calibrated")),
                   ("block estimate: scale x every row", c.get("block_scaled")),
                   ("leave-one-row-out RMSE", c.get("loo_rmse")),
                   ("leave-one-row-out mean |% error|", c.get("loo_mean_abs_pct_error"))])
        if c["loo"]:
            out += table(("left-out row", "scale from the others", "estimate", "GT", "error", "% error"),
                         [(r["row"], r["scale"], r["estimate"], r["gt"], r["error"], r["pct_error"])
                          for r in c["loo"]])
    return out


def harvest_section(s: YieldSummary) -> str:
    h = report_json(s.harvest) if s.harvest is not None else None
    if not h:
        return '<p class="note">No harvest file was supplied (yieldmap.harvest.path).</p>'
    out = f'<p class="note">Harvest file: {esc(h["file"])}</p>'
    if "count" in h:
        out += _a1(h["count"], h["unit"], "Apples")
    if "mass_kg" in h:
        out += _a1(h["mass_kg"], h["unit"], "Mass [kg]")
    return out


def evaluation_section(s: YieldSummary, extra: str = "", refine_report: RefineReport | None = None) -> str:
    """The truth comparison; ``extra``: more of it (trees, grades) before the matched landmarks; the pose
    APE from ``refine_report``."""
    e = report_json(s.evaluation) if s.evaluation is not None else None
    if not e:
        return ""
    v, a = e["visible"], e["all_apples"]
    out = "<section><h2>Against the synthetic twin's ground truth</h2>"
    out += table(("reference", "true apples", "true kg", "count error", "mass error"), [
        (f"visible in >= {e['min_visible_frames']} frames", v["truth_count"], v["truth_mass_kg"],
         f"{v['count_error_pct']:+.2f}%" if v["count_error_pct"] is not None else None,
         f"{v['mass_error_pct']:+.2f}%" if v["mass_error_pct"] is not None else None),
        ("all apples on the trees (harvest view)", a["truth_count"], a["truth_mass_kg"],
         f"{a['count_error_pct']:+.2f}%" if a["count_error_pct"] is not None else None,
         f"{a['mass_error_pct']:+.2f}%" if a["mass_error_pct"] is not None else None)])
    out += f'<p class="note">True mass of the visible apples inside the interval: ' \
           f'{esc(v["truth_mass_in_interval"])}.</p>'
    out += "<h3>Per true row (predicted apples given to the nearest true row line; the truth's row numbers, which " \
           "the map's field numbers match when the layout or the numbering convention is the twin's)</h3>"
    out += table(("row", "fruit row", "predicted", "pred. kg", "true visible", "true visible kg", "true all",
                  "true all kg"), [(r["row"], r["fruit_row"], r["predicted"], r["predicted_kg"], r["truth_visible"],
                                    r["truth_visible_kg"], r["truth_all"], r["truth_all_kg"]) for r in e["rows"]])
    cal = e.get("calibrated_half_rows")
    if cal:
        out += "<h3>Calibrated from the harvest of every other fruit row</h3>"
        out += table(("quantity", "scale", "harvested rows", "estimate of the others", "their truth", "error",
                      "LOO RMSE"), [(k, c["scale"], ", ".join(c["harvested_rows"]), c.get("unharvested_calibrated"),
                                     c.get("unharvested_truth"),
                                     None if c.get("unharvested_error_pct") is None
                                     else f"{c['unharvested_error_pct']:+.2f}%", c.get("loo_rmse"))
                                    for k, c in cal.items()])
    if e.get("identity"):
        out += identity_table(e["identity"])
    poses = refine_report.evaluation.poses if refine_report and refine_report.evaluation else None
    if poses is not None:
        out += "<h3>Poses against the true camera poses (evo APE, RMSE)</h3>" + table(
            ("trajectory", "translation [m]", "rotation [deg]"),
            [(k, getattr(poses, k).translation_m.rmse, getattr(poses, k).rotation_deg.rmse) for k in ("fused", "refined")])
    out += extra
    if e.get("radius_by_identity"):
        out += identity_radius_table(e["radius_by_identity"])
    if "matched" in e:
        out += ("<h3>Landmarks matched to true apples (nearest neighbour within the match radius, one to one)</h3>"
                + kv(sorted(e["matched"].items())))  # the file's order
    return out + "</section>"


def identity_radius_table(r: dict) -> str:
    """Radius and mass errors of each apple's first landmark by identity, and their split by the apple's
    largest visible fraction, the landmark's size views and the radius source."""
    rows = [("all", r["pairs"], _f(r["radius_mae_mm"], 2), _f(r["radius_bias_mm"], 2))]
    for key, what in (("by_max_visibility", "largest visible fraction"), ("by_size_views", "size views"),
                      ("by_radius_source", "radius source")):
        rows += [(f"{what} {esc(b['bin'])}", b["pairs"], _f(b["radius_mae_mm"], 2), _f(b["radius_bias_mm"], 2))
                 for b in r[key]]
    return ("<h3>Radius by identity (each apple against its first landmark; mass MAE / bias "
            f"{_f(r['mass_mae_g'], 1)} / {_f(r['mass_bias_g'], 1)} g)</h3>"
            + table(("apples", "pairs", "radius MAE [mm]", "radius bias [mm]"),
                    [[v if v is not None else "&mdash;" for v in row] for row in rows], left=1, raw=True))


def _pct(v) -> str | None:
    return None if v is None else f"{100 * v:.1f}%"


def identity_table(i: dict) -> str:
    """Recall, duplicates by cause, spurious landmarks and per-apple error, each landmark given the true apple
    whose boxes (visible parts, any visibility) hold most of its observations: the count's two errors, which
    can cancel."""
    n = i["landmarks"]
    share = lambda k: _pct(k / n) if n else None
    rows = [
        ("visible apples with a landmark (recall)", f"{i['apples_found']:,} of {i['visible_apples']:,}",
         _pct(i["recall"])),
        ("landmarks", f"{n:,}", None),
        ("second landmarks of an apple (duplicates)", f"{i['duplicates']:,}", _pct(i["duplicates_share"])),
        ("&nbsp;&nbsp;same pass (same row side)", f"{i['duplicates_same_pass']:,}", share(i["duplicates_same_pass"])),
        ("&nbsp;&nbsp;other row side", f"{i['duplicates_other_side']:,}", share(i["duplicates_other_side"])),
        ("landmarks on apples seen in too few frames to count as visible", f"{i['landmarks_on_rarely_seen']:,}",
         share(i["landmarks_on_rarely_seen"])),
        ("landmarks on no apple (spurious)", f"{i['spurious']:,}", _pct(i["spurious_share"])),
        ("position error per apple, median / p90 [m]",
         f"{_f(i['position_error_median_m'], 3)} / {_f(i['position_error_p90_m'], 3)}", None),
        ("apples mapped from both row sides: distance between the sides, median [m]",
         f"{_f(i['cross_side_distance_median_m'], 3)}", f"{i['cross_side_apples']:,} apples"),
    ]
    return ("<h3>Apples by identity (observation boxes matched to the labelled boxes, IoU &ge; "
            f"{i['box_iou']:g}; majority per landmark)</h3>"
            + table(("quantity", "value", "share"), [[v if v is not None else "&mdash;" for v in r] for r in rows],
                    left=1, raw=True))


def diagnostics_section(s: YieldSummary, before: dict, after: dict, refine_report: RefineReport | None) -> str:
    keys = ("n", "skipped", "mean_px", "median_px", "p90_px", "p95_px", "share_over_5px", "share_over_10px")
    out = "<h3>Reprojection (computed from the observations)</h3>"
    out += table(("", *keys), [("before", *(before.get(k) for k in keys)), ("after", *(after.get(k) for k in keys))])
    sz, r, g, rows, trees = s.size, s.radius_mm, s.grid, s.rows, s.trees
    out += "<h3>Size</h3>" + kv([
        ("views per apple (median)", sz.views_per_apple.median), ("size views used", sz.views),
        ("box-size noise sigma [px]", sz.box_sigma_px), ("box-size noise source", sz.box_sigma_source),
        ("detector score response d ln(box) / d score", sz.score_slope), ("box scale at score 1", sz.box_scale),
        ("landmark depth sd, median [m]", sz.depth_sd_m.median),
        ("radius median / p05 / p95 [mm]", f"{_f(r.median)} / {_f(r.p05)} / {_f(r.p95)}"),
        ("radius sd per apple, median [mm]", r.sd_median),
        ("covariances not finite", sz.covariances_not_finite)])
    out += "<h3>Grid, rows, trees</h3>" + kv([
        ("cell size [m]", g.size_m), ("CRS", f"EPSG:{g.crs_epsg}"), ("cells (surveyed)", g.cells),
        ("cells with apples", g.cells_with_apples), ("surveyed area [m2]", g.surveyed_area_m2),
        ("rows", f"{rows.count} ({rows.source})"),
        ("row azimuth [deg]", rows.azimuth_deg), ("row spacing [m]", rows.spacing_m),
        ("apples without a row", rows.unassigned_apples), ("trees", trees.count),
        ("trees without fruit", trees.fruitless), ("apples without a tree", trees.unassigned_apples)])
    assoc = refine_report.association if refine_report is not None else None
    if assoc:
        out += "<h3>Landmark association (one apple, one landmark)</h3>" + kv(
            [("landmarks before / after", f"{assoc.landmarks_in} / {assoc.landmarks_out}")]
            + [(f"round {i + 1}: pairs tested / passed / landmarks merged",
                f"{a.pairs_tested} / {a.pairs_passed} / {a.merged}") for i, a in enumerate(assoc.rounds)])
    if refine_report is not None:
        out += f"<details><summary>refine report</summary>{pre_json(report_json(refine_report))}</details>"
    return out


def provenance_section(p: dict) -> str:
    stages = p.get("stages", {})
    body = [(name, (m.get("build") or "")[:12], (m.get("code_version") or "").replace("sha256:", "")[:12],
             (m.get("params_hash") or "").replace("sha256:", "")[:12], m.get("started_at"), m.get("wall_s"))
            for name, m in stages.items()]
    out = kv([("run", p.get("run")), ("orchard version", p.get("orchard_version"))])
    out += table(("stage", "build", "code version", "parameters", "started (UTC)", "wall s"), body)
    inputs = {name: {"inputs": m.get("inputs", {}), "external": m.get("external", {})} for name, m in stages.items()}
    out += f"<details><summary>input hashes</summary>{pre_json(inputs)}</details>"
    out += f"<details><summary>run config</summary>{pre_json(p.get('config', {}))}</details>"
    return out
