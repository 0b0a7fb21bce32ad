"""The usable-share floors of ingest: a recording with too little that can be used fails, in one line.

Each check raises :class:`InputDataError` naming the topic (or file), the counts, the floor's config field
and the first problem, e.g. ``/cam/image: 0 of 228 frames usable, below ingest.min_usable_frame_share 0.5;
first: frame 0 at stamp 1741975200000000000 ns, 'Premature end of JPEG file (no end-of-image marker)'``.
"""

from __future__ import annotations

from schemas.errors import InputDataError
from stages.ingest.config import IngestConfig


def check_frames(stats, usable: int, config: IngestConfig) -> None:
    """Enough of the image messages (``stats``: the image role's TopicStats) are usable frames."""
    read = stats.count
    if read and usable >= config.min_usable_frame_share * read and usable:
        return
    if stats.first_flagged:
        f = min(stats.first_flagged, key=lambda f: f["index"])
        first = f"; first: frame {f['index']} at stamp {f['stamp_ns']} ns, {f['detail']!r}"
    elif stats.dropped:
        first = "; dropped: " + ", ".join(f"{n} {reason}" for reason, n in sorted(stats.dropped.items()))
    else:
        first = ""
    raise InputDataError(f"{stats.topic}: {usable} of {read} frames usable, below ingest.min_usable_frame_share "
                         f"{config.min_usable_frame_share}{first}")


def check_poses(stats, config: IngestConfig) -> None:
    """Enough of the pose messages (``stats``: the poses role's TopicStats, after the table was built) are kept."""
    read, kept = stats.count, len(stats.stamps)
    if kept and kept >= config.min_usable_pose_share * read:
        return
    why = ", ".join(f"{n} {reason}" for reason, n in sorted(stats.dropped.items())) or "none dropped"
    raise InputDataError(f"{stats.topic}: {kept} of {read} pose rows usable (finite, a non-zero quaternion, a "
                         f"distinct stamp), below ingest.min_usable_pose_share {config.min_usable_pose_share} "
                         f"({why})")


def check_pairing(topic: str, pairing: dict, frame_span: tuple[int, int], pose_span: tuple[int, int],
                  config: IngestConfig) -> None:
    """Enough frames have a pose within the association tolerance (``pairing``: the frame_index counts)."""
    total, with_pose = pairing["with_pose"] + pairing["without_pose"], pairing["with_pose"]
    if not total or with_pose >= config.min_frames_with_pose_share * total and with_pose:
        return
    raise InputDataError(f"{topic}: {with_pose} of {total} frames have a pose within ingest.pose_tolerance_ns "
                         f"{config.pose_tolerance_ns} ns, below ingest.min_frames_with_pose_share "
                         f"{config.min_frames_with_pose_share}; frame stamps {frame_span[0]}..{frame_span[1]} ns, "
                         f"pose stamps {pose_span[0]}..{pose_span[1]} ns")
