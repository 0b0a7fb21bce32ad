"""The learned token mixer of paper 000 (§Geometry-Gated MambaMixer), small, in plain PyTorch.

Tokens come in Morton order. Each of ``blocks`` blocks runs two selective state-space streams, one over the
Morton sequence and one over the scale order (Eq. 5) restored to the Morton order by its integer inverse
permutation, and mixes them with a channel-wise confidence gate (Eq. 9-10); a feed-forward layer follows. A
stream is normalisation, input projection, a depth-wise convolution of five tokens, and the selective
recurrence (Eq. 7-8) run forward and backward with the same parameters and a direction embedding, the two
outputs concatenated and projected. A per-token head gives the branch-likeness logit and the log radius.

The recurrence, per channel e and state n, with a token-dependent step Δ_t (so that strong evidence persists
and isolated noise decays), is ``h_t = exp(-Δ_t a) h_{t-1} + Δ_t B_t x_t``, ``y_t = C_t · h_t + D x_t``: the
decay is one scalar per channel and token (as in Mamba-2), which lets :func:`selective_scan` run in chunks of
``CHUNK`` tokens in parallel (a lower-triangular decay matrix inside each chunk) and carry the state from chunk
to chunk in a short loop. Sequences are processed in windows of ``window`` tokens (half overlapping, the
logits of the two windows over a token averaged), each with its own scale order: a window of the map is a
frame's worth of tokens, as in the paper, and training and inference see the same sequences.

Importing this module imports torch: only the mixer labeller and its training do.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

CHUNK = 16
"""tokens per chunk of the parallel scan [-]"""
OFFSET_SCALE_M = 0.05
"""the offset head's unit [m] (about the thickest branches' radius)"""


@dataclass(frozen=True)
class MixerArch:
    """Sizes of the mixer: ``features`` inputs per token, model width ``width``, expansion ``expand`` of the
    streams, ``state`` size N, ``blocks`` blocks, ``window`` tokens per window, ``heads`` heads of the recurrence (one decay each)."""

    features: int = 25
    width: int = 32
    expand: int = 2
    state: int = 16
    blocks: int = 2
    window: int = 2048
    heads: int = 8

    def to_dict(self) -> dict:
        return asdict(self)


def selective_scan(u: torch.Tensor, delta: torch.Tensor, a: torch.Tensor, B: torch.Tensor, C: torch.Tensor,
                   D: torch.Tensor, chunk: int = CHUNK) -> torch.Tensor:
    """Eq. 7-8 over sequences of ``H`` heads of ``P`` channels: ``u (b, T, H, P)``, steps ``delta (b, T, H)``,
    decay rates ``a (H,)`` > 0, ``B, C (b, T, N)``, skip ``D (H, P)`` -> ``y (b, T, H, P)``; per head,
    ``h_t = exp(-delta_t a) h_{t-1} + delta_t u_t B_t^T`` (state ``(P, N)``), ``y_t = h_t C_t + D u_t``,
    ``h_0 = 0``."""
    b, T, Hh, P = u.shape
    pad = (-T) % chunk
    if pad:
        u, delta = F.pad(u, (0, 0, 0, 0, 0, pad)), F.pad(delta, (0, 0, 0, pad))
        B, C = F.pad(B, (0, 0, 0, pad)), F.pad(C, (0, 0, 0, pad))
    K = (T + pad) // chunk
    du = (delta[..., None] * u).reshape(b, K, chunk, Hh, P)
    s = torch.cumsum((-delta * a).reshape(b, K, chunk, Hh), dim=2)  # log decay from the chunk's start, <= 0
    Bc, Cc = B.reshape(b, K, chunk, -1), C.reshape(b, K, chunk, -1)
    # inside a chunk: y_t = sum_{r <= t} exp(s_t - s_r) (C_t . B_r) du_r
    causal = torch.tril(torch.ones(chunk, chunk, dtype=torch.bool, device=u.device))
    diff = s[:, :, :, None, :] - s[:, :, None, :, :]  # (b, K, t, r, H)
    decay = torch.exp(diff.masked_fill(~causal[None, None, :, :, None], -torch.inf))
    M = torch.einsum("bktn,bkrn->bktr", Cc, Bc)[..., None] * decay
    y = torch.einsum("bktrh,bkrhp->bkthp", M, du)
    # chunk to chunk: the state at each chunk's end, carried in a loop over the chunks
    tail = torch.exp(s[:, :, -1:, :] - s)  # (b, K, L, H)
    S = torch.einsum("bklhp,bkln->bkhpn", tail[..., None] * du, Bc)
    total = torch.exp(s[:, :, -1, :])  # (b, K, H)
    h = torch.zeros(b, Hh, P, B.shape[-1], dtype=u.dtype, device=u.device)
    starts = []
    for k in range(K):
        starts.append(h)
        h = total[:, k, :, None, None] * h + S[:, k]
    Hs = torch.stack(starts, 1)  # (b, K, H, P, N): the state entering each chunk
    y = y + torch.exp(s)[..., None] * torch.einsum("bkln,bkhpn->bklhp", Cc, Hs)
    y = y.reshape(b, K * chunk, Hh, P)[:, :T]
    return y + D * u[:, :T]


class Stream(nn.Module):
    """One selective stream (paper 000 §Selective Spatial and Scale Streams) over a sequence ``(b, T, d)``."""

    def __init__(self, arch: MixerArch):
        super().__init__()
        d, E, N = arch.width, arch.width * arch.expand, arch.state
        self.norm = nn.LayerNorm(d)
        self.in_proj = nn.Linear(d, 2 * E)
        self.conv = nn.Conv1d(E, E, 5, padding=2, groups=E)
        Hh = arch.heads
        self.heads = Hh
        self.direction = nn.Parameter(torch.zeros(2, E))
        self.dt = nn.Linear(E, Hh)
        self.bc = nn.Linear(E, 2 * N, bias=False)
        self.log_a = nn.Parameter(torch.log(torch.linspace(1.0, 16.0, Hh)))
        self.D = nn.Parameter(torch.ones(Hh, E // Hh))
        self.out_proj = nn.Linear(2 * E, d)
        with torch.no_grad():  # steps of 0.001-0.1 at the start: long and short memories, stable early training
            self.dt.bias.copy_(torch.log(torch.expm1(torch.exp(torch.linspace(math.log(1e-3), math.log(0.1), Hh)))))
            self.out_proj.weight.mul_(0.1)  # the residual starts near zero (paper: residual scales near zero)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        xz = self.in_proj(self.norm(x))
        u, z = xz.chunk(2, dim=-1)
        u = F.silu(self.conv(u.transpose(1, 2)).transpose(1, 2))
        ys = []
        for k, seq in enumerate((u, u.flip(1))):
            v = seq + self.direction[k]
            delta = F.softplus(self.dt(v))
            Bm, Cm = self.bc(v).chunk(2, dim=-1)
            b, T, E = v.shape
            y = selective_scan(v.reshape(b, T, self.heads, E // self.heads), delta, torch.exp(self.log_a), Bm, Cm,
                               self.D).reshape(b, T, E)
            ys.append(y if k == 0 else y.flip(1))
        y = torch.cat(ys, -1) * F.silu(torch.cat([z, z], -1))
        return self.out_proj(y)


class Block(nn.Module):
    """Morton and scale streams, the confidence gate (Eq. 9-10) and a feed-forward layer."""

    def __init__(self, arch: MixerArch):
        super().__init__()
        d = arch.width
        self.spatial = Stream(arch)
        self.scale = Stream(arch)
        self.gate = nn.Linear(3 * d + 1, d)
        self.ff = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, 2 * d), nn.GELU(), nn.Linear(2 * d, d))

    def forward(self, x: torch.Tensor, perm: torch.Tensor, inverse: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        ym = self.spatial(x)
        ys = torch.gather(self.scale(torch.gather(x, 1, perm[..., None].expand_as(x))), 1,
                          inverse[..., None].expand_as(x))
        alpha = torch.sigmoid(self.gate(torch.cat([x, ym, ys, q.detach()[..., None]], -1)))
        x = x + alpha * ym + (1 - alpha) * ys
        return x + self.ff(x)


class BranchMixer(nn.Module):
    """Token features ``(b, T, features)`` in Morton order, the scale order of each window ``perm (b, T)`` and
    its inverse, and the confidence ``q (b, T)`` -> branch logits ``(b, T)``, log radii [log m] ``(b, T)`` and
    centreline offset votes [m, ENU] ``(b, T, 3)`` (token centre to its branch's axis)."""

    def __init__(self, arch: MixerArch = MixerArch()):
        super().__init__()
        self.arch = arch
        self.embed = nn.Linear(arch.features, arch.width)
        self.blocks = nn.ModuleList([Block(arch) for _ in range(arch.blocks)])
        self.norm = nn.LayerNorm(arch.width)
        self.head = nn.Linear(arch.width, 5)

    def forward(self, feats: torch.Tensor, perm: torch.Tensor, inverse: torch.Tensor, q: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = self.embed(feats)
        for blk in self.blocks:
            x = blk(x, perm, inverse, q)
        out = self.head(self.norm(x))
        return out[..., 0], out[..., 1], out[..., 2:] * OFFSET_SCALE_M


def window_scale_order(score: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The scale order of one window (ties by position) and its inverse, both ``(W,)`` int64."""
    perm = np.lexsort((np.arange(len(score)), score))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    return perm, inv


def window_starts(T: int, window: int) -> list[int]:
    """Starts of the half-overlapping windows over ``T`` tokens (the last one ends at ``T``)."""
    if T <= window:
        return [0]
    step = window // 2
    starts = list(range(0, T - window + 1, step))
    if starts[-1] + window < T:
        starts.append(T - window)
    return starts


@torch.no_grad()
def predict(model: BranchMixer, feats: np.ndarray, score: np.ndarray, conf: np.ndarray, batch: int = 8
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Branch probability ``(T,)``, radius [m] ``(T,)`` and offset vote [m] ``(T, 3)`` of Morton-ordered
    tokens: ``feats (T, F)``, their Eq. 5 scores ``(T,)`` and confidences ``(T,)``; the windows' outputs
    averaged where they overlap."""
    model.eval()
    T, W = len(feats), model.arch.window
    logit, logr, off, hits = np.zeros(T), np.zeros(T), np.zeros((T, 3)), np.zeros(T)
    if T == 0:
        return logit, logr, off
    starts = window_starts(T, W)
    for i in range(0, len(starts), batch):
        group = starts[i:i + batch]
        n = min(W, T)
        sl = [slice(a, a + n) for a in group]
        orders = [window_scale_order(score[s]) for s in sl]
        f = torch.from_numpy(np.stack([feats[s] for s in sl]).astype(np.float32))
        perm = torch.from_numpy(np.stack([o[0] for o in orders]))
        inv = torch.from_numpy(np.stack([o[1] for o in orders]))
        q = torch.from_numpy(np.stack([conf[s] for s in sl]).astype(np.float32))
        lo, lr, of = model(f, perm, inv, q)
        for k, s in enumerate(sl):
            logit[s] += lo[k].double().numpy()
            logr[s] += lr[k].double().numpy()
            off[s] += of[k].double().numpy()
            hits[s] += 1
    logit /= hits
    logr /= hits
    off /= hits[:, None]
    return 1.0 / (1.0 + np.exp(-logit)), np.exp(logr), off


def parameter_count(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))


__all__ = ["BranchMixer", "MixerArch", "parameter_count", "predict", "selective_scan", "window_starts"]
