"""The LiDAR's own evidence: the return intensity (near-infrared reflectance) rules out classes.

Leaves reflect the near infrared strongly, bark weakly, fruit in between (at 905 nm; so does the twin's LiDAR,
``sim/lidar.py``). Each class has a band ``[low, high)`` of the intensities its returns take; a non-ground map
point whose representative return's intensity lies outside the band of its label is relabelled to the class
allowed at that intensity that comes first in ``prefer`` (unset: the most common in the map; a point inside no
band keeps its label). Soil
reflects like bark, so a wood point is ground only when it also lies low (what the cloth filter, stiff by
design, left above itself on furrows and slopes). The bands
are the sensor's (its intensity scale and the crop's reflectances): not in paper 004, off by default, set per
run.
"""

from __future__ import annotations

import numpy as np

from schemas.semantic import MapClass
from stages.semantic.config import ReflectanceConfig

CLASSES = (MapClass.WOOD, MapClass.LEAF, MapClass.FRUIT)
"""the classes that have a band (ground is the cloth filter's and the completion's)"""


def representative_intensity(scan_id: np.ndarray, intensity: np.ndarray, map_scan_id: np.ndarray,
                             map_point_index: np.ndarray) -> np.ndarray:
    """Intensity ``(M,)`` of each map point's representative return: ``scan_id (N,)`` and ``intensity (N,)`` of
    the raw returns (scans contiguous), ``map_scan_id``/``map_point_index (M,)`` the return's scan and index in
    it."""
    scan_id = np.asarray(scan_id, np.int64)
    starts = np.flatnonzero(np.r_[True, scan_id[1:] != scan_id[:-1]]) if len(scan_id) else np.zeros(0, np.int64)
    ids = scan_id[starts]
    order = np.argsort(ids, kind="stable")
    pos = order[np.searchsorted(ids[order], np.asarray(map_scan_id, np.int64))]
    return np.asarray(intensity, np.float32)[starts[pos] + np.asarray(map_point_index, np.int64)]


def preference(labels: np.ndarray, config: ReflectanceConfig) -> np.ndarray:
    """Indices into :data:`CLASSES`, most preferred first: ``config.prefer``, else by count among ``labels``
    (ties: the order of :data:`CLASSES`)."""
    if config.prefer is not None:
        named = [next(j for j, c in enumerate(CLASSES) if c.name.lower() == p) for p in config.prefer]
        return np.array(named + [j for j in range(len(CLASSES)) if j not in named], np.int64)
    counts = np.array([(labels == c).sum() for c in CLASSES])
    return np.argsort(-counts, kind="stable")


def apply_bands(labels: np.ndarray, intensity: np.ndarray, height: np.ndarray, config: ReflectanceConfig
                ) -> np.ndarray:
    """Labels ``(N,)`` with every wood, leaf or fruit point whose ``intensity (N,)`` is outside its class's band
    relabelled to the first class of :func:`preference` whose band holds it; then the wood points lower than
    ``ground_max_height_m`` above the ground (``height (N,)`` [m]) in the soil band become ground."""
    out = np.asarray(labels, np.int8).copy()
    if not len(out):
        return out
    bands = {MapClass.WOOD: config.wood, MapClass.LEAF: config.leaf, MapClass.FRUIT: config.fruit}
    inten = np.asarray(intensity, np.float64)
    allowed = np.stack([(inten >= bands[c][0]) & (inten < bands[c][1]) for c in CLASSES], 1)
    by_prior = preference(out, config)
    cls_col = np.full(len(out), -1)
    for j, c in enumerate(CLASSES):
        cls_col[out == c] = j
    has = cls_col >= 0
    own_ok = np.zeros(len(out), bool)
    own_ok[has] = allowed[np.flatnonzero(has), cls_col[has]]
    todo = has & ~own_ok & allowed.any(1)
    best = np.full(len(out), -1)
    for j in by_prior[::-1]:  # the most common allowed class is written last
        best[allowed[:, j]] = j
    out[todo] = np.array([int(c) for c in CLASSES], np.int8)[best[todo]]
    lo, hi = config.ground
    soil = (out == MapClass.WOOD) & (np.asarray(height) < config.ground_max_height_m) & (inten >= lo) & (inten < hi)
    out[soil] = int(MapClass.GROUND)
    return out
