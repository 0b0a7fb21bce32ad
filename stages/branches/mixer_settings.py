"""Settings of the branch mixer's training (no torch: the CLI's parser reads the defaults)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class TrainSettings:
    """``steps`` optimiser steps of ``batch`` windows, AdamW ``lr`` (cosine to 5 % of it), weights of the radius
    and offset terms, ``seed`` (windows and initial weights)."""

    steps: int = 800
    batch: int = 4
    lr: float = 3e-3
    weight_decay: float = 1e-4
    radius_weight: float = 0.5
    offset_weight: float = 1.0
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)
