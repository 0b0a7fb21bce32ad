"""The images a detector is evaluated on: a labelled folder, MOT truth with a FRAMES artifact, or a twin folder.

A twin folder is one written by ``orchard sim``: ``truth/scene.json`` names its bag, ``truth/mot`` holds
the MOT ground truth of the bag's frames. The bag is read by ingest, and stage packages do not import
each other, so :func:`load_evaluation_set` takes the reader as an argument: a ``read_camera(bag)`` that
yields ingest's ``(output name, table)`` chunks, of which the ``frames`` (FRAMES) and ``camera`` (CAMERA)
are used. The pipeline passes :func:`stages.ingest.ingest_camera`; a test can pass tables it built.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import pyarrow as pa

from schemas.ground_truth import read_scene
from stages.detect.datasets import Format, LabelledImage, load_dataset

CameraReader = Callable[[Path], Iterable[tuple[str, object]]]
"""``read_camera(bag)``: a recording's ingest outputs ``(name, chunk)``; ``frames`` chunks and ``camera`` are read"""


@dataclass(frozen=True)
class EvaluationSet:
    """Labelled images to evaluate on, and the camera they were taken with.

    ``items`` are sorted by name (every ``stride``-th, at most ``limit``); ``camera`` is the CAMERA table of
    a twin's bag (its ``fx`` sets the colour detector's expected apple size), None for other datasets.
    """

    items: list[LabelledImage]
    camera: pa.Table | None


def is_twin(path: Path) -> bool:
    """Whether ``path`` is a twin folder written by ``orchard sim`` (it has ``truth/scene.json``)."""
    return (Path(path) / "truth" / "scene.json").is_file()


def load_evaluation_set(path: Path, fmt: Format = "auto", *, class_id: int = 0, frames: Path | None = None,
                        stride: int = 1, limit: int | None = None, read_camera: CameraReader,
                        workdir: Path) -> EvaluationSet:
    """The labelled images of ``path``: a dataset folder or file of :func:`~stages.detect.datasets.load_dataset`
    (``fmt``, ``class_id`` and ``frames`` as there), or a twin folder.

    A twin's bag is read with ``read_camera``; its frames are written to ``workdir/frames.parquet``
    (which the items refer to, so ``workdir`` must outlive them) and evaluated against ``truth/mot``.
    ``stride`` keeps every ``stride``-th image in name order, ``limit`` (None or 0: all) the first of those.
    """
    path, camera = Path(path), None
    if is_twin(path):
        frames, camera = _read_twin(path, read_camera, Path(workdir) / "frames.parquet")
        path = path / "truth" / "mot"
    items = load_dataset(path, fmt, class_id=class_id, frames=frames)[:: max(stride, 1)]
    return EvaluationSet(items[:limit] if limit else items, camera)


def _read_twin(folder: Path, read_camera: CameraReader, frames: Path) -> tuple[Path, pa.Table | None]:
    """The twin's frames written to the FRAMES artifact ``frames`` (one row group per chunk read), and its
    CAMERA table (None when the bag has no camera info)."""
    import pyarrow.parquet as pq

    from schemas.sensors import FRAMES

    bag = folder / read_scene(folder / "truth")["bag"]
    camera = []
    with pq.ParquetWriter(str(frames), FRAMES.arrow()) as writer:
        for name, chunk in read_camera(bag):
            if name == "frames":
                writer.write_table(chunk)
            elif name == "camera":
                camera.append(chunk)
    return frames, (pa.concat_tables(camera) if camera else None)
