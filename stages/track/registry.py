"""The trackers by name: the explicit registry that ``track.tracker`` is looked up in."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from schemas.types import Intrinsics
from stages.common.registry import Registry
from stages.track.base import Tracker
from stages.track.bytetrack import ByteTracker
from stages.track.config import TrackConfig, pixel_scale
from stages.track.cotracker3 import CoTracker3Tracker
from stages.track.hungarian import HungarianTracker
from stages.track.points import PointTracker
from stages.track.sort import SortTracker


@dataclass(frozen=True)
class TrackerEntry:
    """A registered tracker: its class (for ``needs_images``) and how to build it from the stage config."""

    cls: type
    build: Callable[[TrackConfig, Intrinsics], Tracker]

    @property
    def needs_images(self) -> bool:
        return bool(self.cls.needs_images)


TRACKERS: Registry[TrackerEntry] = Registry("track.tracker", "tracker", {
    "points": TrackerEntry(PointTracker, lambda cfg, K: PointTracker(cfg.points, cfg.motion_prior, K,
                                                                     pixel_scale(cfg, K.width))),
    "hungarian": TrackerEntry(HungarianTracker, lambda cfg, K: HungarianTracker(cfg.hungarian)),
    "sort": TrackerEntry(SortTracker, lambda cfg, K: SortTracker(cfg.sort)),
    "bytetrack": TrackerEntry(ByteTracker, lambda cfg, K: ByteTracker(cfg.bytetrack)),
    "cotracker3": TrackerEntry(CoTracker3Tracker, lambda cfg, K: CoTracker3Tracker(
        cfg.cotracker3, cfg.points, K, pixel_scale(cfg, K.width))),
})
"""tracker name (``track.tracker``) -> entry; :meth:`~stages.common.registry.Registry.lookup` raises for others"""


def make_tracker(config: TrackConfig, K: Intrinsics) -> Tracker:
    """A new tracker of kind ``config.tracker``."""
    return TRACKERS.lookup(config.tracker).build(config, K)
