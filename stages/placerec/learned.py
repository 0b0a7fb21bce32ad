"""Learned place descriptors in PyTorch: SCDCE-3D (paper 001, Eq. 1-7) and a mean-pooling baseline.

SCDCE-3D: a shared-MLP point backbone gives point features ``x_feat (B, C, N)`` and, through an auxiliary
MLP branch, intermediate embeddings whose global average ``g (B, C)`` drives a bottleneck + sigmoid channel
weighting ``s``; ``F = x_feat * s`` (Eq. 1). ``F_mean`` is the point mean (Eq. 2); the soft-weighted
covariance centres the features, weighs each point by ``1 - sigmoid(r_i - o)`` with the offset
``o = mean(r) + lambda * std(r)`` (learnable lambda, Eq. 3-5) and sums ``w_i F_i F_i^T`` (Eq. 6); both
statistics are projected by their own linear layers and concatenated (Eq. 7). Descriptors are L2-normalised.

The mean-pooling baseline (PointNetVLAD-like, without NetVLAD's clusters) has the same backbone without the
channel enhancement and pools by the mean only.

Points are the scan's returns within ``max_range_m`` (the Scan Context radius), turned into a yaw-free frame
(:func:`canonical_yaw`: not in the paper, whose drives keep one heading; a later date's reversed drive needs
it), scaled by the range, and sampled to ``points_per_scan`` (with replacement when the scan has fewer).
"""

from __future__ import annotations

import itertools
import logging
import pickle
from pathlib import Path

import numpy as np

from schemas.errors import ArtifactError, ConfigError
from stages.placerec.config import PlacerecConfig

log = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
"""the committed weights: ``<descriptor>.pt`` (state dict + architecture), described by MODEL_CARD.md"""


def _torch():
    import torch

    return torch


def soft_weighted_covariance(F, lam):
    """Eq. 3-6: ``(B, C * C)`` soft-weighted covariance of point features ``F (B, C, N)`` and the weights ``(B, N)``.

    ``r_i = |F_i - mean|``, ``o = mean(r) + lam * std(r)``, ``w_i = (1 - sigmoid(r_i - o)) / sum_j (...)``,
    ``cov = sum_i w_i (F_i - mean)(F_i - mean)^T``.
    """
    import torch

    mean = F.mean(-1)
    res = F - mean[:, :, None]  # Eq. 3
    r = res.norm(dim=1)
    o = r.mean(-1, keepdim=True) + lam * r.std(-1, unbiased=False, keepdim=True)  # Eq. 4
    w = 1.0 - torch.sigmoid(r - o)
    w = w / w.sum(-1, keepdim=True)  # Eq. 5
    return torch.bmm(res * w[:, None, :], res.transpose(1, 2)).flatten(1), w  # Eq. 6


def build_model(kind: str, channels: int = 32, dim: int = 128, hidden: int = 16):
    """An untrained ``scdce3d`` or ``mean_pool`` network (``channels`` C, descriptor length ``dim``)."""
    torch = _torch()
    nn = torch.nn

    def mlp(sizes: list[int]) -> nn.Sequential:
        layers: list[nn.Module] = []
        for a, b in itertools.pairwise(sizes):
            layers += [nn.Conv1d(a, b, 1), nn.BatchNorm1d(b), nn.ReLU()]
        return nn.Sequential(*layers)

    class Backbone(nn.Module):
        """Shared point MLP: ``x_feat (B, C, N)`` and the auxiliary branch's ``x_mid`` input (B, hidden*2, N)."""

        def __init__(self):
            super().__init__()
            self.stem = mlp([3, hidden, 2 * hidden])
            self.head = mlp([2 * hidden, channels])

        def forward(self, x):
            h = self.stem(x)
            return self.head(h), h

    class SCDCE3D(nn.Module):
        def __init__(self):
            super().__init__()
            self.backbone = Backbone()
            self.aux = mlp([2 * hidden, channels])  # auxiliary MLP branch -> intermediate embeddings
            self.excite = nn.Sequential(nn.Linear(channels, max(channels // 4, 1)), nn.ReLU(),
                                        nn.Linear(max(channels // 4, 1), channels), nn.Sigmoid())
            self.lam = nn.Parameter(torch.tensor(1.0))  # Eq. 4's learnable lambda
            self.proj_mean = nn.Linear(channels, dim // 2)
            self.proj_cov = nn.Linear(channels * channels, dim - dim // 2)

        def forward(self, x):
            """``x (B, 3, N)`` -> ``(D, D_mean, D_cov)``, each L2-normalised."""
            feat, h = self.backbone(x)
            g = self.aux(h).mean(-1)  # global average of x_mid: (B, C)
            F = feat * self.excite(g)[:, :, None]  # Eq. 1
            mean = F.mean(-1)  # Eq. 2
            cov, _ = soft_weighted_covariance(F, self.lam)  # Eq. 3-6
            dm, dc = self.proj_mean(mean), self.proj_cov(cov)
            D = torch.cat([dm, dc], 1)  # Eq. 7
            unit = torch.nn.functional.normalize
            return unit(D, dim=1), unit(dm, dim=1), unit(dc, dim=1)

    class MeanPool(nn.Module):
        def __init__(self):
            super().__init__()
            self.backbone = Backbone()
            self.proj = nn.Linear(channels, dim)

        def forward(self, x):
            feat, _ = self.backbone(x)
            return (torch.nn.functional.normalize(self.proj(feat.mean(-1)), dim=1),)

    if kind == "scdce3d":
        return SCDCE3D()
    if kind == "mean_pool":
        return MeanPool()
    raise ConfigError(f"placerec.descriptor {kind!r}: no such learned descriptor (scdce3d, mean_pool)")


def canonical_yaw(p: np.ndarray) -> np.ndarray:
    """Points ``p (N, 3)`` in a yaw-free frame: rotated so that the XY principal axis (along the row, in an
    orchard) is x, then folded by ``(x, y) -> (|x|, y sign x)``.

    The axis is a line, known up to a half turn, and the fold maps a point and its half-turned copy to the same
    point, so a scan and the same scan yawed by any angle give the same input (a drive reversed between dates
    is a half turn). Scan Context gets the same invariance by searching its column shifts.
    """
    q = p[:, :2] - p[:, :2].mean(0)
    cxx, cyy, cxy = (q[:, 0] ** 2).mean(), (q[:, 1] ** 2).mean(), (q[:, 0] * q[:, 1]).mean()
    a = 0.5 * np.arctan2(2 * cxy, cxx - cyy)  # the principal axis' angle, modulo a half turn
    c, s = np.cos(a), np.sin(a)
    x, y = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]
    sign = np.where(x < 0, -1.0, 1.0).astype(p.dtype)
    return np.stack([x * sign, y * sign, p[:, 2]], 1).astype(p.dtype)


def prepare(points: np.ndarray, n: int, max_range_m: float, rng: np.random.Generator) -> np.ndarray:
    """``(3, n)`` float32 network input: returns within range in the :func:`canonical_yaw` frame, scaled by the
    range, sampled to ``n``."""
    p = np.asarray(points, np.float32)
    p = p[np.isfinite(p).all(1) & (np.hypot(p[:, 0], p[:, 1]) < max_range_m)]
    if not len(p):
        return np.zeros((3, n), np.float32)
    p = canonical_yaw(p)
    idx = rng.choice(len(p), n, replace=len(p) < n)
    return (p[idx] / np.float32(max_range_m)).T.copy()


def save_weights(model, kind: str, arch: dict, path: Path, extra: dict | None = None) -> Path:
    torch = _torch()
    torch.save({"kind": kind, "arch": arch, "state": model.state_dict(), **(extra or {})}, str(path))
    return Path(path)


def load_model(kind: str, path: Path | None = None):
    """The network of ``kind`` with its weights (``path`` or the committed ``weights/<kind>.pt``), in eval mode."""
    torch = _torch()
    path = Path(path) if path else WEIGHTS_DIR / f"{kind}.pt"
    if not path.is_file():
        raise ArtifactError(f"{path}: no weights for placerec.descriptor {kind!r}; train them with "
                            "`orchard train-placerec` or set placerec.weights")
    try:
        blob = torch.load(str(path), map_location="cpu", weights_only=True)
    except (RuntimeError, OSError, EOFError, pickle.UnpicklingError) as exc:  # what torch.load raises
        raise ArtifactError(f"{path}: unreadable weights ({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    if blob.get("kind") != kind:
        raise ArtifactError(f"{path}: weights are for {blob.get('kind')!r}, placerec.descriptor is {kind!r}")
    model = build_model(kind, **blob["arch"])
    model.load_state_dict(blob["state"])
    return model.eval()


def weights_path(cfg: PlacerecConfig) -> Path:
    """The weights file a learned descriptor of ``cfg`` loads."""
    return Path(cfg.weights) if cfg.weights else WEIGHTS_DIR / f"{cfg.descriptor}.pt"


def describe_learned(points: list[np.ndarray], cfg: PlacerecConfig, model=None, batch: int = 16) -> np.ndarray:
    """``(K, dim)`` float32 descriptors of the scans (sampling seeded by the scan's position in the list)."""
    torch = _torch()
    model = model if model is not None else load_model(cfg.descriptor, weights_path(cfg))
    out = []
    with torch.no_grad():
        for a in range(0, len(points), batch):
            x = np.stack([prepare(p, cfg.points_per_scan, cfg.scan_context.max_range_m,
                                  np.random.default_rng([a + i, 1])) for i, p in enumerate(points[a:a + batch])])
            out.append(model(torch.from_numpy(x))[0].numpy())
    dim = model(torch.zeros(2, 3, 16))[0].shape[1] if not out else out[0].shape[1]
    return np.concatenate(out).astype(np.float32) if out else np.zeros((0, dim), np.float32)
