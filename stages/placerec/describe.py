"""Place descriptors of keyframe scans: Scan Context (default, no training) or a learned network."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.placerec.config import PlacerecConfig
from stages.placerec.scancontext import ring_key, scan_context


@dataclass(frozen=True)
class Described:
    """Descriptors of ``K`` scans and the key vectors the index holds."""

    descriptors: np.ndarray
    """``(K, rings, sectors)`` Scan Contexts or ``(K, D)`` learned descriptors, float32"""
    keys: np.ndarray
    """``(K, d)`` float32: ring keys (Scan Context) or the learned descriptors"""
    scan_context: bool

    @property
    def key_dim(self) -> int:
        return int(self.keys.shape[1])


def describe(points: list[np.ndarray], cfg: PlacerecConfig) -> Described:
    """Descriptors of every scan ``points[i] (N_i, 3)`` [m, sensor frame] with ``cfg.descriptor``."""
    if cfg.descriptor == "scan_context":
        sc = cfg.scan_context
        d = np.stack([scan_context(p, sc) for p in points]) if points else np.zeros((0, sc.rings, sc.sectors),
                                                                                    np.float32)
        return Described(descriptors=d, keys=ring_key(d).reshape(len(d), sc.rings), scan_context=True)
    from stages.placerec.learned import describe_learned

    d = describe_learned(points, cfg)
    return Described(descriptors=d, keys=d, scan_context=False)
