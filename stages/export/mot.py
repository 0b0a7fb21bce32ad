"""MOTChallenge deliverables ``tracks_mot.txt`` (the tracker's boxes, format of :mod:`stages.common.mot`) and ``seqinfo.ini``."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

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


def seqinfo_text(bundle: ExportBundle) -> str:
    """The MOTChallenge ``seqinfo.ini`` of the run: name, frame rate (median frame interval), length, image size.

    ``seqLength`` is the frames the poses cover (``max frame_id + 1``, so MOT frame numbers 1..seqLength);
    ``imDir``/``imExt`` name the MOTChallenge layout (``img1/000001.jpg``), which the images are exported to by
    ``orchard`` tools that need them; the box file is ``tracks_mot.txt`` beside this file.
    """
    fp = bundle.frame_poses
    has = fp is not None and fp.num_rows > 0
    ids = fp.column("frame_id").to_numpy() if has else np.zeros(0, np.int64)
    stamps = np.sort(fp.column("stamp_ns").to_numpy()) if has else np.zeros(0, np.int64)
    dt = np.diff(stamps)
    dt = dt[dt > 0]
    rate = 1e9 / float(np.median(dt)) if len(dt) else 0.0
    width = height = 0
    if bundle.camera is not None and bundle.camera.num_rows:
        width = int(bundle.camera.column("width_px")[0].as_py())
        height = int(bundle.camera.column("height_px")[0].as_py())
    lines = ["[Sequence]", f"name={bundle.run_name or 'orchard'}", "imDir=img1", f"frameRate={rate:.0f}",
             f"seqLength={int(ids.max()) + 1 if len(ids) else 0}", f"imWidth={width}", f"imHeight={height}",
             "imExt=.jpg"]
    return "\n".join(lines) + "\n"


class SeqinfoExporter:
    """``seqinfo.ini`` beside ``tracks_mot.txt`` (TrackEval and the MOTChallenge devkit read it)."""

    filename = "seqinfo.ini"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        Path(path).write_text(seqinfo_text(bundle))
        log.info("export: wrote %s", Path(path).name)
        return Path(path)
