"""MOTChallenge deliverable ``tracks_mot.txt``: the tracker's boxes, in the format of :mod:`stages.common.mot`."""

from __future__ import annotations

import logging
from pathlib import Path

from stages.common.mot import write_mot
from stages.export.base import ExportBundle

log = logging.getLogger(__name__)


class MotExporter:
    """``tracks_mot.txt`` (``frame = frame_id + 1, id = track_id, box, conf, -1, -1, -1``)."""

    filename = "tracks_mot.txt"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        n = write_mot(bundle.tracks, path, visible_only=bundle.config.mot_visible_only)
        log.info("export: wrote %s (%d lines)", Path(path).name, n)
        return Path(path)
