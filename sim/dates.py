"""A later date of the same block: fruit grown and partly dropped, leaves lost (``RecordingParams``).

Every change is drawn from the orchard seed, not the recording's, and per object from one uniform number
each, so dates nest: an apple dropped by day 10 is dropped on day 20 too, the leaves left on day 20 are a
subset of those of day 10, and a surviving apple keeps its id. Day 0 returns the objects untouched.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from sim.params import RecordingParams
from sim.rng import stream

if TYPE_CHECKING:
    from sim.orchard import Apples, Leaves


def kept_share(rate_per_day: float, days: float) -> float:
    """Share of objects left after ``days`` when each is lost with probability ``rate_per_day`` per day."""
    return float((1.0 - rate_per_day) ** days)


def on_date(leaves: Leaves, apples: Apples, rec: RecordingParams, orchard_seed: int) -> tuple[Leaves, Apples]:
    """The leaves and apples of the block ``rec.days_after`` days after its first date."""
    if rec.days_after <= 0:
        return leaves, apples
    return _thin_leaves(leaves, rec, orchard_seed), _age_apples(apples, rec, orchard_seed)


def _thin_leaves(leaves: Leaves, rec: RecordingParams, seed: int) -> Leaves:
    u = stream(seed, "date.leaf_loss").random(len(leaves.tree))
    keep = u < kept_share(rec.leaf_loss_per_day, rec.days_after)
    return type(leaves)(**{k: getattr(leaves, k)[keep] for k in leaves.__dataclass_fields__})


def _age_apples(apples: Apples, rec: RecordingParams, seed: int) -> Apples:
    """Grow every apple by the daily diameter rate (density kept), then drop a share of them."""
    u = stream(seed, "date.drop").random(apples.n)
    keep = u < kept_share(rec.drop_per_day, rec.days_after)
    radius = apples.radius + 0.5e-3 * rec.growth_mm_per_day * rec.days_after
    grown = replace(apples, radius=radius, mass=apples.density * 4.0 / 3.0 * np.pi * radius ** 3,
                    apple_id=apples.ids)
    return type(apples)(**{k: (v[keep] if isinstance(v, np.ndarray) else v)
                           for k, v in ((f, getattr(grown, f)) for f in grown.__dataclass_fields__)})
