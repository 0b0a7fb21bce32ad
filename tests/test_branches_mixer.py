"""The learned branch mixer (paper 000's token mixer): its scan, its outputs on a tiny token sequence, its
committed weights and their card, and the stage with ``labeller: mixer``."""

from __future__ import annotations

import io
import re

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from schemas.errors import ArtifactError
from stages.branches import BranchesConfig, branches
from stages.branches import labeller as lb
from stages.branches.config import MixerConfig
from stages.branches.mixer_features import N_FEATURES, token_features
from stages.branches.mixer_model import (
    BranchMixer,
    MixerArch,
    predict,
    selective_scan,
    window_starts,
)
from stages.branches.stage import map_tokens
from tests.worlds import branches as wb

CARD = lb.WEIGHTS_DIR / "MODEL_CARD.md"
MIXER = BranchesConfig(labeller="mixer")


def test_the_chunked_scan_is_the_recurrence():
    g = torch.Generator().manual_seed(0)
    b, T, H, P, N = 2, 37, 3, 2, 4  # T not a multiple of the chunk: the padding is exercised
    u = torch.randn(b, T, H, P, generator=g, dtype=torch.float64)
    delta = torch.rand(b, T, H, generator=g, dtype=torch.float64)
    a = 3 * torch.rand(H, generator=g, dtype=torch.float64)
    B, C = (torch.randn(b, T, N, generator=g, dtype=torch.float64) for _ in range(2))
    D = torch.randn(H, P, generator=g, dtype=torch.float64)
    y = selective_scan(u, delta, a, B, C, D, chunk=8)
    h = torch.zeros(b, H, P, N, dtype=torch.float64)
    ref = []
    for t in range(T):
        h = torch.exp(-delta[:, t, :, None, None] * a[:, None, None]) * h + \
            (delta[:, t, :, None] * u[:, t])[..., None] * B[:, t, None, None, :]
        ref.append((h * C[:, t, None, None, :]).sum(-1) + D * u[:, t])
    # the same sums of at most T terms of size ~1 in another order: float64 rounding, ~T * 1e-16
    assert torch.allclose(y, torch.stack(ref, 1), atol=1e-12, rtol=0)


def test_windows_cover_every_token_twice_except_at_the_ends():
    starts = window_starts(10_000, 2048)
    hits = np.zeros(10_000)
    for s in starts:
        hits[s:s + 2048] += 1
    assert hits.min() >= 1 and starts[-1] + 2048 == 10_000
    assert (hits[1024:-1024] >= 2).all()


def _tiny_tokens(tmp_path, perm=None):
    xyz = wb.world(per_m2=20_000)
    xyz = xyz if perm is None else xyz[perm]
    tok = map_tokens(xyz, np.abs(xyz[:, 1]), BranchesConfig())
    centres = np.c_[np.linspace(0, 5, 51), np.zeros(51), np.zeros(51)]
    return tok, token_features(tok, None, None, centres)


def test_outputs_on_a_tiny_token_sequence_have_their_shapes_and_repeat(tmp_path):
    tok, feats = _tiny_tokens(tmp_path)
    T = len(tok.xyz)
    assert feats.shape == (T, N_FEATURES) and np.isfinite(feats).all()
    torch.manual_seed(0)
    model = BranchMixer(MixerArch(window=256))  # several windows over the few hundred tokens
    score = np.arange(T, dtype=np.float64)[::-1].copy()
    conf = np.ones(T, np.float32)
    prob, radius, offset = predict(model, feats, score, conf)
    assert prob.shape == (T,) and radius.shape == (T,) and offset.shape == (T, 3)
    assert ((prob > 0) & (prob < 1)).all() and (radius > 0).all()
    again = predict(model, feats, score, conf)
    assert all(np.array_equal(x, y) for x, y in zip((prob, radius, offset), again))


def test_the_mixer_result_does_not_depend_on_the_input_point_order(tmp_path):
    """The tokens are a function of the point set and come Morton-ordered, so the mixer sees the same sequence."""
    a_tok, a = _tiny_tokens(tmp_path)
    perm = np.random.default_rng(3).permutation(len(wb.world(per_m2=20_000)))
    b_tok, b = _tiny_tokens(tmp_path, perm)
    assert np.array_equal(a, b)
    centres = np.c_[np.linspace(0, 5, 51), np.zeros(51), np.zeros(51)]
    pa_ = lb.mixer_outputs(a_tok, None, None, centres, MIXER)
    pb_ = lb.mixer_outputs(b_tok, None, None, centres, MIXER)
    assert all(np.array_equal(x, y) for x, y in zip(pa_, pb_))


def test_the_committed_weights_are_the_ones_the_card_names():
    card = CARD.read_text()
    named = re.search(r"sha256 `([0-9a-f]{64})`", card)
    assert named, "MODEL_CARD.md names no sha256"
    assert lb.sha256(lb.WEIGHTS_DIR / lb.WEIGHTS_FILE) == named.group(1) == lb.WEIGHTS_SHA256


def test_truncated_weights_give_a_one_line_error_naming_the_file(tmp_path):
    bad = tmp_path / "branch_mixer.pt"
    blob = (lb.WEIGHTS_DIR / lb.WEIGHTS_FILE).read_bytes()
    bad.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(ArtifactError) as err:
        lb.load_mixer(bad)
    msg = str(err.value)
    assert str(bad) in msg and "\n" not in msg
    with pytest.raises(ArtifactError, match="no branch mixer weights"):
        lb.load_mixer(tmp_path / "missing.pt")


def test_the_stage_with_the_mixer_gives_byte_identical_capsules_for_a_permuted_map(tmp_path):
    xyz = np.vstack([wb.world(per_m2=20_000), np.random.default_rng(7).uniform([0, 1.0, -1.3], [4, 1.8, -0.2],
                                                                                (3000, 3))])
    perm = np.random.default_rng(11).permutation(len(xyz))
    out = []
    for name, pts in (("a", xyz), ("b", xyz[perm])):
        caps = branches(wb.semantic_map(pts, tmp_path / f"{name}.parquet"), wb.drive(), config=MIXER)
        buf = io.BytesIO()
        pq.write_table(caps["branch_capsules"], buf)
        out.append(buf.getvalue())
    assert out[0] == out[1]


def test_mixer_config_defaults_to_the_committed_weights():
    assert lb.weights_path(BranchesConfig(mixer=MixerConfig())) == lb.WEIGHTS_DIR / lb.WEIGHTS_FILE
    assert BranchesConfig().labeller == "geometric"
