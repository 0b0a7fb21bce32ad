"""The interface every tracker implements: one frame in at a time, rows out at the end."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from stages.common.poses import Poses
from stages.track.rows import TrackRows


@dataclass(frozen=True)
class FrameInput:
    """What a tracker sees of one frame.

    ``boxes (n, 4)`` x1 y1 x2 y2 [px] and ``scores (n,)`` are the frame's detections;
    ``pose`` is the camera-to-ENU pose, a one-row :class:`Poses` (None when the frame has none); ``image`` is the
    decoded BGR ``uint8 (H, W, 3)`` frame for trackers that use images (None when it could not
    be decoded, or the tracker needs no images).
    """

    frame_id: int
    boxes: np.ndarray
    scores: np.ndarray
    pose: Poses | None
    image: np.ndarray | None = None


class Tracker(Protocol):
    """A multi-object tracker: :meth:`step` once per frame in time order, then :meth:`rows`.

    Track ids in the rows are local to this tracker instance (0, 1, 2, ...).
    """

    needs_images: ClassVar[bool]
    """whether :meth:`step` needs ``FrameInput.image`` (box-only trackers never pay for decoding)"""

    def step(self, frame: FrameInput) -> None: ...

    def rows(self) -> TrackRows: ...
