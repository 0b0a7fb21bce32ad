"""Training samples, the photo- and seed-disjoint validation split, and seeded batches.

A :class:`Sample` is one decoded image with its true boxes, the scale at which the detector will see it at
inference (the ``onnx`` backend's letterbox gain: 0.5 for a 640 px AppleBBCH81 tile at input 320, 1 for a
twin frame at input 512), its source (``real`` or ``twin``) and its group (the photo a tile was cut from, or
the twin orchard's seed): the validation split takes whole groups, so no photo or orchard is in both.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from stages.detect.train.augment import (
    AugmentSettings,
    jitter_colour,
    mosaic,
    warp_crop,
)
from stages.detect.train.targets import crop_targets


@dataclass(frozen=True)
class Sample:
    """One training image (BGR uint8, at its inference scale already when ``scale`` is 1) and its boxes [px]."""

    image: np.ndarray
    boxes: np.ndarray
    source: str
    """'real' (AppleBBCH81 tile) or 'twin' (a twin orchard's frame)"""
    group: str
    """photo (real) or orchard seed (twin): the unit of the validation split"""
    scale: float = 1.0
    """inference letterbox gain still to apply to ``image`` [-]"""


def photo_of(name: str) -> str:
    """The photo an AppleBBCH81 tile was cut from: ``DSC_1047_17kv1r21k_10.jpg`` -> ``DSC_1047_17kv1r21k``."""
    return re.sub(r"_\d+$", "", name.rsplit(".", 1)[0])


def split_groups(samples: list[Sample], share: float, rng: np.random.Generator) -> tuple[list[Sample], list[Sample]]:
    """``(train, validation)``: about ``share`` of each source's groups, drawn at random, go to validation."""
    val_groups: set[tuple[str, str]] = set()
    for source in sorted({s.source for s in samples}):
        groups = sorted({s.group for s in samples if s.source == source})
        n = max(1, round(share * len(groups))) if len(groups) > 1 else 0
        val_groups |= {(source, g) for g in rng.permutation(groups)[:n]}
    train = [s for s in samples if (s.source, s.group) not in val_groups]
    val = [s for s in samples if (s.source, s.group) in val_groups]
    return train, val


def training_crop(samples: list[Sample], size: int, rng: np.random.Generator,
                  settings: AugmentSettings) -> tuple[np.ndarray, np.ndarray]:
    """One augmented ``size x size`` crop (maybe a mosaic of four) of random samples and its boxes."""
    if rng.random() < settings.mosaic:
        parts = [_warp(samples[rng.integers(len(samples))], size // 2, rng, settings) for _ in range(4)]
        crop, boxes = mosaic(parts, size)
    else:
        crop, boxes = _warp(samples[rng.integers(len(samples))], size, rng, settings)
    return jitter_colour(crop, rng, settings), boxes


def _warp(s: Sample, size: int, rng: np.random.Generator, settings: AugmentSettings):
    return warp_crop(s.image, s.boxes, size, s.scale, rng, settings)


def make_batch(pools: list[list[Sample]], per_pool: int, size: int, rng: np.random.Generator,
               settings: AugmentSettings) -> dict[str, np.ndarray]:
    """A batch of ``per_pool`` crops from each pool (balanced sampling of the sources): network input
    ``(B, 3, S, S)`` RGB in ``[0, 1]`` and the targets of :func:`crop_targets`."""
    images, heats, boxes, weights = [], [], [], []
    for pool in pools:
        for _ in range(per_pool):
            crop, b = training_crop(pool, size, rng, settings)
            h, t, w = crop_targets(b, size)
            images.append(crop[..., ::-1].transpose(2, 0, 1))
            heats.append(h)
            boxes.append(t)
            weights.append(w)
    return {"image": np.ascontiguousarray(np.stack(images), dtype=np.float32) / np.float32(255.0),
            "heat": np.stack(heats)[:, None], "box": np.stack(boxes), "weight": np.stack(weights)}
