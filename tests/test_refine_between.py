"""The between factors do not turn the refined rotations after the fused positions' drift (issue 11, item 3).

GTSAM measures a between factor's translation in the first pose's frame, ``R_i^T (t_j - t_i)``. Measured on
fused poses whose centres drift, its direction is off by the drift's slope, and a refined pose on the GNSS
centres can only honour it by turning. At the paper's 1 cm per frame the factors claim the fused
displacement far better than it is (on the calibration twin the fused displacement over 3-10 s was off 3 to
4 times more than a 1 cm random walk allows), and they turn the map: the fault this world isolates, with
exact fused rotations (tests.worlds.refine.drifting_positions_world).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stages.refine import RefineConfig, refine
from tests.worlds.refine import drifting_positions_world

PERIOD = 60
"""frames of one period of the fused centres' drift"""


@pytest.fixture(scope="module")
def world():
    return drifting_positions_world(period_frames=PERIOD)


def honest_sigma_m(w) -> float:
    """The per-frame sigma of a random walk that grows as much as the fused displacement's error does over
    half a drift period (where that error peaks), per axis: the derivation of the run files' value."""
    half = PERIOD // 2
    err = (w.C_fused[half:] - w.C_fused[:-half]) - (w.C[half:] - w.C[:-half])
    return float(np.sqrt(np.mean(err ** 2)) / np.sqrt(half))


def rotation_rmse_deg(w, config: RefineConfig) -> float:
    t = refine(w.frame_poses, w.camera, w.landmarks_init, w.observations, None, config=config)["poses_refined"]
    R = Rotation.from_quat(np.stack([t.column(c).to_numpy() for c in ("qx", "qy", "qz", "qw")], 1)).as_matrix()
    angle = np.linalg.norm(Rotation.from_matrix(np.einsum("nij,nkj->nik", R, w.R)).as_rotvec(), axis=1)
    return float(np.degrees(np.sqrt(np.mean(angle ** 2))))


def test_between_factors_as_loose_as_the_fused_drift_do_not_turn_the_map(world):
    # the demo runs' landmark prior (data/runs/demo.yaml)
    cfg = lambda sigma: RefineConfig(landmark_prior_sigma_m=1.0, between_translation_sigma_m=sigma)
    sigma = honest_sigma_m(world)
    paper, honest = rotation_rmse_deg(world, cfg(0.01)), rotation_rmse_deg(world, cfg(sigma))
    # without any translation in the between factors, only vision and the GNSS priors set the rotations: the
    # limit of this world
    limit = rotation_rmse_deg(world, cfg(1e3))
    assert sigma > 2 * 0.01  # the paper's 1 cm is overconfident for this drift
    # the pull of the between factors on a rotation is their information (|d| / sigma)^2 against that of the
    # vision and the priors, I_v: it moves the rotation by the drift's slope times I_b / (I_b + I_v), which
    # falls with sigma. So the rotation error orders as limit < honest < paper; and the paper's error is above
    # the limit by more than the limit itself (its pull, not vision, sets it)
    assert limit < honest < paper
    assert paper - limit > limit
