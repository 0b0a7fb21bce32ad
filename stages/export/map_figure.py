"""The map sheet drawn with matplotlib, for machines without QGIS: the layout of the QGIS print layout.

A4 landscape: title and run date on top; the map (grid cells by kg, grey where empty; rows and trees by kg,
labelled; the refined camera path) in the projected CRS with a scale bar and a north arrow; the legend and
the totals on the right.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stages.export.base import ExportBundle
from stages.export.colors import quantile_classes

A4_LANDSCAPE_IN = (11.69, 8.27)


def _plain(text: object) -> str:
    """A user string as matplotlib plain text: ``$`` escaped (no mathtext), control characters dropped."""
    return "".join(c for c in str(text) if c.isprintable()).replace("$", r"\$")


def _nice_length(span_m: float) -> float:
    """A round scale-bar length near a fifth of ``span_m``: 1, 2 or 5 times a power of ten [m]."""
    target = max(span_m / 5.0, 1e-3)
    p = 10 ** np.floor(np.log10(target))
    return float(min((1, 2, 5, 10), key=lambda k: abs(k * p - target)) * p)


def _draw_map(ax, b: ExportBundle) -> list:
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Patch, Rectangle

    cfg = b.config
    handles = []
    g = b.grid
    if g.num_rows:
        cls = quantile_classes(g.column("mass_kg").to_numpy(), cfg.classes, cfg.colormap, zero=True)
        k = cls.index(g.column("mass_kg").to_numpy())
        x0, y0, d = (g.column(c).to_numpy() for c in ("easting_min_m", "northing_min_m", "size_m"))
        cells = [Rectangle((x, y), s, s) for x, y, s in zip(x0, y0, d)]
        ax.add_collection(PatchCollection(cells, facecolors=cls.rgba[k] / 255.0, edgecolors=(0.63, 0.63, 0.63),
                                          linewidths=0.2, zorder=1))
        handles.append(Patch(color="none", label="Grid: mass [kg per cell]"))
        handles += [Patch(facecolor=c / 255.0, edgecolor="0.6", label=t) for c, t in zip(cls.rgba, cls.labels("kg"))]
    en = b.frames.enu_to_projected(b.trajectory_refined_enu) if len(b.trajectory_refined_enu) else np.zeros((0, 2))
    if len(en):
        (line,) = ax.plot(en[:, 0], en[:, 1], color="#1f77b4", lw=0.8, zorder=2, label="Camera path (refined)")
        handles.append(line)
    _draw_rows(ax, b)
    t = b.trees
    if t.num_rows:
        cls = quantile_classes(t.column("mass_kg").to_numpy(), cfg.classes, cfg.colormap, zero=True)
        mass = t.column("mass_kg").to_numpy()
        e, n = t.column("easting_m").to_numpy(), t.column("northing_m").to_numpy()
        ax.scatter(e, n, s=22, c=cls.rgba[cls.index(mass)] / 255.0, edgecolors="0.15", linewidths=0.5, zorder=4)
        for x, y, name, m in zip(e, n, t.column("name").to_pylist(), mass):
            ax.annotate(f"{_plain(name)} {m:.1f} kg", (x, y), xytext=(3, 3), textcoords="offset points", fontsize=4.5,
                        zorder=5)
        handles.append(Patch(color="none", label="Trees: mass [kg]"))
        handles += [Patch(facecolor=c / 255.0, edgecolor="0.15", label=lab)
                    for c, lab in zip(cls.rgba, cls.labels("kg"))]
    return handles


def _draw_rows(ax, b: ExportBundle) -> None:
    import shapely

    for name, wkb in zip(b.rows.column("name").to_pylist(), b.rows.column("geometry_wkb").to_pylist()):
        xy = shapely.get_coordinates(shapely.from_wkb(wkb))
        ax.plot(xy[:, 0], xy[:, 1], color="0.2", lw=1.0, zorder=3)
        ax.annotate(_plain(name), tuple(xy[-1]), xytext=(4, 4), textcoords="offset points", fontsize=7, weight="bold",
                    zorder=5)


def _scale_bar_and_north(ax) -> None:
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    length = _nice_length(x1 - x0)
    bx, by = x0 + 0.04 * (x1 - x0), y0 + 0.04 * (y1 - y0)
    ax.plot([bx, bx + length], [by, by], color="k", lw=3, solid_capstyle="butt", zorder=6)
    ax.text(bx + length / 2, by + 0.015 * (y1 - y0), f"{length:g} m", ha="center", va="bottom", fontsize=8, zorder=6)
    ax.annotate("N", xy=(0.95, 0.95), xytext=(0.95, 0.84), xycoords="axes fraction", ha="center", va="center",
                fontsize=12, weight="bold", arrowprops={"facecolor": "black", "width": 4, "headwidth": 12}, zorder=6)


def draw_sheet(b: ExportBundle, texts: dict[str, str], pdf: Path, png: Path, dpi: int) -> None:
    """Draw the sheet and save it as ``pdf`` and ``png`` (``dpi`` dots per inch)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=A4_LANDSCAPE_IN)
    fig.text(0.035, 0.955, _plain(texts["title"]), fontsize=18, weight="bold", va="top")
    fig.text(0.035, 0.895, texts["subtitle"], fontsize=9, va="top")
    ax = fig.add_axes((0.035, 0.04, 0.66, 0.83))
    handles = _draw_map(ax, b)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.04)
    ax.set_xlabel(f"easting [m], EPSG:{b.frames.crs_epsg}", fontsize=7)
    ax.set_ylabel("northing [m]", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.ticklabel_format(useOffset=False, style="plain")
    _scale_bar_and_north(ax)
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.72, 0.87), fontsize=7, title="Legend",
               frameon=False)
    fig.text(0.72, 0.22, texts["totals"], fontsize=9, va="top", family="sans-serif")
    fig.savefig(pdf, metadata={"Title": texts["title"], "Creator": "orchard (matplotlib fallback)"})
    fig.savefig(png, dpi=dpi)
    plt.close(fig)
