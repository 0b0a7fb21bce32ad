"""Stage georef: GNSS fixes -> local ENU; fused trajectory aligned to it; per-pose ENU priors; CRS."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas import georef as gs
from schemas.errors import InputDataError
from schemas.reports.common import GeodeticOrigin
from schemas.reports.georef import Alignment, FixCounts, GeorefReport, PriorCounts
from schemas.types import matrix_to_quat, quat_to_matrix
from stages.common.frames import geodetic_to_enu, utm_epsg
from stages.common.interp import bracket, interp_poses, interp_positions
from stages.common.poses import Poses
from stages.georef.align import Similarity, align
from stages.georef.bound import check_residual, reported_sigma_h, residual_bound
from stages.georef.config import GeorefConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Fixes:
    """The GNSS fixes ``(M,)`` with their ENU position and whether (or why not) each is used."""

    stamp_ns: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    """object: None for a used fix, else 'nan', 'status' or 'sigma'"""
    used: np.ndarray
    origin: tuple[float, float, float]
    """the ENU origin (latitude [deg], longitude [deg], height [m]): configured or the first used fix"""
    enu: np.ndarray
    """``(M, 3)`` ENU [m] (NaN for non-finite fixes)"""
    sigma_h: np.ndarray
    """``(M,)`` reported horizontal sigma, radial [m] (NaN where the fix reports none)"""
    var: np.ndarray
    """``(M, 2)`` reported horizontal (mean of east and north) and vertical variance [m^2]; NaN where the
    covariance type is 0 (unknown) or the value is not a finite non-negative number"""


def georef(gnss: pa.Table, poses_fused: pa.Table, frame_index: pa.Table, *, config: GeorefConfig) -> dict:
    """Geo-reference a run.

    Inputs: ``gnss`` (WGS84 fixes), ``poses_fused`` (camera-to-world poses in the
    recording's world frame), ``frame_index`` (frame stamps and pose association).
    Outputs: ``gnss_enu`` (every fix in ENU, used or not and why), ``poses_enu``
    (aligned poses + ENU translation prior), ``frame_poses`` (one aligned pose
    per frame that has one) and ``georef`` (a :class:`GeorefReport`: origin, CRS,
    transform, residuals).
    """
    fixes = _fixes(config, gnss)
    fused = _fused_poses(poses_fused)
    p_stamp, p_xyz, p_R = fused.stamp_ns, fused.centre, fused.R_wc
    sim, alignment = _align(config, fixes, p_stamp, p_xyz, p_R)

    a_xyz = sim.apply(p_xyz) if len(p_xyz) else p_xyz
    a_R = np.einsum("ij,njk->nik", sim.R, p_R) if len(p_R) else np.zeros((0, 3, 3))
    a_q = matrix_to_quat(a_R) if len(a_R) else np.zeros((0, 4))
    used = fixes.used
    g = _UsedFixes(fixes.stamp_ns[used], fixes.enu[used], fixes.var[used], fixes.status[used])
    prior = _priors(config, p_stamp, a_xyz, a_R, g)

    enu = fixes.enu
    gnss_enu = gs.GNSS_ENU.table({
        "stamp_ns": fixes.stamp_ns, "e_m": enu[:, 0], "n_m": enu[:, 1], "u_m": enu[:, 2], "status": fixes.status,
        "used": used, "reject_reason": fixes.reason.tolist()}, where="georef gnss_enu")
    poses_enu = gs.POSES_ENU.table(_pose_cols(p_stamp, a_xyz, a_q, prior), where="georef poses_enu")
    frame_poses = _frame_poses(config, frame_index, p_stamp, a_xyz, a_q, g)
    report = _report(config, fixes, alignment, PriorCounts(source=config.prior, poses=int(len(p_stamp)),
                                                           with_prior=int(prior.ok.sum())), frame_poses.num_rows)
    return {"gnss_enu": gnss_enu, "poses_enu": poses_enu, "frame_poses": frame_poses, "georef": report}


def _fused_poses(poses_fused: pa.Table) -> Poses:
    """The fused poses, every row usable and in stamp order (``frame_index.pose_index`` counts their rows)."""
    fused = Poses.from_table(poses_fused)
    if len(fused.dropped_stamp_ns) or not np.array_equal(fused.table_row, np.arange(poses_fused.num_rows)):
        raise InputDataError(f"poses_fused: {len(fused.dropped_stamp_ns)} non-finite or zero pose(s) or rows out "
                             "of stamp order (ingest writes finite poses in stamp order)")
    return fused


def _fixes(config: GeorefConfig, gnss: pa.Table) -> Fixes:
    """Every fix, checked (finite, status, horizontal sigma), and in ENU about the run's origin."""
    lat = gnss.column("latitude_deg").to_numpy()
    lon = gnss.column("longitude_deg").to_numpy()
    alt = gnss.column("altitude_m").to_numpy()
    status = gnss.column("status").to_numpy()
    reason = np.full(len(lat), None, dtype=object)
    finite = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt)
    reason[~finite] = "nan"
    reason[finite & (status < max(config.min_status, 0))] = "status"
    cov = np.stack(gnss.column("covariance_m2").to_numpy(zero_copy_only=False)) if len(lat) else np.zeros((0, 9))
    if config.max_horizontal_sigma_m is not None and len(lat):
        sig_h = np.sqrt(np.maximum(cov[:, 0], 0) + np.maximum(cov[:, 4], 0))
        bad = (reason == None) & (sig_h > config.max_horizontal_sigma_m)  # noqa: E711 - object array
        reason[bad] = "sigma"
    used = reason == None  # noqa: E711
    origin = _origin(config, lat, lon, alt, used)
    enu = np.full((len(lat), 3), np.nan)
    if finite.any():
        enu[finite] = geodetic_to_enu(lat[finite], lon[finite], alt[finite], origin)
    sigma_h = reported_sigma_h(cov, gnss.column("covariance_type").to_numpy())
    return Fixes(gnss.column("stamp_ns").to_numpy(), status, reason, used, origin, enu, sigma_h,
                 _reported_variance(cov, gnss.column("covariance_type").to_numpy()))


def _reported_variance(cov: np.ndarray, cov_type: np.ndarray) -> np.ndarray:
    """``(M, 2)`` horizontal (mean of east and north) and vertical variance of each fix [m^2] from its
    row-major ENU covariance; NaN for covariance type 0 (unknown) and for negative or non-finite values."""
    var = np.stack([0.5 * (cov[:, 0] + cov[:, 4]), cov[:, 8]], 1) if len(cov) else np.zeros((0, 2))
    bad = ~np.isfinite(var) | (var < 0) | (cov_type[:, None] == 0)
    return np.where(bad, np.nan, var)


def _align(config: GeorefConfig, fixes: Fixes, p_stamp: np.ndarray, p_xyz: np.ndarray,
           p_R: np.ndarray) -> tuple[Similarity, Alignment | None]:
    """The similarity taking the fused trajectory into ENU and its residuals (identity and None when
    ``align`` is none or there are no poses)."""
    if config.align == "none" or not len(p_stamp):
        return Similarity.identity(), None
    enu = fixes.enu
    gi = np.flatnonzero(fixes.used)
    # the GNSS measures the antenna, not the camera: align the antenna's track in the source frame,
    # C + R_wc @ lever (rotating the source track rotates the lever arm with it)
    antenna = p_xyz + np.einsum("nij,j->ni", p_R, np.asarray(config.lever_arm_m, float))
    traj_at_fix, ok = interp_positions(p_stamp, antenna, fixes.stamp_ns[gi], int(config.max_pair_gap_s * 1e9))
    gi, traj_at_fix = gi[ok], traj_at_fix[ok]
    sim, inl = align(traj_at_fix, enu[gi], with_scale=config.align == "sim3", yaw_only=config.rotation == "yaw",
                     min_disp=config.min_displacement_m, mad_k=config.outlier_mad_k)
    res = np.linalg.norm(sim.apply(traj_at_fix) - enu[gi], axis=1)
    res_h = np.linalg.norm((sim.apply(traj_at_fix) - enu[gi])[:, :2], axis=1)
    r_in = res[inl]
    extent = float(np.linalg.norm(np.ptp(enu[gi], axis=0))) if len(gi) else 0.0
    residual_h = float(np.sqrt(np.mean(res_h[inl] ** 2)))
    bound = residual_bound(config, fixes.sigma_h[gi][inl], residual_h)
    alignment = Alignment(
        pairs=int(len(gi)), inliers=int(inl.sum()),
        rotation_matrix=sim.R.tolist(), translation_m=sim.t.tolist(), scale=sim.scale,
        yaw_deg=float(np.degrees(np.arctan2(sim.R[1, 0], sim.R[0, 0]))),
        residual_rms_m=float(np.sqrt(np.mean(r_in ** 2))),
        residual_horizontal_rms_m=residual_h,
        residual_median_m=float(np.median(r_in)), residual_p90_m=float(np.percentile(r_in, 90)),
        residual_max_m=float(r_in.max()), residual_rms_all_m=float(np.sqrt(np.mean(res ** 2))),
        trajectory_extent_m=extent,
        path_length_m=float(np.linalg.norm(np.diff(enu[gi], axis=0), axis=1).sum()) if len(gi) > 1 else 0.0,
        bound=bound)
    log.info("georef: aligned %d pose/GNSS pairs, residual RMS %.3f m (horizontal %.3f m, bound %.3f m) over a "
             "%.1f m extent", len(gi), alignment.residual_rms_m, residual_h, bound.bound_m, extent)
    check_residual(config, bound, residual_h, len(gi))
    return sim, alignment


def _report(config: GeorefConfig, fixes: Fixes, alignment: Alignment | None, priors: PriorCounts,
            frames_with_pose: int) -> GeorefReport:
    """The georef report; ``alignment`` is left out (not null) when there is none."""
    origin, reason = fixes.origin, fixes.reason
    counts = FixCounts(total=int(len(reason)), used=int(fixes.used.sum()),
                       rejected={r: int((reason == r).sum()) for r in ("nan", "status", "sigma") if (reason == r).any()})
    return GeorefReport(
        origin=GeodeticOrigin(latitude_deg=origin[0], longitude_deg=origin[1], altitude_m=origin[2]),
        crs_epsg=config.crs_epsg or utm_epsg(origin[0], origin[1]), fixes=counts, align=config.align,
        rotation=config.rotation, **({} if alignment is None else {"alignment": alignment}), priors=priors,
        frames_with_pose=frames_with_pose)


def _origin(config: GeorefConfig, lat, lon, alt, used) -> tuple[float, float, float]:
    conf = (config.origin_latitude_deg, config.origin_longitude_deg, config.origin_altitude_m)
    if all(v is not None for v in conf):
        return tuple(float(v) for v in conf)  # type: ignore[return-value]
    if any(v is not None for v in conf):
        raise InputDataError("georef origin must set all of origin_latitude_deg, origin_longitude_deg and "
                             "origin_altitude_m, or none of them")
    if not used.any():
        raise InputDataError(f"no valid GNSS fix among {len(lat)} fixes (status >= georef.min_status, finite "
                             "lat/lon/alt); set georef.origin_* and georef.align: none to use the poses as ENU")
    i = int(np.flatnonzero(used)[0])
    return float(lat[i]), float(lon[i]), float(alt[i])


_NO_STATUS = -128
"""status of a prior that comes from no fix (``prior: aligned``): written as null"""


@dataclass(frozen=True)
class _UsedFixes:
    """The used fixes ``(K,)``: stamps [ns], ENU [m], reported variance ``(K, 2)`` [m^2] and status."""

    stamp_ns: np.ndarray
    enu: np.ndarray
    var: np.ndarray
    status: np.ndarray


@dataclass(frozen=True)
class _Priors:
    """ENU translation priors ``(N, 3)`` [m] at N stamps, whether each has one, the reported standard deviation
    ``(N, 2)`` (horizontal, vertical) [m] and status of its fixes (the worse of the two bracketing fixes)."""

    xyz: np.ndarray
    ok: np.ndarray
    sigma: np.ndarray
    status: np.ndarray


def _priors(config, p_stamp, a_xyz, a_R, g: _UsedFixes) -> _Priors:
    n = len(p_stamp)
    if config.prior == "aligned":
        return _Priors(a_xyz.copy(), np.ones(n, bool), np.full((n, 2), np.nan), np.full(n, _NO_STATUS, np.int8))
    if len(g.stamp_ns) == 0 or n == 0:
        return _Priors(np.full((n, 3), np.nan), np.zeros(n, bool), np.full((n, 2), np.nan), np.full(n, _NO_STATUS, np.int8))
    gap = int(config.max_prior_gap_s * 1e9)
    ant, ok = interp_positions(g.stamp_ns, g.enu, p_stamp, gap)
    lever = np.asarray(config.lever_arm_m, float)
    cam = ant - np.einsum("nij,j->ni", a_R, lever)
    # a prior between two fixes is as uncertain as the worse of them (the weight of an interpolation is no
    # measure of independence: both fixes share the episode's bias)
    lo, w, _ = bracket(g.stamp_ns, p_stamp, gap)
    hi = np.where(w > 0, np.minimum(lo + 1, len(g.stamp_ns) - 1), lo)
    sigma = np.sqrt(np.fmax(g.var[lo], g.var[hi]))
    status = np.minimum(g.status[lo], g.status[hi]).astype(np.int8)
    return _Priors(cam, ok, sigma, status)


def _pose_cols(stamp, xyz, q, prior: _Priors) -> dict:
    cols = {"stamp_ns": stamp, "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2],
            "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]}
    for k, c in enumerate(("prior_x_m", "prior_y_m", "prior_z_m")):
        cols[c] = pa.array(prior.xyz[:, k], mask=~prior.ok)
    for k, c in enumerate(("prior_sigma_h_m", "prior_sigma_u_m")):
        s = prior.sigma[:, k]
        cols[c] = pa.array(s, mask=~prior.ok | ~np.isfinite(s))
    cols["prior_status"] = pa.array(prior.status, type=pa.int8(), mask=~prior.ok | (prior.status == _NO_STATUS))
    return cols


def _frame_poses(config, frame_index, p_stamp, a_xyz, a_q, g: _UsedFixes) -> pa.Table:
    has = frame_index.column("has_pose").to_numpy(zero_copy_only=False)
    fid = frame_index.column("frame_id").to_numpy()[has]
    fst = frame_index.column("stamp_ns").to_numpy()[has]
    if not len(fid):
        return gs.FRAME_POSES.empty()
    pidx = frame_index.column("pose_index").to_numpy(zero_copy_only=False)[has].astype(np.int64)
    xyz, q = a_xyz[pidx], a_q[pidx]
    if config.frame_pose == "interpolate" and len(p_stamp) > 1:
        ixyz, iq, ok = interp_poses(p_stamp, a_xyz, a_q, fst, int(config.max_pair_gap_s * 1e9))
        xyz = np.where(ok[:, None], ixyz, xyz)
        q = np.where(ok[:, None], iq, q)
    cols = _pose_cols(fst, xyz, q, _priors(config, fst, xyz, quat_to_matrix(q), g))
    return gs.FRAME_POSES.table({"frame_id": fid, **cols}, where="georef frame_poses")


__all__ = ["GeorefConfig", "georef"]
