"""The interface every tracker implements: one frame in at a time, rows out at the end."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from stages.common.poses import Poses
from stages.track.rows import TrackRows


@dataclass(frozen=True)
class ImageRequest:
    """How a tracker that uses images wants the frames decoded (:func:`stages.common.images.decode_frame`)."""

    reduction: int = 1
    """a JPEG frame is decoded this many times smaller (one of ``JPEG_REDUCTIONS``; 1: in full)"""
    grey: bool = False
    """grey ``(H, W)`` instead of BGR ``(H, W, 3)``"""


@dataclass(frozen=True)
class FrameInput:
    """What a tracker sees of one frame.

    ``boxes (n, 4)`` x1 y1 x2 y2 [px] and ``scores (n,)`` are the frame's detections;
    ``pose`` is the camera-to-ENU pose, a one-row :class:`Poses` (None when the frame has none); ``image`` is the
    decoded ``uint8`` frame for trackers that use images, as their :class:`ImageRequest` asks (None when it
    could not be decoded, or the tracker needs no images); ``frame_size`` is the frame's ``(width, height)``
    [px] (None: the image's own size).
    """

    frame_id: int
    boxes: np.ndarray
    scores: np.ndarray
    pose: Poses | None
    image: np.ndarray | None = None
    frame_size: tuple[int, int] | None = None


class Tracker(Protocol):
    """A multi-object tracker: :meth:`step` once per frame in time order, then :meth:`rows`.

    Track ids in the rows are local to this tracker instance (0, 1, 2, ...).
    """

    needs_images: ClassVar[bool]
    """whether :meth:`step` needs ``FrameInput.image`` (box-only trackers never pay for decoding)"""
    image_request: ImageRequest
    """how a tracker that needs images wants them decoded"""

    def step(self, frame: FrameInput) -> None: ...

    def rows(self) -> TrackRows: ...
