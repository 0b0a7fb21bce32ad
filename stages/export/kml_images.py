"""The images inside the KMZ: a white point icon (viewers tint it with the style colour) and the legend."""

from __future__ import annotations

import io

from stages.export.colors import Classes

ICON_PX = 32
"""side of the point icon [px]; drawn 4x larger and reduced, for smooth edges"""


def dot_icon_png() -> bytes:
    """A white disc with a dark rim on a transparent square: a PNG of ``ICON_PX`` pixels."""
    from PIL import Image, ImageDraw

    big = 4 * ICON_PX
    im = Image.new("RGBA", (big, big), (0, 0, 0, 0))
    ImageDraw.Draw(im).ellipse((6, 6, big - 7, big - 7), fill=(255, 255, 255, 255), outline=(40, 40, 40, 255),
                               width=10)
    buf = io.BytesIO()
    im.resize((ICON_PX, ICON_PX), Image.LANCZOS).save(buf, "PNG")
    return buf.getvalue()


def legend_png(classes: dict[str, Classes], dpi: int = 110) -> bytes:
    """The legend of the KML's colour classes (grid cells and trees in kg, apples in g) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    handles = []
    for key, title, unit in (("grid", "Grid cells: mass", "kg"), ("trees", "Trees: mass", "kg"),
                             ("apples", "Apples: mass", "g")):
        cls = classes[key]
        handles.append(Patch(color="none", label=title))
        handles += [Patch(facecolor=c / 255.0, edgecolor="0.3", label=t) for c, t in zip(cls.rgba, cls.labels(unit))]
    fig = plt.figure(figsize=(2.1, 0.19 * len(handles) + 0.35))
    fig.legend(handles=handles, loc="center", fontsize=7, title="Orchard yield", title_fontsize=8, frameon=True,
               framealpha=0.9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, transparent=True, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()
