"""GNSS fixes: the antenna's true track plus RTK noise, multipath episodes and dropouts, in WGS84.

The antenna sits at ``C + R_wc @ lever_arm`` (camera centre ``C``, lever arm
in the camera optical frame). Most fixes are RTK (status 2) with centimetre
noise; during degraded episodes (multipath under the canopy) a smooth bias of
tens of centimetres appears, the status drops and the reported covariance
grows; during dropouts no message is written at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.params import GnssParams, SiteParams
from sim.rng import stream
from sim.smooth import smooth_signal
from sim.trajectory import Trajectory

RTK_STATUS = 2
"""NavSatStatus.STATUS_GBAS_FIX"""
SERVICE = 1 | 2 | 8
"""NavSatStatus service bits: GPS, GLONASS, Galileo"""


@dataclass(frozen=True)
class GnssFixes:
    """Fixes written to the bag, in stamp order."""

    stamp_ns: np.ndarray
    lla: np.ndarray
    """``(N, 3)`` latitude [deg], longitude [deg], ellipsoidal height [m]"""
    status: np.ndarray
    cov: np.ndarray
    """``(N, 9)`` reported ENU position covariance, row-major, diagonal [m^2]"""
    true_enu: np.ndarray
    err_enu: np.ndarray
    degraded: np.ndarray


def _episodes(rng: np.random.Generator, per_min: float, dur: tuple[float, float], total_s: float) -> np.ndarray:
    """Random intervals ``(K, 2)`` [s] with uniform starts and durations.

    The count is the expected count rounded down plus one with the probability of the remainder, so a
    recording a few minutes long always shows the episodes its rate promises.
    """
    lam = per_min * total_s / 60.0
    k = int(np.floor(lam)) + int(rng.random() < lam - np.floor(lam))
    start = np.sort(rng.uniform(0, total_s, k))
    return np.stack([start, start + rng.uniform(*dur, k)], 1) if k else np.zeros((0, 2))


def _inside(t: np.ndarray, iv: np.ndarray) -> np.ndarray:
    if not len(iv):
        return np.zeros(len(t), bool)
    return ((t[:, None] >= iv[None, :, 0]) & (t[:, None] < iv[None, :, 1])).any(axis=1)


def simulate_gnss(traj: Trajectory, lever_arm: np.ndarray, p: GnssParams, site: SiteParams, start_ns: int,
                  seed: int) -> GnssFixes:
    """Fixes at ``p.rate_hz`` over the recording (stamps on the receiver's whole-epoch grid)."""
    import pymap3d

    period = int(round(1e9 / p.rate_hz))
    stamps = start_ns + period * np.arange(int(traj.duration_s * 1e9 // period) + 1, dtype=np.int64)
    t = (stamps - start_ns) / 1e9
    T = traj.camera(t)
    true = T[:, :3, 3] + np.einsum("nij,j->ni", T[:, :3, :3], lever_arm)
    rng = stream(seed, "gnss")
    degraded_iv = _episodes(rng, p.degraded_per_min, p.degraded_duration_s, traj.duration_s)
    dropout_iv = _episodes(rng, p.dropouts_per_min, p.dropout_duration_s, traj.duration_s)
    sh, sv = p.rtk_sigma_m
    err = rng.normal(0, 1, (len(t), 3)) * np.array([sh, sh, sv])
    err += smooth_signal(rng, [p.rtk_walk_m, p.rtk_walk_m, 1.5 * p.rtk_walk_m], (20.0, 200.0))(t)
    bias = np.zeros((len(t), 3))
    for a, b in degraded_iv:
        # the bias ramps in and out over a second at the episode's edges
        w = np.clip(np.minimum(t - a, b - t), 0, 1.0)
        w = 0.5 - 0.5 * np.cos(np.pi * w)
        vec = rng.normal(0, p.degraded_bias_m, 3) * np.array([1.0, 1.0, 1.5])
        wig = smooth_signal(rng, 0.3 * p.degraded_bias_m, (2.0, 10.0), terms=4)(t)[:, 0]
        bias += w[:, None] * (vec[None] * (1 + wig[:, None]))
    degraded = _inside(t, degraded_iv)
    err += bias + degraded[:, None] * rng.normal(0, p.degraded_sigma_m, (len(t), 3))
    keep = ~_inside(t, dropout_iv)
    meas = true + err
    lat, lon, alt = pymap3d.enu2geodetic(meas[:, 0], meas[:, 1], meas[:, 2], site.latitude_deg, site.longitude_deg,
                                         site.altitude_m)
    rh, rv = p.reported_sigma_m
    dh, dv = p.degraded_reported_sigma_m
    var = np.where(degraded[:, None], [dh ** 2, dh ** 2, dv ** 2], [rh ** 2, rh ** 2, rv ** 2])
    cov = np.zeros((len(t), 9))
    cov[:, 0], cov[:, 4], cov[:, 8] = var[:, 0], var[:, 1], var[:, 2]
    status = np.where(degraded, p.degraded_status, RTK_STATUS).astype(np.int8)
    return GnssFixes(stamp_ns=stamps[keep], lla=np.stack([lat, lon, alt], 1)[keep], status=status[keep],
                     cov=cov[keep], true_enu=true[keep], err_enu=err[keep], degraded=degraded[keep])
