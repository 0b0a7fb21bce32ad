"""Stage ingest: a recording (ROS bag or folder) -> sensor tables and an ingest report."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

from schemas.errors import ConfigError
from stages.ingest.config import (
    BagSource,
    FolderSource,
    IngestConfig,
    SyntheticSource,
    TopicMap,
)


def ingest(sources: Path | Sequence[Path], *, config: IngestConfig) -> Iterator[tuple[str, object]]:
    """Read the recording and stream its outputs.

    ``sources`` are the resolved input paths (one path or several): bag files or
    ROS 2 bag folders, or the folder root for a folder source. Yields ``(output_name, chunk)``: chunks of
    ``frames`` and ``lidar`` as they are read, then ``camera``, ``gnss``,
    ``poses_fused``, ``raw_vio``, ``imu``, ``frame_index`` (pose association
    within ``pose_tolerance_ns``) and the ``ingest_report`` dict.

    Frames ingest can tell are broken (unreadable header, unsupported encoding, a damaged JPEG, another size
    than CameraInfo's) stay in ``frames`` and are flagged in the report; the small tables are sorted by stamp
    whatever order their rows came in, identical repeats dropped and counted, a pose stamp repeated with other
    values an error. Too little usable (``min_usable_frame_share``, ``min_usable_pose_share``,
    ``min_frames_with_pose_share``) raises :class:`InputDataError` naming the topic or file and the first problem.
    """
    from stages.ingest.bag import read_bags
    from stages.ingest.folder import read_folder

    sources = [Path(sources)] if isinstance(sources, (str, Path)) else [Path(p) for p in sources]
    src = config.source
    if isinstance(src, (BagSource, SyntheticSource)):
        yield from read_bags(list(sources), src.topics, config)
    elif isinstance(src, FolderSource):
        if len(sources) != 1:
            raise ConfigError(f"folder source resolves to {len(sources)} paths, expected one folder")
        yield from read_folder(Path(sources[0]), src, config)
    else:  # pragma: no cover - pydantic restricts the kinds
        raise ConfigError(f"unknown ingest source kind {src!r}")


def ingest_camera(bag: Path) -> Iterator[tuple[str, object]]:
    """Ingest of a synthetic twin's ``bag`` that reads only its camera: the image and camera_info topics of
    :class:`SyntheticSource`. Yields what :func:`ingest` yields: the ``frames`` chunks (FRAMES, in frame
    order), then ``camera`` (CAMERA), the other outputs (empty) and the ``ingest_report``."""
    topics = SyntheticSource().topics
    config = IngestConfig(source=SyntheticSource(topics=TopicMap(image=topics.image,
                                                                 camera_info=topics.camera_info)))
    return ingest([Path(bag)], config=config)


__all__ = ["IngestConfig", "ingest", "ingest_camera"]
