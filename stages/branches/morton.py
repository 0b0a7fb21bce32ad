"""Morton order of the tokens on the workspace-cropped cloud, with a deterministic tie-break (paper 000 Eq. 4).

Coordinates are normalised to the workspace box and quantised to ``b`` bits per axis; the code interleaves
the bits (x lowest). Equal codes are ordered by range, then by the coordinates themselves (the paper breaks
the last tie by anchor index, which depends on the input's order; coordinates do not), so the order is a
function of the token set alone.
"""

from __future__ import annotations

import numpy as np


def _spread(v: np.ndarray) -> np.ndarray:
    """The low 21 bits of ``v`` moved to every third bit of a uint64 (bit i -> bit 3i)."""
    x = v.astype(np.uint64) & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def morton_codes(xyz: np.ndarray, bits: int, lo: np.ndarray | None = None, hi: np.ndarray | None = None
                 ) -> np.ndarray:
    """Eq. 4: ``Morton(floor((p - p_min) / (p_max - p_min) * (2^b - 1)))`` as uint64 ``(N,)``; the box defaults
    to the points' own bounds."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    if not len(xyz):
        return np.zeros(0, np.uint64)
    lo = xyz.min(0) if lo is None else np.asarray(lo, np.float64)
    hi = xyz.max(0) if hi is None else np.asarray(hi, np.float64)
    span = np.where(hi > lo, hi - lo, 1.0)
    q = np.floor(np.clip((xyz - lo) / span, 0.0, 1.0) * (2 ** bits - 1)).astype(np.int64)
    return _spread(q[:, 0]) | (_spread(q[:, 1]) << np.uint64(1)) | (_spread(q[:, 2]) << np.uint64(2))


def morton_order(xyz: np.ndarray, range_m: np.ndarray, bits: int) -> np.ndarray:
    """The permutation ``(N,)`` that sorts points by Morton code, then range, then x, y, z."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    code = morton_codes(xyz, bits)
    return np.lexsort((xyz[:, 2], xyz[:, 1], xyz[:, 0], np.asarray(range_m, np.float64), code))


__all__ = ["morton_codes", "morton_order"]
