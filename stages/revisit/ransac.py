"""The RANSAC iteration count of paper 002's Eq. 22."""

from __future__ import annotations

import math

from schemas.errors import ConfigError


def ransac_iterations(confidence: float, outlier_ratio: float, sample_size: int) -> int:
    """Eq. 22: ``M = log(1 - q) / log(1 - (1 - e)^s)`` rounded up: hypotheses needed so that, with probability
    ``q``, at least one sample of ``s`` matches holds no outlier when a share ``e`` of the matches are outliers."""
    if not 0 < confidence < 1 or not 0 <= outlier_ratio < 1 or sample_size < 1:
        raise ConfigError(f"revisit: Eq. 22 needs 0 < confidence < 1, 0 <= outlier_ratio < 1 and sample_size >= 1, "
                          f"got confidence {confidence}, outlier_ratio {outlier_ratio}, sample_size {sample_size}")
    p_clean = (1.0 - outlier_ratio) ** sample_size
    if p_clean >= 1.0:
        return 1
    return max(1, math.ceil(math.log(1.0 - confidence) / math.log(1.0 - p_clean)))
