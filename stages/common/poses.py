"""Camera-to-ENU poses of many frames as one frozen value: parsed from any pose table, looked up, projected.

Every pose table of the project (``frame_poses``, ``poses_refined``, ``poses_enu``, ``poses_fused`` and the
truth's ``camera_poses``) stores camera-to-world poses ``T_wc`` in the optical frame (x right, y down,
z forward) as a camera centre ``x_m y_m z_m`` [m] and a quaternion ``qx qy qz qw``, keyed by ``frame_id``
and/or ``stamp_ns``. :meth:`Poses.from_table` reads them all; rows whose pose is not finite, or whose
quaternion is zero, are left out and listed (``dropped_frame_id``, ``dropped_stamp_ns``) so callers can
report them. Projection follows the one rule of :mod:`stages.common.projection`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas.types import Intrinsics, matrix_to_quat, quat_to_matrix
from stages.common import projection
from stages.common.interp import interp_poses

_NO_FRAME = -1
"""``frame_id`` of poses read from a table keyed by stamp only (``poses_enu``, ``poses_fused``)"""


@dataclass(frozen=True)
class Poses:
    """Finite camera-to-ENU poses ``(F,)``, sorted by ``frame_id`` (by ``stamp_ns`` when there is none).

    ``frame_id (F,) int64`` (-1 for stamp-keyed tables), ``stamp_ns (F,) int64``, ``R_wc (F, 3, 3)`` camera
    axes in ENU columns, ``centre (F, 3)`` [m, ENU]; ``table_row (F,) int64``: each pose's row in the table
    or arrays it was built from (for columns of that table beside the pose, and row indices into it);
    ``dropped_frame_id (K,)``, ``dropped_stamp_ns (K,)``: the rows left out for a non-finite or zero pose,
    in the same order.
    """

    frame_id: np.ndarray
    stamp_ns: np.ndarray
    R_wc: np.ndarray
    centre: np.ndarray
    table_row: np.ndarray
    dropped_frame_id: np.ndarray
    dropped_stamp_ns: np.ndarray

    @classmethod
    def from_table(cls, table: pa.Table) -> "Poses":
        """From a pose table: ``frame_id`` and/or ``stamp_ns``, ``x_m y_m z_m``, ``qx qy qz qw``."""
        n = table.num_rows
        names = table.schema.names
        if "frame_id" not in names and "stamp_ns" not in names:
            raise KeyError("a pose table needs a frame_id or a stamp_ns column")
        fid = _column(table, "frame_id", np.int64) if "frame_id" in names else np.full(n, _NO_FRAME, np.int64)
        stamp = _column(table, "stamp_ns", np.int64) if "stamp_ns" in names else np.zeros(n, np.int64)
        centre = np.stack([_column(table, c, np.float64) for c in ("x_m", "y_m", "z_m")], 1).reshape(-1, 3)
        q = np.stack([_column(table, c, np.float64) for c in ("qx", "qy", "qz", "qw")], 1).reshape(-1, 4)
        order = np.argsort(fid if "frame_id" in names else stamp, kind="stable")
        fid, stamp, centre, q = fid[order], stamp[order], centre[order], q[order]
        ok = np.isfinite(centre).all(1) & np.isfinite(q).all(1) & (np.linalg.norm(q, axis=1) > 0)
        R = quat_to_matrix(q[ok]) if ok.any() else np.zeros((0, 3, 3))
        return cls(fid[ok], stamp[ok], R, centre[ok], order[ok].astype(np.int64), fid[~ok], stamp[~ok])

    @classmethod
    def from_arrays(cls, R_wc: np.ndarray, centre: np.ndarray, frame_id: np.ndarray | None = None,
                    stamp_ns: np.ndarray | None = None) -> "Poses":
        """From rotations ``(F, 3, 3)`` and centres ``(F, 3)`` [m]; ``frame_id`` defaults to ``0 .. F-1`` and
        ``stamp_ns`` to 0. Rows with a non-finite rotation or centre are left out and listed."""
        R_wc = np.asarray(R_wc, np.float64).reshape(-1, 3, 3)
        centre = np.asarray(centre, np.float64).reshape(-1, 3)
        n = len(R_wc)
        fid = np.arange(n, dtype=np.int64) if frame_id is None else np.asarray(frame_id, np.int64).reshape(n)
        stamp = np.zeros(n, np.int64) if stamp_ns is None else np.asarray(stamp_ns, np.int64).reshape(n)
        order = np.argsort(fid, kind="stable")
        ok = np.isfinite(R_wc[order]).all((1, 2)) & np.isfinite(centre[order]).all(1)
        keep = order[ok]
        return cls(fid[keep], stamp[keep], R_wc[keep], centre[keep], keep.astype(np.int64), fid[order[~ok]],
                   stamp[order[~ok]])

    def __len__(self) -> int:
        return len(self.frame_id)

    def rows(self, frame_id: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row index ``(n,)`` of each queried frame id and whether it has a pose (-1 where not)."""
        q = np.asarray(frame_id, np.int64).reshape(-1)
        if not len(self.frame_id):
            return np.full(len(q), -1, np.int64), np.zeros(len(q), bool)
        i = np.clip(np.searchsorted(self.frame_id, q), 0, len(self.frame_id) - 1)
        found = self.frame_id[i] == q
        return np.where(found, i, -1).astype(np.int64), found

    def take(self, rows) -> "Poses":
        """The poses at ``rows`` (an index array, a boolean mask or a slice), in that order; nothing dropped."""
        none = np.zeros(0, np.int64)
        return Poses(self.frame_id[rows], self.stamp_ns[rows], self.R_wc[rows], self.centre[rows],
                     self.table_row[rows], none, none)

    def interpolate(self, stamps_ns: np.ndarray, max_gap_ns: int,
                    frame_id: np.ndarray | None = None) -> tuple["Poses", np.ndarray]:
        """Poses at ``stamps_ns (n,)``: centres linear and rotations slerped between the bracketing poses
        (:func:`stages.common.interp.interp_poses`; valid within the poses' span when the bracketing poses
        are at most ``max_gap_ns`` apart). Returns the poses of the valid stamps (``frame_id`` from the
        given ids, else -1; ``table_row`` the query index) and the validity ``(n,)``."""
        query = np.asarray(stamps_ns, np.int64).reshape(-1)
        by_time = np.argsort(self.stamp_ns, kind="stable")
        q = matrix_to_quat(self.R_wc[by_time]) if len(self) else np.zeros((0, 4))
        xyz, quat, ok = interp_poses(self.stamp_ns[by_time], self.centre[by_time], q, query, max_gap_ns)
        ok = ok & np.isfinite(xyz).all(1) & np.isfinite(quat).all(1)
        fid = np.full(len(query), _NO_FRAME, np.int64) if frame_id is None else np.asarray(frame_id, np.int64)
        R = quat_to_matrix(quat[ok]) if ok.any() else np.zeros((0, 3, 3))
        none = np.zeros(0, np.int64)
        return Poses(fid[ok], query[ok], R, xyz[ok], np.flatnonzero(ok).astype(np.int64), none, none), ok

    def to_camera(self, X: np.ndarray, rows) -> np.ndarray:
        """World points ``X (..., 3)`` [m, ENU] in the optical frames of poses ``rows`` (an int: one pose for
        every point; an index array broadcasting with ``X``) [m]."""
        return projection.to_camera(X, self.R_wc[rows], self.centre[rows])

    def to_world(self, Xc: np.ndarray, rows) -> np.ndarray:
        """Optical-frame points ``Xc (..., 3)`` [m] of poses ``rows`` in ENU [m]."""
        return projection.to_world(Xc, self.R_wc[rows], self.centre[rows])

    def project(self, K: Intrinsics, X: np.ndarray, rows) -> tuple[np.ndarray, np.ndarray]:
        """Pixels ``(..., 2)`` [px] (NaN behind the camera) and depths ``(...)`` [m] of world points ``X``."""
        return projection.project(K, self.to_camera(X, rows))

    def reprojection_px(self, K: Intrinsics, X: np.ndarray, uv: np.ndarray, rows) -> np.ndarray:
        """Pixel error ``(...)`` of world points ``X`` against measured pixels ``uv (..., 2)`` seen from poses
        ``rows``; ``inf`` behind the camera (:func:`stages.common.projection.reprojection_px`)."""
        return projection.reprojection_px(K, self.to_camera(X, rows), uv)


def _column(table: pa.Table, name: str, dtype) -> np.ndarray:
    return table.column(name).to_numpy(zero_copy_only=False).astype(dtype)
