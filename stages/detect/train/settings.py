"""The settings of a training run (torch-free, so the command line can show their defaults cheaply)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from stages.detect.train.augment import AugmentSettings


@dataclass(frozen=True)
class Arch:
    """Channel widths of the network."""

    stem: int = 16
    """channels at stride 2"""
    s4: int = 24
    """channels at stride 4"""
    s8: int = 48
    """channels at stride 8"""
    s16: int = 96
    """channels at stride 16"""
    neck: int = 24
    """channels of the top-down merge and the head"""
    s8_blocks: int = 1
    """residual blocks at stride 8 [count]"""
    s16_blocks: int = 1
    """residual blocks at stride 16 [count]"""

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrainSettings:
    """Everything that fixes a training run besides the data."""

    steps: int = 3000
    """optimiser steps [count]"""
    per_source: int = 4
    """crops per batch from each source (real, twin): balanced sampling [count]"""
    crop: int = 192
    """side of a training crop [px]"""
    lr: float = 2e-3
    """AdamW's peak learning rate, reached after ``warmup`` steps, cosine-annealed to 5 % of it"""
    warmup: int = 150
    """linear learning-rate warm-up [steps]"""
    weight_decay: float = 1e-4
    box_weight: float = 2.0
    """weight of the GIoU loss against the heatmap focal loss [-]"""
    ema: float = 0.998
    """decay of the exponential moving average of the weights, which is what is validated and exported [-]"""
    seed: int = 0
    """seed of the initial weights and of every batch"""
    arch: Arch = field(default_factory=Arch)
    augment: AugmentSettings = field(default_factory=AugmentSettings)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["arch"], d["augment"] = self.arch.to_dict(), self.augment.to_dict()
        return d
