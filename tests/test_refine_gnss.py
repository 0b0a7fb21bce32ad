"""ENU priors that know when GNSS is wrong (stages.refine.gnss): a multipath episode does not pull the poses.

The world (tests.worlds.refine.perturbed_world): 80 frames, priors = true centres + 2 cm noise, fused poses
10.7 cm off. A *multipath block* moves the priors of 20 consecutive frames by (1.5, -1.0, 0) m (1.8 m).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from stages.refine import RefineConfig, refine
from stages.refine.gnss import prior_sigmas
from stages.refine.problem import build_problem

OFFSET = np.array([1.5, -1.0, 0.0])
BLOCK = slice(30, 50)
N_BLOCK, N_FRAMES = 20, 80


def _set(fp: pa.Table, name: str, values) -> pa.Table:
    i = fp.schema.get_field_index(name)
    return fp.set_column(i, fp.schema.field(name), pa.array(values, type=fp.schema.field(name).type))


def with_fixes(fp: pa.Table, *, block_offset: np.ndarray, block_sigma_m: float, block_status: int) -> pa.Table:
    """``fp`` with every prior reported at 2 cm / 4 cm by an RTK fix (status 2), and the block's priors moved by
    ``block_offset`` [m] with the given reported horizontal sigma [m] (vertical twice it) and status."""
    prior = np.stack([fp.column(c).to_numpy() for c in ("prior_x_m", "prior_y_m", "prior_z_m")], 1)
    prior[BLOCK] += block_offset
    sigma = np.full(fp.num_rows, 0.02)
    sigma[BLOCK] = block_sigma_m
    status = np.full(fp.num_rows, 2)
    status[BLOCK] = block_status
    for k, c in enumerate(("prior_x_m", "prior_y_m", "prior_z_m")):
        fp = _set(fp, c, prior[:, k])
    return _set(_set(_set(fp, "prior_sigma_h_m", sigma), "prior_sigma_u_m", 2 * sigma), "prior_status", status)


def ape(world, fp: pa.Table, config: RefineConfig) -> float:
    """RMS distance of the refined camera centres from the true ones [m]."""
    out = refine(fp, world.camera, world.landmarks_init, world.observations, None, config=config)
    t = out["poses_refined"]
    C = np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    return float(np.sqrt(np.mean(np.sum((C - world.C) ** 2, 1))))


@pytest.fixture(scope="module")
def clean_ape(refine_world) -> float:
    """APE with honest priors everywhere, the stage's defaults (reported weighting, Cauchy)."""
    fp = with_fixes(refine_world.frame_poses, block_offset=np.zeros(3), block_sigma_m=0.02, block_status=2)
    return ape(refine_world, fp, RefineConfig())


def _sigma() -> float:
    """The default sigma of a prior reported at 2 cm: 2 cm and the 5 cm floor in quadrature [m]."""
    return float(np.hypot(0.02, RefineConfig().gnss.floor_m))


def test_optimistic_multipath_block_does_not_pull_the_robust_solve(refine_world, clean_ape):
    # the block claims 2 cm (RTK status) while it is 1.8 m off: only the robust loss can tell
    fp = with_fixes(refine_world.frame_poses, block_offset=OFFSET, block_sigma_m=0.02, block_status=2)
    robust = ape(refine_world, fp, RefineConfig())
    plain = ape(refine_world, fp, RefineConfig(gnss={"loss": "gaussian"}))
    sigma = _sigma()  # the block priors sit |offset| / sigma = 33 sigmas off
    # Cauchy's (k = 2.385) pull of a prior r sigmas off is r / (1 + (r/k)^2) < k^2 / r sigmas (0.17 at r = 33, against
    # r itself for the Gaussian). Held by the 60 honest priors (stiffness 1/sigma^2 each), the block shifts
    # a rigid trajectory by at most sigma N_block k^2 / (r N_in) = 3 mm; bending inside the block (between
    # factors allow ~1 cm per frame) adds at most a few mm more, so half a sigma (2.7 cm) above the clean
    # solve bounds it with margin (0.8 cm above measured)
    assert robust <= clean_ape + 0.5 * sigma
    # least squares moves a rigid trajectory by the mean offset over all priors, |offset| N_block / N_frames
    # = 0.45 m (0.447 m measured): the Gaussian solve is pulled by at least half of that
    assert plain >= 0.5 * np.linalg.norm(OFFSET) * N_BLOCK / N_FRAMES
    assert plain > 5 * robust


def test_reported_status_and_covariance_weight_the_priors(refine_world, clean_ape):
    # an honest receiver: the block is a plain fix (status 0) reporting 0.9 m; no robust loss needed
    fp = with_fixes(refine_world.frame_poses, block_offset=OFFSET, block_sigma_m=0.9, block_status=0)
    reported = ape(refine_world, fp, RefineConfig(gnss={"loss": "gaussian"}))
    fixed = ape(refine_world, fp, RefineConfig(gnss={"loss": "gaussian", "weighting": "fixed"}))
    # weighted by the status's least sigma (1.5 m, 28x the honest priors' 5.4 cm, so 1/780 of the weight),
    # the block moves a rigid trajectory by |offset| (20/780) / (60 + 20/780) = 0.8 mm; the same half-sigma
    # bound as above holds
    assert reported <= clean_ape + 0.5 * _sigma()
    # at the paper's one 0.5 m for every prior the block weighs as much as the honest priors (their mean is
    # 0.45 m off), and all of them are weak against the fused motion and the landmarks: the solve follows the
    # block far enough to end farther from the truth than the fused poses it started from (the failure this
    # weighting removes: refinement making a run worse)
    fused = float(np.sqrt(np.mean(np.sum((refine_world.C_fused - refine_world.C) ** 2, 1))))
    assert fixed > fused > reported


def test_prior_sigmas_follow_the_receiver(refine_world):
    fp = with_fixes(refine_world.frame_poses, block_offset=np.zeros(3), block_sigma_m=0.9, block_status=0)
    fp = _set(fp, "prior_sigma_h_m", pa.array([None] * 5 + [0.02] * (fp.num_rows - 5), pa.float64()))
    p, _ = build_problem(fp, refine_world.camera, refine_world.landmarks_init, refine_world.observations,
                         inliers_only=False)
    cfg = RefineConfig()
    s = prior_sigmas(p, cfg)
    floor = cfg.gnss.floor_m
    np.testing.assert_allclose(s.sigma[5:30, 0], np.hypot(0.02, floor))
    np.testing.assert_allclose(s.sigma[5:30, 1], np.hypot(0.04, floor))
    # the block's plain fixes: the larger of the reported 0.9 m and the status's least 1.5 m
    np.testing.assert_allclose(s.sigma[BLOCK, 0], np.hypot(cfg.gnss.status_min_sigma_m[0], floor))
    # no reported covariance: the paper's sigma
    np.testing.assert_allclose(s.sigma[:5], cfg.enu_translation_sigma_m)
    assert not s.reported[:5].any() and s.reported[5:].all()
    fixed = prior_sigmas(p, RefineConfig(gnss={"weighting": "fixed"}))
    np.testing.assert_allclose(fixed.sigma, cfg.enu_translation_sigma_m)
