"""What one frame of the ``points`` tracker passes from phase to phase (:meth:`PointTracker.step`).

Every array is over the ``n`` live tracks in the tracker's order (``k`` pattern points each) or the
frame's ``m`` detections; positions are full-resolution image pixels [px].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Prediction:
    """Phase 1: where the motion prior expects every live track in this frame."""

    guess: np.ndarray
    """``(n, k, 2)`` the pattern points stepped from the previous frame (the flow's seed)"""
    anchor: np.ndarray
    """``(n, 2)`` the stepped anchor: where the track's apple is expected"""
    spread_end: np.ndarray
    """``(n, 2)`` the stepped end of the anchor's depth-uncertainty segment (NaN: no pose information)"""
    informed: np.ndarray
    """``(n,)`` bool: the step carries information (a pose pair or a known velocity) and the anchor is finite"""
    depth: np.ndarray
    """``(n,)`` each track's depth in this frame under the pose step [m] (NaN where unused)"""


@dataclass(frozen=True)
class Followed:
    """Phase 2: the tracks after the flow, with the anchors corrected by the frame's pose-error consensus."""

    anchor: np.ndarray
    """``(n, 2)`` the anchor, corrected when enough followed tracks measured the consensus"""
    spread_end: np.ndarray
    """``(n, 2)`` the segment end, corrected alike"""
    centre: np.ndarray
    """``(n, 2)`` the flow's centre of a followed track, else the anchor (the step where it is uninformed)"""
    pts: np.ndarray
    """``(n, k, 2)`` the pattern points: the flow's good points of a followed track, else the pattern"""
    followed: np.ndarray
    """``(n,)`` bool: the flow followed the track this frame (visible and within the prior's gate)"""


@dataclass(frozen=True)
class FrameDetections:
    """The frame's detections: ``boxes (m, 4)`` x1 y1 x2 y2 [px], ``scores (m,)``, box ``centres (m, 2)``."""

    boxes: np.ndarray
    scores: np.ndarray
    centres: np.ndarray


@dataclass(frozen=True)
class Matches:
    """Phase 3: the one-to-one matching of live tracks to the frame's detections."""

    pairs: np.ndarray
    """``(p, 2)`` int: (track index, detection index)"""
    unmatched: np.ndarray
    """``(u,)`` int: indices of the detections no track took"""
    isolated: np.ndarray
    """``(m,)`` bool: the detection lies beyond the isolated-birth radius of every live track"""


@dataclass(frozen=True)
class Detected:
    """Which tracks a detection refreshed this frame, ``mask (n,)`` bool, and its ``score (n,)`` (NaN: none)."""

    mask: np.ndarray
    score: np.ndarray

    def take(self, keep: np.ndarray) -> Detected:
        """The rows ``keep`` (a mask or indices) of both arrays."""
        return Detected(self.mask[keep], self.score[keep])

    def extended(self, scores: np.ndarray) -> Detected:
        """Appended rows of new tracks, each detected with its ``scores``."""
        return Detected(np.concatenate([self.mask, np.ones(len(scores), bool)]),
                        np.concatenate([self.score, scores]))


@dataclass(frozen=True)
class Refreshed:
    """Phase 3 applied: the tracks after their matched detections refreshed them."""

    centre: np.ndarray
    """``(n, 2)`` the matched detection's centre, else the followed centre"""
    pts: np.ndarray
    """``(n, k, 2)`` the pattern around a refreshed centre, else the followed points"""
    visible: np.ndarray
    """``(n,)`` bool: followed or detected, and detected within ``max_undetected_frames``"""
    detected: Detected
