"""PLY deliverable ``landmarks.ply``: the apples as a binary point cloud in ENU metres.

Vertex properties: ``x y z`` (double, ENU m, origin in the header comments),
``radius`` (float, m), ``mass`` (float, kg), ``red green blue`` (uchar, by mass
class) and ``apple_id`` (int: PLY has no 64-bit integer, so ids must fit 32 bits).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from schemas.errors import StageError
from stages.export.base import ExportBundle
from stages.export.colors import quantile_classes

log = logging.getLogger(__name__)

_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("radius", "<f4"), ("mass", "<f4"),
                   ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("apple_id", "<i4")])
_PLY_TYPES = {"<f8": "double", "<f4": "float", "|u1": "uchar", "<i4": "int"}


class PlyExporter:
    """``landmarks.ply``."""

    filename = "landmarks.ply"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        a = bundle.apples
        ids = a.column("apple_id").to_numpy()
        if len(ids) and (ids.max() >= 2 ** 31 or ids.min() < -2 ** 31):
            raise StageError(f"export {path}: apple_id values {ids.min()}..{ids.max()} do not fit the PLY int "
                             "property")
        v = np.empty(len(ids), _DTYPE)
        for c, src in (("x", "x_m"), ("y", "y_m"), ("z", "z_m")):
            v[c] = a.column(src).to_numpy()
        v["radius"] = a.column("radius_mm").to_numpy() / 1000.0
        mass = a.column("mass_g").to_numpy()
        v["mass"] = mass / 1000.0
        cls = quantile_classes(mass, bundle.config.classes, bundle.config.colormap)
        rgb = cls.rgba[cls.index(mass)] if len(mass) else np.zeros((0, 4), int)
        v["red"], v["green"], v["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
        v["apple_id"] = ids
        o = bundle.frames.origin
        header = ["ply", "format binary_little_endian 1.0",
                  "comment orchard apples: x y z in local ENU metres (east, north, up)",
                  ("comment units: x y z [m], radius [m], mass [kg] (the GeoPackage and CSV use mm and g), "
                   "red green blue by mass class, apple_id = apples.apple_id"),
                  f"comment enu_origin latitude_deg {o[0]:.9f} longitude_deg {o[1]:.9f} altitude_m {o[2]:.3f}",
                  f"element vertex {len(v)}"]
        header += [f"property {_PLY_TYPES[_DTYPE[n].str]} {n}" for n in _DTYPE.names]
        header.append("end_header")
        with open(path, "wb") as fh:
            fh.write(("\n".join(header) + "\n").encode("ascii"))
            fh.write(v.tobytes())
        log.info("export: wrote %s (%d vertices)", Path(path).name, len(v))
        return Path(path)
