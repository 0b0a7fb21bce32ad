"""The report's branch-obstacle section: the closest approaches of branches to the vehicle's swept volume along
the drive (from ``branches_report.json``), the capsule counts and a top view of the capsules over the drive."""

from __future__ import annotations

import html

import numpy as np
import pyarrow as pa

from schemas.reports.branches import BranchesReport
from stages.report import figures
from stages.report.markup import table

NS_PER_S = 1e9


def approaches_table(r: BranchesReport, drive_start_ns: int | None) -> str:
    """One row per listed approach, closest first; the time is seconds since the first refined pose."""
    body = []
    for rank, a in enumerate(r.closest_approaches, 1):
        t = (a.stamp_ns - drive_start_ns) / NS_PER_S if drive_start_ns is not None and a.stamp_ns >= 0 else None
        body.append((rank, a.capsule_id, f"{1000 * a.clearance_m:.0f}", f"{2000 * a.radius_m:.0f}",
                     "&mdash;" if t is None else f"{t:.1f}", f"{a.x_m:.2f}", f"{a.y_m:.2f}", f"{a.z_m:.2f}"))
    return table(("#", "capsule", "clearance d [mm]", "diameter [mm]", "time on the drive [s]", "east [m]",
                  "north [m]", "up [m]"), body, left=2, raw=True)


def top_view(capsules: pa.Table, drive: np.ndarray, closest: list[int], dpi: int) -> str:
    """Capsules from above (grey; hazards red) over the refined drive (blue), the listed approaches numbered."""
    from matplotlib.collections import LineCollection

    fig, ax = figures._figure(7.5, 5.0)
    if len(drive):
        ax.plot(drive[:, 0], drive[:, 1], lw=0.8, c="#1f77b4", label="refined drive")
    seg = np.stack([np.c_[capsules.column(f"{e}_x_m").to_numpy(), capsules.column(f"{e}_y_m").to_numpy()]
                    for e in ("start", "end")], 1) if capsules.num_rows else np.zeros((0, 2, 2))
    hazard = capsules.column("hazard").to_numpy(zero_copy_only=False).astype(bool) if capsules.num_rows else \
        np.zeros(0, bool)
    ax.add_collection(LineCollection(seg[~hazard], colors="#8c8c8c", linewidths=0.6, label="capsules"))
    ax.add_collection(LineCollection(seg[hazard], colors="#d7191c", linewidths=1.4, label="hazards"))
    ids = capsules.column("capsule_id").to_numpy() if capsules.num_rows else np.zeros(0, np.int64)
    for rank, cid in enumerate(closest, 1):
        i = np.flatnonzero(ids == cid)
        if len(i):
            mid = seg[i[0]].mean(0)
            ax.annotate(str(rank), mid, fontsize=7, color="#d7191c", xytext=(3, 3), textcoords="offset points")
    ax.autoscale()
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.legend(loc="upper right", fontsize=8)
    return figures._encode(fig, dpi)


def section(r: BranchesReport | None, capsules: pa.Table | None, drive: np.ndarray, drive_start_ns: int | None,
            dpi: int) -> str:
    """The section's HTML (empty when the run has no branches stage); ``drive (P, 3)`` the refined camera
    centres [m, ENU] in stamp order, ``drive_start_ns`` the first one's stamp."""
    if r is None:
        return ""
    head = "<section><h2>Branch obstacles and clearance</h2>"
    if r.skipped:
        return head + f"<p>{html.escape(r.skipped)}</p></section>"
    bins = ", ".join(f"{k} mm: {v}" for k, v in r.capsules_by_diameter_mm.items())
    text = (f"<p>{r.capsules} branch capsules, {r.hazards} of them hazards (clearance d = min |c - x| - r - m below "
            f"{1000 * r.hazard_clearance_m:.0f} mm, margin m = {1000 * r.margin_m:.0f} mm, swept volume of "
            f"{html.escape(', '.join(r.boxes))} along the refined drive; paper 000 Eq. 6). By diameter: {bins}. "
            "The hazards are the GeoPackage layer <code>hazards</code>; every capsule is in "
            "<code>capsules.ply</code>. The closest approaches along the drive:</p>")
    fig = ""
    if capsules is not None:
        closest = [a.capsule_id for a in r.closest_approaches]
        fig = (f'<img src="{top_view(capsules, drive, closest, dpi)}" alt="branch capsules over the drive, top view">'
               '<p class="note">Capsules seen from above (grey), hazards red, numbered as in the table.</p>')
    return head + text + approaches_table(r, drive_start_ns) + fig + "</section>"
