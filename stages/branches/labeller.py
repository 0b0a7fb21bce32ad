"""Which tokens are branch-like: the geometric thresholds (the paper's baseline) or the learned token mixer.

The mixer (``labeller: mixer``) reads its weights from ``mixer.weights`` or the committed
``weights/branch_mixer.pt``; torch is imported only then. A missing or unreadable file is a one-line
:class:`ArtifactError` naming it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import pickle
from functools import lru_cache
from pathlib import Path

import numpy as np

from schemas.errors import ArtifactError
from stages.branches.capsules import branch_like
from stages.branches.config import BranchesConfig
from stages.branches.mixer_features import token_features
from stages.branches.scale_order import scale_score
from stages.branches.tokens import Tokens
from stages.common.occupancy import GroundHeight

log = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
"""the committed weights, described by MODEL_CARD.md there"""
WEIGHTS_FILE = "branch_mixer.pt"
"""the committed mixer's file name"""
WEIGHTS_SHA256 = "84ba50af67dfea62730b83f7fd612c0d4ed35f1317870dda0676dbe2fef8a7af"
"""sha256 of the committed weights (MODEL_CARD.md): checked when they load, and part of the stage's code, so
that new weights make the branches stage stale (the engine hashes the stage's sources, not its data files)"""


def weights_path(config: BranchesConfig) -> Path:
    return Path(config.mixer.weights) if config.mixer.weights else WEIGHTS_DIR / WEIGHTS_FILE


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@lru_cache(maxsize=4)
def _load(path: str, stamp: tuple[int, int]):
    """The mixer of weights file ``path`` (``stamp``: its size and mtime, so a new file is read again)."""
    import torch

    from stages.branches.mixer_model import BranchMixer, MixerArch

    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        model = BranchMixer(MixerArch(**blob["arch"]))
        model.load_state_dict(blob["state"])
    except (RuntimeError, OSError, EOFError, KeyError, TypeError, pickle.UnpicklingError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise ArtifactError(f"{path}: unreadable branch mixer weights (branches.mixer.weights; "
                            f"{type(exc).__name__}: {first})") from None
    return model.eval()


def load_mixer(path: Path):
    """The mixer with the weights at ``path``, in eval mode."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: no branch mixer weights (branches.mixer.weights); train them with "
                            "`orchard train-branches`")
    if path.resolve() == (WEIGHTS_DIR / WEIGHTS_FILE).resolve() and sha256(path) != WEIGHTS_SHA256:
        raise ArtifactError(f"{path}: sha256 {sha256(path)[:12]}... is not the committed weights' "
                            f"{WEIGHTS_SHA256[:12]}... (MODEL_CARD.md); update labeller.WEIGHTS_SHA256 after "
                            "`orchard train-branches`")
    st = path.stat()
    return _load(str(path), (st.st_size, st.st_mtime_ns))


def mixer_outputs(tok: Tokens, point_cls: np.ndarray | None, floor: GroundHeight | None, centres: np.ndarray,
                  config: BranchesConfig, model=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mixer's branch probability ``(T,)``, radius [m] ``(T,)`` and centreline offset vote [m] ``(T, 3)``
    for the Morton-ordered tokens ``tok``; ``centres (P, 3)`` the drive."""
    import torch

    from stages.branches.mixer_model import predict

    model = model if model is not None else load_mixer(weights_path(config))
    feats = token_features(tok, floor, point_cls, centres)
    score = scale_score(tok.radius_m, tok.linearity, tok.range_m, np.minimum(tok.confidence, 1.0),
                        config.scale_order)
    threads = torch.get_num_threads()
    torch.set_num_threads(config.mixer.threads)
    try:
        return predict(model, feats, score, np.minimum(tok.confidence, 1.0).astype(np.float32))
    finally:
        torch.set_num_threads(threads)


def label_tokens(tok: Tokens, point_cls: np.ndarray | None, floor: GroundHeight | None, centres: np.ndarray,
                 config: BranchesConfig) -> tuple[Tokens, np.ndarray]:
    """The tokens the capsules are fitted to and the mask ``(T,)`` of the branch-like ones, by
    ``config.labeller``: the geometric thresholds on ``tok``; or the mixer's probability (alone, or with the
    thresholds by ``mixer.mode``), the centres of the tokens it calls branch moved by their offset votes onto
    their branch's axis when ``mixer.offset_votes``."""
    if config.labeller == "geometric" or not len(tok.xyz):
        return tok, branch_like(tok, config.capsules, config.tokens)
    prob, _, offset = mixer_outputs(tok, point_cls, floor, centres, config)
    sure = prob >= config.mixer.threshold
    like = sure.copy()
    if config.mixer.mode == "filter":
        like &= branch_like(tok, config.capsules, config.tokens)
    elif config.mixer.mode == "union":
        like |= branch_like(tok, config.capsules, config.tokens)
    if config.mixer.offset_votes:  # the votes of the tokens the mixer calls branch
        tok = dataclasses.replace(tok, xyz=tok.xyz + offset * sure[:, None])
    return tok, like


__all__ = ["label_tokens", "load_mixer", "mixer_outputs", "sha256", "weights_path"]
