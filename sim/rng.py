"""Deterministic random streams: one independent generator per (seed, purpose, index).

Every random draw of the simulator comes from a named stream, so adding a
draw in one place never shifts the numbers drawn anywhere else, and a frame's
noise does not depend on the order in which frames are processed.
"""

from __future__ import annotations

import zlib

import numpy as np

from schemas.errors import ConfigError


def stream(seed: int, name: str, *keys: int) -> np.random.Generator:
    """A generator for purpose ``name`` (and optional integer ``keys``, e.g. a frame index) under ``seed``."""
    if seed < 0 or any(k < 0 for k in keys):
        raise ConfigError(f"random stream {name!r}: seed {seed} and keys {keys} must be non-negative integers")
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode()), *map(int, keys)]))
