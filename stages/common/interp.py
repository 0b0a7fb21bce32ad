"""Interpolating positions and poses at query stamps, with a maximum bracketing gap."""

from __future__ import annotations

import numpy as np


def bracket(stamps: np.ndarray, query: np.ndarray, max_gap_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For sorted ``stamps``, the left index, interpolation weight and validity of every query stamp.

    A query is valid when it lies within ``[stamps[0], stamps[-1]]`` and its two
    bracketing samples are at most ``max_gap_ns`` apart.
    """
    stamps = np.asarray(stamps, np.int64)
    query = np.asarray(query, np.int64)
    n = len(stamps)
    if n == 0:
        z = np.zeros(len(query), int)
        return z, np.zeros(len(query)), np.zeros(len(query), bool)
    j = np.searchsorted(stamps, query, side="right")
    lo = np.clip(j - 1, 0, max(n - 2, 0))
    hi = np.minimum(lo + 1, n - 1)
    span = (stamps[hi] - stamps[lo]).astype(np.float64)
    w = np.where(span > 0, (query - stamps[lo]) / np.where(span > 0, span, 1.0), 0.0)
    exact = stamps[np.clip(j - 1, 0, n - 1)] == query
    valid = ((query >= stamps[0]) & (query <= stamps[-1]) & (span <= max_gap_ns)) | exact
    return lo, np.clip(w, 0.0, 1.0), valid


def interp_positions(stamps, xyz, query, max_gap_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of ``xyz (N, 3)`` at ``query``; returns ``(M, 3)`` and validity."""
    xyz = np.asarray(xyz, float)
    lo, w, ok = bracket(stamps, query, max_gap_ns)
    if len(xyz) == 0:
        return np.full((len(query), 3), np.nan), ok
    hi = np.minimum(lo + 1, len(xyz) - 1)
    out = xyz[lo] * (1 - w)[:, None] + xyz[hi] * w[:, None]
    return out, ok


def interp_poses(stamps, xyz, quat, query, max_gap_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (linear) and quaternions (slerp, ``qx qy qz qw``) at ``query``; plus validity."""
    from scipy.spatial.transform import Rotation

    quat = np.asarray(quat, float)
    pos, ok = interp_positions(stamps, xyz, query, max_gap_ns)
    lo, w, _ = bracket(stamps, query, max_gap_ns)
    if len(quat) == 0:
        return pos, np.full((len(query), 4), np.nan), ok
    hi = np.minimum(lo + 1, len(quat) - 1)
    r0 = Rotation.from_quat(quat[lo])
    r1 = Rotation.from_quat(quat[hi])
    delta = (r0.inv() * r1).as_rotvec()
    q = (r0 * Rotation.from_rotvec(delta * w[:, None])).as_quat()
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return pos, q, ok
