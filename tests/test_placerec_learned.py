"""SCDCE-3D's pieces (paper 001 Eq. 1-10) against direct computations, weight files, reproducible training."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from stages.placerec.config import PlacerecConfig
from stages.placerec.learned import (
    build_model,
    canonical_yaw,
    describe_learned,
    load_model,
    save_weights,
    soft_weighted_covariance,
)
from stages.placerec.train import TrainingSet, TrainSettings, top_k_triplet, train

ARCH = {"channels": 8, "dim": 16, "hidden": 4}


def test_soft_weighted_covariance_is_eq_3_to_6():
    g = np.random.default_rng(0)
    F = g.normal(size=(2, 5, 40))
    F[0, :, 7] += 25.0  # an outlier point: far beyond the offset, its weight must vanish
    lam = 0.7
    cov, w = soft_weighted_covariance(torch.from_numpy(F), torch.tensor(lam, dtype=torch.float64))
    for b in range(2):
        res = F[b] - F[b].mean(1, keepdims=True)
        r = np.linalg.norm(res, axis=0)
        o = r.mean() + lam * r.std()
        ww = 1 - 1 / (1 + np.exp(-(r - o)))
        ww /= ww.sum()
        assert np.allclose(w[b].numpy(), ww)
        assert np.allclose(cov[b].numpy().reshape(5, 5), (ww * res) @ res.T)
    assert w[0, 7] < 1e-6 and np.isclose(float(w[0].sum()), 1.0)


def test_models_give_unit_descriptors_and_lambda_learns():
    x = torch.randn(4, 3, 64)
    m = build_model("scdce3d", **ARCH)
    D, Dm, Dc = m(x)
    assert D.shape == (4, 16) and Dm.shape == (4, 8) and Dc.shape == (4, 8)
    assert torch.allclose(D.norm(dim=1), torch.ones(4), atol=1e-5)
    D[:, 0].sum().backward()
    assert m.lam.grad is not None and float(m.lam.grad.abs()) > 0
    (B,) = build_model("mean_pool", **ARCH)(x)
    assert B.shape == (4, 16)


def test_top_k_triplet_is_eq_9():
    D = torch.tensor([[0.0, 0.0], [0.1, 0.0], [0.3, 0.0], [0.4, 0.0], [2.0, 0.0]])
    neg = torch.tensor([[False, False, True, True, True]])
    # anchor 0, positive 1 (d 0.1); negatives at 0.3, 0.4, 2.0: k = 2 hardest -> mean 0.35; 0.1 - 0.35 + 0.5
    loss = top_k_triplet(D, torch.tensor([0]), torch.tensor([1]), neg, margin=0.5, k=2)
    assert float(loss) == pytest.approx(0.25)


def _tiny_set() -> TrainingSet:
    from tests.worlds import placerec as world

    pts = world.block(seed=5, rows=2)
    P, XY, SEG, REC = [], [], [], []
    for r, rev in enumerate((False, True)):
        d = world.drive(reverse=rev, step_m=2.0)
        P += world.scans(pts, d, r)
        XY.append(d.xyz[:, :2])
        SEG.append(d.corridor)
        REC.append(np.full(len(d.corridor), r))
    return TrainingSet(points=P, xy=np.concatenate(XY), segment=np.concatenate(SEG),
                       orchard=np.zeros(len(P), int), recording=np.concatenate(REC))


def test_training_is_reproducible_and_weights_round_trip(tmp_path):
    data = _tiny_set()
    s = TrainSettings(steps=2, places=4, points=128, seed=3, arch=ARCH)
    a, ha = train("scdce3d", data, s)
    b, hb = train("scdce3d", data, s)
    assert ha == hb
    for (ka, va), (_, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(va, vb), ka
    path = save_weights(a, "scdce3d", ARCH, tmp_path / "scdce3d.pt")
    back = load_model("scdce3d", path)  # torch.load(weights_only=True) inside
    cfg = PlacerecConfig(descriptor="scdce3d", points_per_scan=128)
    assert np.array_equal(describe_learned(data.points[:3], cfg, model=a), describe_learned(data.points[:3], cfg,
                                                                                           model=back))


def test_top_k_triplet_with_few_or_no_negatives():
    D = torch.tensor([[0.0, 0.0], [0.1, 0.0], [0.3, 0.0], [5.0, 0.0]])
    # anchor 0 has one negative (0.3): it averages that one; anchor 3 has none and is left out
    neg = torch.tensor([[False, False, True, False], [False, False, False, False]])
    loss = top_k_triplet(D, torch.tensor([0, 3]), torch.tensor([1, 2]), neg, margin=0.5, k=5)
    assert float(loss) == pytest.approx(0.1 - 0.3 + 0.5)
    assert float(top_k_triplet(D, torch.tensor([3]), torch.tensor([2]), neg[1:], margin=0.5, k=5)) == 0.0


@pytest.mark.parametrize("deg", [0.0, 37.0, 180.0, 251.0])
def test_a_yawed_scan_gets_the_same_descriptor(deg):
    """canonical_yaw undoes any yaw (the principal axis is a line, the fold maps a half turn onto itself), so a
    network fed the same sampled points gives the same descriptor; float32 rounding of the rotated points
    (~1e-7 relative on 20 m) leaves the unit descriptors equal to ~1e-5."""
    rng = np.random.default_rng(4)
    # an elongated, asymmetric scene: a row along x, a post on one side (so only the fold makes a half turn equal)
    p = np.r_[rng.normal(0, 1, (600, 3)) * [6.0, 1.0, 0.5], rng.normal(0, 0.1, (60, 3)) + [4.0, 2.0, 1.0]]
    a = np.radians(deg)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    q = p @ R.T
    np.testing.assert_allclose(canonical_yaw(q), canonical_yaw(p), atol=1e-9)
    model = build_model("scdce3d", **ARCH).eval()
    cfg = PlacerecConfig(descriptor="scdce3d", points_per_scan=256)
    np.testing.assert_allclose(describe_learned([q.astype(np.float32)], cfg, model=model),
                               describe_learned([p.astype(np.float32)], cfg, model=model), atol=1e-5)
