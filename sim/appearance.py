"""Surface appearance: per-object albedos and Fuji colour patterns, procedural ground/bark texture, sky.

Colours are linear RGB reflectances in [0, 1]. Fuji apples are red with
yellow-green patches: a per-apple smooth pattern on the sphere, biased so the
side facing out of the canopy (towards the light) is redder, mixes the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.orchard import Orchard
from sim.rng import stream

FUJI_RED = np.array([0.50, 0.045, 0.04], np.float32)
FUJI_YELLOW = np.array([0.52, 0.46, 0.11], np.float32)
LEAF_TOP = np.array([0.075, 0.19, 0.045], np.float32)
LEAF_UNDER = np.array([0.15, 0.25, 0.09], np.float32)
BARK = np.array([0.20, 0.15, 0.11], np.float32)
SOIL = np.array([0.22, 0.17, 0.12], np.float32)
GRASS = np.array([0.12, 0.20, 0.06], np.float32)
SKY_ZENITH = np.array([0.30, 0.50, 0.95], np.float32)
SKY_HORIZON = np.array([0.80, 0.86, 0.95], np.float32)


@dataclass(frozen=True)
class Appearance:
    """Per-object appearance arrays, indexed like the orchard's objects."""

    leaf_albedo: np.ndarray
    """``(L, 3)`` top-side reflectance"""
    leaf_under: np.ndarray
    """``(L, 3)`` underside reflectance"""
    bark: np.ndarray
    """``(B, 3)`` bark reflectance per branch"""
    apple_dirs: np.ndarray
    """``(A, K, 3)`` unit directions of the colour pattern's waves"""
    apple_freq: np.ndarray
    """``(A, K)`` wave frequencies [rad per unit of the normal]"""
    apple_phase: np.ndarray
    """``(A, K)``"""
    apple_sun: np.ndarray
    """``(A, 3)`` unit direction of the apple's blushed (exposed) side"""
    apple_red: np.ndarray
    """``(A,)`` redness bias: higher is redder overall"""
    apple_tint: np.ndarray
    """``(A, 3)`` per-apple colour multiplier"""
    seed: int


def make_appearance(orchard: Orchard, seed: int, pattern_waves: int = 4) -> Appearance:
    """Draw every object's colours for ``seed``."""
    rng = stream(seed, "appearance")
    nl = len(orchard.leaves.tree)
    bright = rng.uniform(0.6, 1.35, (nl, 1)).astype(np.float32)
    hue = np.stack([rng.uniform(0.7, 1.6, nl), np.ones(nl), rng.uniform(0.8, 1.2, nl)], 1).astype(np.float32)
    leaf = LEAF_TOP * bright * hue
    under = LEAF_UNDER * bright * hue
    nb = len(orchard.branches.tree)
    bark = (BARK * rng.uniform(0.7, 1.3, (nb, 1)) * np.stack([np.ones(nb), rng.uniform(0.9, 1.1, nb),
                                                                 rng.uniform(0.85, 1.15, nb)], 1)).astype(np.float32)
    na = orchard.apples.n
    dirs = rng.normal(0, 1, (na, pattern_waves, 3))
    dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
    freq = rng.uniform(2.0, 7.0, (na, pattern_waves))
    phase = rng.uniform(0, 2 * np.pi, (na, pattern_waves))
    # the blushed side looks out of the canopy (away from the row plane) and up
    across = np.append(orchard.frame.across, 0.0)
    out = np.sign(orchard.apples.depth_m)[:, None] * across[None] + np.array([0.0, 0.0, 0.7])
    sun = out + rng.normal(0, 0.6, (na, 3))
    sun /= np.maximum(np.linalg.norm(sun, axis=1, keepdims=True), 1e-9)
    red = rng.normal(0.9, 0.5, na)
    tint = rng.uniform(0.85, 1.15, (na, 3)) * rng.uniform(0.8, 1.15, (na, 1))
    return Appearance(leaf_albedo=leaf, leaf_under=under, bark=bark, apple_dirs=dirs.astype(np.float32),
                      apple_freq=freq.astype(np.float32), apple_phase=phase.astype(np.float32),
                      apple_sun=sun.astype(np.float32), apple_red=red.astype(np.float32),
                      apple_tint=tint.astype(np.float32), seed=seed)


def apple_colour(app: Appearance, idx: np.ndarray, n_local: np.ndarray) -> np.ndarray:
    """Reflectance ``(N, 3)`` of apples ``idx`` at unit surface normals ``n_local (N, 3)``."""
    waves = np.einsum("nkc,nc->nk", app.apple_dirs[idx], n_local)
    pattern = np.sin(app.apple_freq[idx] * waves + app.apple_phase[idx]).sum(1) * 0.45
    exposure = np.einsum("nc,nc->n", app.apple_sun[idx], n_local)
    m = 1.0 / (1.0 + np.exp(-3.0 * (pattern + 1.4 * exposure + app.apple_red[idx])))
    col = FUJI_YELLOW[None] + m[:, None] * (FUJI_RED - FUJI_YELLOW)[None]
    return col * app.apple_tint[idx]


_LATTICE_BITS = 8
_LATTICE = np.random.default_rng(np.random.SeedSequence(20250314)).random((1 << _LATTICE_BITS,) * 2).astype(np.float32)
"""random values on a periodic 256 x 256 lattice: the noise repeats every 256 lattice cells"""


def value_noise(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    """Smooth lattice value noise in [0, 1] at ``(x, y)`` (lattice spacing 1), shifted on the lattice by ``seed``."""
    xi = np.floor(x)
    yi = np.floor(y)
    fx = (x - xi).astype(np.float32)
    fy = (y - yi).astype(np.float32)
    m = (1 << _LATTICE_BITS) - 1
    xi = (xi.astype(np.int64) + seed * 97) & m
    yi = (yi.astype(np.int64) + seed * 57) & m
    x1 = (xi + 1) & m
    y1 = (yi + 1) & m
    L = _LATTICE
    sx = fx * fx * (3 - 2 * fx)
    sy = fy * fy * (3 - 2 * fy)
    a = L[yi, xi] + sx * (L[yi, x1] - L[yi, xi])
    b = L[y1, xi] + sx * (L[y1, x1] - L[y1, xi])
    return a + sy * (b - a)


def sky_radiance(d: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """Sky radiance ``(N, 3)`` for unit view directions ``d (N, 3)``: gradient, sun glow and disc."""
    el = np.clip(d[:, 2], 0.0, 1.0)[:, None]
    base = SKY_HORIZON + (SKY_ZENITH - SKY_HORIZON) * np.sqrt(el)
    c = np.clip(d @ sun.astype(np.float32), 0.0, 1.0)
    glow = 0.8 * c ** 8
    disc = c > 0.995
    glow[disc] += 12.0 * c[disc] ** 2000
    return (base * 1.2 + np.array([1.0, 0.95, 0.85], np.float32) * glow[:, None]).astype(np.float32)
