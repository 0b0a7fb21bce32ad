"""Smooth random signals: sums of sinusoids with random frequencies and phases.

A :class:`SmoothSignal` can be evaluated (and differentiated) at any time or
arc length, so trajectories, vibration and slowly drifting sensor errors are
smooth, deterministic functions rather than sampled noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SmoothSignal:
    """``x(t) = sum_k a_k * sin(2 pi f_k t + phi_k)`` per output dimension; ``(N,) -> (N, D)``."""

    freqs: np.ndarray
    """``(K, D)`` frequencies [1/unit of t]"""
    phases: np.ndarray
    """``(K, D)`` phases [rad]"""
    amps: np.ndarray
    """``(K, D)`` amplitudes [unit of the output]"""

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, float).reshape(-1, 1, 1)
        return np.sum(self.amps * np.sin(2 * np.pi * self.freqs * t + self.phases), axis=1)


def smooth_signal(rng: np.random.Generator, sigma, period_range: tuple[float, float], terms: int = 10) -> SmoothSignal:
    """A zero-mean signal with standard deviation ``sigma`` (scalar or per dimension).

    Periods are log-uniform in ``period_range`` (in the unit of ``t``); equal
    amplitudes ``sigma * sqrt(2 / terms)`` give the requested variance.
    """
    sigma = np.atleast_1d(np.asarray(sigma, float))
    lo, hi = sorted(period_range)
    periods = np.exp(rng.uniform(np.log(lo), np.log(hi), (terms, sigma.size)))
    phases = rng.uniform(0, 2 * np.pi, (terms, sigma.size))
    amps = np.broadcast_to(sigma * np.sqrt(2.0 / terms), (terms, sigma.size)).copy()
    return SmoothSignal(1.0 / periods, phases, amps)
