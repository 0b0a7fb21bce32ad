"""Vectorised decoding of sensor_msgs/PointCloud2 into x, y, z, intensity arrays."""

from __future__ import annotations

import numpy as np

from schemas.errors import InputDataError

# sensor_msgs/PointField datatypes
_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def decode_xyzi(msg, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(N, 3)`` float32 and intensity ``(N,)`` float32 of a PointCloud2; NaN/inf points dropped.

    ``where`` names the bag and topic for error messages.
    """
    fields = {f.name: f for f in msg.fields}
    for axis in ("x", "y", "z"):
        if axis not in fields:
            raise InputDataError(f"{where}: PointCloud2 has no field {axis!r} (fields: {sorted(fields)})")
    endian = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z", "intensity"):
        f = fields.get(name)
        if f is None:
            continue
        if f.datatype not in _DTYPES:
            raise InputDataError(f"{where}: PointCloud2 field {name!r} has unknown datatype {f.datatype}")
        names.append(name)
        formats.append(endian + _DTYPES[f.datatype])
        offsets.append(f.offset)
    step = int(msg.point_step)
    n = int(msg.width) * int(msg.height)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step <= 0 or data.size < n * step:
        raise InputDataError(f"{where}: PointCloud2 data has {data.size} bytes, expected {n} points x {step} bytes")
    for name, fmt, off in zip(names, formats, offsets):
        if off + np.dtype(fmt).itemsize > step:
            raise InputDataError(f"{where}: PointCloud2 field {name!r} at byte offset {off} ({np.dtype(fmt).name}) "
                                 f"does not fit a point of point_step {step} bytes")
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    rec = np.frombuffer(data[: n * step].tobytes(), dtype=dt, count=n)
    xyz = np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float32)
    inten = rec["intensity"].astype(np.float32) if "intensity" in names else np.full(n, np.nan, np.float32)
    ok = np.isfinite(xyz).all(axis=1)
    return xyz[ok], inten[ok]
