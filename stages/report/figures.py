"""The report's figures as embedded PNG data URIs (matplotlib, Agg backend, no display).

Every function takes plain arrays or tables and returns ``data:image/png;base64,...``.
"""

from __future__ import annotations

import base64
import io

import numpy as np
import pyarrow as pa


def _figure(width_in: float = 7.5, height_in: float = 4.5):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(width_in, height_in))


def _encode(fig, dpi: int) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def trajectory(fused: np.ndarray, refined: np.ndarray, landmarks: np.ndarray, dpi: int, max_points: int,
               seed: int = 0) -> str:
    """Top-down ENU [m]: fused (raw) vs refined camera trajectory over the landmarks."""
    fig, ax = _figure(7.5, 6.0)
    if len(landmarks) > max_points:
        landmarks = landmarks[np.random.default_rng(seed).choice(len(landmarks), max_points, replace=False)]
    ax.scatter(landmarks[:, 0], landmarks[:, 1], s=2, c="#d62728", lw=0, label=f"landmarks ({len(landmarks)})")
    if len(fused):
        ax.plot(fused[:, 0], fused[:, 1], color="#7f7f7f", lw=0.8, ls="--", label="fused (GNSS-VIO)")
    if len(refined):
        ax.plot(refined[:, 0], refined[:, 1], color="#1f77b4", lw=1.0, label="refined")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Camera trajectory, raw vs refined, over the apple landmarks (ENU)")
    return _encode(fig, dpi)


def reprojection_histograms(before: np.ndarray, after: np.ndarray, max_px: float, dpi: int) -> str:
    """Histograms of reprojection residuals [px] before and after refinement (last bin holds the tail)."""
    fig, ax = _figure()
    bins = np.linspace(0.0, max_px, 61)
    for r, label, colour in ((before, "before (fused poses, DLT landmarks)", "#ff7f0e"),
                             (after, "after refinement", "#1f77b4")):
        if len(r):
            f = r[np.isfinite(r)]  # behind the camera: infinite, in the last bin and out of the median
            ax.hist(np.minimum(r, max_px), bins=bins, alpha=0.55, color=colour,
                    label=f"{label}: median {np.median(f) if len(f) else np.nan:.2f} px, n={len(r)}")
    ax.set_xlabel(f"reprojection error [px] (values above {max_px:g} px in the last bin)")
    ax.set_ylabel("observations")
    ax.legend(fontsize=8)
    ax.set_title("Reprojection residuals")
    return _encode(fig, dpi)


def mass_grid(grid: pa.Table, dpi: int, cmap: str = "YlOrRd") -> str:
    """The mass grid [kg per cell] in the projected CRS; unsurveyed cells blank, zero cells light grey."""
    fig, ax = _figure(7.5, 6.0)
    if grid.num_rows:
        ix, iy = grid.column("ix").to_numpy(), grid.column("iy").to_numpy()
        d = float(grid.column("size_m")[0].as_py())
        kg = grid.column("mass_kg").to_numpy()
        w, h = int(ix.max() - ix.min() + 1), int(iy.max() - iy.min() + 1)
        img = np.full((h, w), np.nan)
        img[iy - iy.min(), ix - ix.min()] = kg
        x0, y0 = ix.min() * d, iy.min() * d
        ext = (0.0, w * d, 0.0, h * d)
        from matplotlib.colors import ListedColormap

        ax.imshow(np.where(img == 0, 0.0, np.nan), origin="lower", extent=ext, cmap=ListedColormap(["#e3e3e3"]))
        im = ax.imshow(np.where(img > 0, img, np.nan), origin="lower", extent=ext, cmap=cmap)
        fig.colorbar(im, ax=ax, label=f"mass per {d:g} m cell [kg]")
        ax.set_xlabel(f"easting - {x0:.0f} [m]")
        ax.set_ylabel(f"northing - {y0:.0f} [m]")
    ax.set_title("Mass grid (projected CRS)")
    return _encode(fig, dpi)


def mass_per_row(rows: pa.Table, dpi: int) -> str:
    """Bars of nominal mass per row [kg] with the interval, and the harvest where given."""
    fig, ax = _figure()
    if rows.num_rows:
        names = rows.column("name").to_pylist()
        kg = rows.column("mass_kg").to_numpy()
        lo, hi = rows.column("mass_lo_kg").to_numpy(), rows.column("mass_hi_kg").to_numpy()
        x = np.arange(len(names))
        ax.bar(x, kg, color="#d62728", alpha=0.8, label="predicted (reference density)")
        ax.errorbar(x, kg, yerr=[kg - lo, hi - kg], fmt="none", ecolor="k", capsize=3, label="interval")
        harvest = rows.column("harvest_kg").to_numpy(zero_copy_only=False)
        harvest = np.array([np.nan if v is None else v for v in harvest], float)
        if np.isfinite(harvest).any():
            ax.scatter(x, harvest, marker="D", color="#2ca02c", zorder=3, label="harvest")
        ax.set_xticks(x, names, rotation=45 if len(names) > 8 else 0, ha="right" if len(names) > 8 else "center")
        ax.legend(fontsize=8)
    ax.set_ylabel("mass [kg]")
    ax.set_title("Mass per row")
    return _encode(fig, dpi)


def radius_histogram(radius_mm: np.ndarray, dpi: int) -> str:
    """Histogram of the apples' radii [mm]."""
    fig, ax = _figure(7.5, 3.5)
    r = radius_mm[np.isfinite(radius_mm)]
    if len(r):
        ax.hist(r, bins=40, color="#9467bd")
        ax.axvline(np.median(r), color="k", ls="--", lw=1, label=f"median {np.median(r):.1f} mm")
        ax.legend(fontsize=8)
    ax.set_xlabel("radius [mm]")
    ax.set_ylabel("apples")
    ax.set_title("Reconstructed radius distribution")
    return _encode(fig, dpi)


MAP_RENDERER_KEY = "Renderer"
"""the PNG text chunk in which the export stage names what drew yield_map.png (QGIS layout or matplotlib)"""


def map_sheet(path) -> tuple[str, str]:
    """The export stage's map sheet ``yield_map.png`` as a data URI, and the renderer its PNG names."""
    from pathlib import Path

    from PIL import Image

    data = Path(path).read_bytes()
    with Image.open(io.BytesIO(data)) as im:
        renderer = (im.text or {}).get(MAP_RENDERER_KEY, "not stated")
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii"), renderer
