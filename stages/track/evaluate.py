"""Tracker evaluation with TrackEval (HOTA, CLEAR MOT, identity) against MOTChallenge ground truth.

The paper's Table 1 protocol: TrackEval's ``MotChallenge2DBox`` dataset, IoU
threshold 0.5, no MOT17 preprocessing (``DO_PREPROC`` off: orchard truth has no
pedestrian/distractor classes; ground-truth rows whose 7th field is 0 are
ignored). Files are laid out in our own folder tree under ``workdir``:
``gt/ORCHARD-<split>/<seq>/{gt/gt.txt, seqinfo.ini}``, ``gt/seqmaps/ORCHARD-<split>.txt``
and ``trackers/ORCHARD-<split>/<tracker>/data/<seq>.txt``. TrackEval's console output
goes to this module's logger at debug level.
"""

from __future__ import annotations

import contextlib
import io
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.errors import ConfigError, StageError

log = logging.getLogger(__name__)
BENCHMARK = "ORCHARD"


@dataclass(frozen=True)
class TrackScores:
    """Table-1 figures of one tracker: HOTA, DetA, AssA, MOTA, IDF1 in percent, ID counts; plus HOTA's
    detection / association recall and precision [%] for diagnosis."""

    hota: float
    deta: float
    assa: float
    mota: float
    idf1: float
    ids: int
    gt_ids: int
    id_switches: int
    det_re: float = float("nan")
    det_pr: float = float("nan")
    ass_re: float = float("nan")
    ass_pr: float = float("nan")

    def as_dict(self) -> dict:
        return {"HOTA": self.hota, "DetA": self.deta, "AssA": self.assa, "MOTA": self.mota, "IDF1": self.idf1,
                "#IDs": self.ids, "#GT IDs": self.gt_ids, "IDSW": self.id_switches, "DetRe": self.det_re,
                "DetPr": self.det_pr, "AssRe": self.ass_re, "AssPr": self.ass_pr}


def evaluate_mot(gt_file: Path, seq_length: int, trackers: dict[str, Path], workdir: Path,
                 seq: str = "run", split: str = "eval", image_size: tuple[int, int] | None = None
                 ) -> dict[str, TrackScores]:
    """Score MOT tracker files against one ground-truth sequence.

    ``gt_file``: MOT ground truth (``frame, id, left, top, w, h, consider, class, visibility``);
    ``seq_length``: number of frames of the sequence; ``trackers``: name -> MOT result file.
    ``workdir`` receives the TrackEval folder tree (replaced if present). Returns name -> scores.
    """
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import trackeval
    except ImportError as exc:
        raise ConfigError(f"tracker evaluation needs the trackeval package ({exc}); pip install trackeval") from None
    if not trackers:
        return {}
    workdir = Path(workdir)
    _write_tree(workdir, gt_file, seq_length, trackers, seq, f"{BENCHMARK}-{split}", image_size)
    res, msg = _run_trackeval(trackeval, workdir, list(trackers), split)
    scores = {}
    for name in trackers:
        r = res["MotChallenge2DBox"].get(name)
        if r is None:
            raise StageError(f"TrackEval could not evaluate tracker {name!r}: {msg['MotChallenge2DBox'][name]}")
        scores[name] = _scores(r["COMBINED_SEQ"]["pedestrian"])
    return scores


def _write_tree(workdir: Path, gt_file: Path, seq_length: int, trackers: dict[str, Path], seq: str,
                set_name: str, image_size: tuple[int, int] | None) -> None:
    """TrackEval's folder tree under ``workdir`` (replaced if present): the ground truth, its seqinfo.ini
    and seqmap, and every tracker's result file."""
    if workdir.exists():
        shutil.rmtree(workdir)
    gt_seq = workdir / "gt" / set_name / seq
    (gt_seq / "gt").mkdir(parents=True)
    shutil.copyfile(gt_file, gt_seq / "gt" / "gt.txt")
    w, h = image_size or (0, 0)
    (gt_seq / "seqinfo.ini").write_text(f"[Sequence]\nname={seq}\nseqLength={int(seq_length)}\n"
                                        f"imWidth={w}\nimHeight={h}\n")
    (workdir / "gt" / "seqmaps").mkdir(parents=True)
    (workdir / "gt" / "seqmaps" / f"{set_name}.txt").write_text(f"name\n{seq}\n")
    for name, path in trackers.items():
        d = workdir / "trackers" / set_name / name / "data"
        d.mkdir(parents=True)
        shutil.copyfile(path, d / f"{seq}.txt")


def _run_trackeval(trackeval, workdir: Path, trackers: list[str], split: str) -> tuple[dict, dict]:
    """TrackEval's HOTA, CLEAR and Identity over the tree in ``workdir``: its results and messages."""
    eval_cfg = {"USE_PARALLEL": False, "PRINT_RESULTS": False, "PRINT_CONFIG": False, "TIME_PROGRESS": False,
                "OUTPUT_SUMMARY": False, "OUTPUT_DETAILED": False, "PLOT_CURVES": False, "BREAK_ON_ERROR": True,
                "LOG_ON_ERROR": None}
    ds_cfg = {"GT_FOLDER": str(workdir / "gt"), "TRACKERS_FOLDER": str(workdir / "trackers"),
              "OUTPUT_FOLDER": str(workdir / "out"), "TRACKERS_TO_EVAL": trackers, "BENCHMARK": BENCHMARK,
              "SPLIT_TO_EVAL": split, "DO_PREPROC": False, "PRINT_CONFIG": False, "CLASSES_TO_EVAL": ["pedestrian"]}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        evaluator = trackeval.Evaluator(eval_cfg)
        dataset = trackeval.datasets.MotChallenge2DBox(ds_cfg)
        metrics = [trackeval.metrics.HOTA({"PRINT_CONFIG": False}),
                   trackeval.metrics.CLEAR({"THRESHOLD": 0.5, "PRINT_CONFIG": False}),
                   trackeval.metrics.Identity({"THRESHOLD": 0.5, "PRINT_CONFIG": False})]
        res, msg = evaluator.evaluate([dataset], metrics)
    log.debug("trackeval output:\n%s", out.getvalue())
    return res, msg


def _scores(c: dict) -> TrackScores:
    """The Table-1 figures of TrackEval's combined-sequence results ``c`` of one tracker and class."""
    return TrackScores(
        hota=100 * float(np.mean(c["HOTA"]["HOTA"])), deta=100 * float(np.mean(c["HOTA"]["DetA"])),
        assa=100 * float(np.mean(c["HOTA"]["AssA"])), mota=100 * float(c["CLEAR"]["MOTA"]),
        idf1=100 * float(c["Identity"]["IDF1"]), ids=int(c["Count"]["IDs"]), gt_ids=int(c["Count"]["GT_IDs"]),
        id_switches=int(c["CLEAR"]["IDSW"]),
        **{k: 100 * float(np.mean(c["HOTA"][f])) for k, f in (("det_re", "DetRe"), ("det_pr", "DetPr"),
                                                               ("ass_re", "AssRe"), ("ass_pr", "AssPr"))})
