"""The MOTChallenge truth loads in TrackEval: itself as a tracker scores perfectly, a shifted copy does not."""

from __future__ import annotations

import configparser
import contextlib
import io
import shutil

import numpy as np
import pytest

from schemas.ground_truth import truth_path
from sim import generate, preset, with_overrides


def _trackeval(tmp, gt_file, seqinfo, trackers: dict) -> dict:
    trackeval = pytest.importorskip("trackeval")
    seq = "twin"
    gt_seq = tmp / "gt" / "MOT17-train" / seq
    (gt_seq / "gt").mkdir(parents=True)
    shutil.copyfile(gt_file, gt_seq / "gt" / "gt.txt")
    shutil.copyfile(seqinfo, gt_seq / "seqinfo.ini")
    (tmp / "gt" / "seqmaps").mkdir()
    (tmp / "gt" / "seqmaps" / "MOT17-train.txt").write_text(f"name\n{seq}\n")
    for name, rows in trackers.items():
        d = tmp / "trackers" / "MOT17-train" / name / "data"
        d.mkdir(parents=True)
        np.savetxt(d / f"{seq}.txt", rows, delimiter=",", fmt=["%d", "%d", "%.2f", "%.2f", "%.2f", "%.2f", "%d",
                                                                 "%d", "%.4f"])
    eval_cfg = {"USE_PARALLEL": False, "PRINT_RESULTS": False, "PRINT_CONFIG": False, "TIME_PROGRESS": False,
                "OUTPUT_SUMMARY": False, "OUTPUT_DETAILED": False, "PLOT_CURVES": False, "BREAK_ON_ERROR": True}
    ds_cfg = {"GT_FOLDER": str(tmp / "gt"), "TRACKERS_FOLDER": str(tmp / "trackers"), "OUTPUT_FOLDER": str(tmp / "o"),
              "TRACKERS_TO_EVAL": list(trackers), "BENCHMARK": "MOT17", "SPLIT_TO_EVAL": "train",
              "DO_PREPROC": False, "PRINT_CONFIG": False, "CLASSES_TO_EVAL": ["pedestrian"]}
    with contextlib.redirect_stdout(io.StringIO()):
        res, _ = trackeval.Evaluator(eval_cfg).evaluate(
            [trackeval.datasets.MotChallenge2DBox(ds_cfg)],
            [trackeval.metrics.HOTA({"PRINT_CONFIG": False}), trackeval.metrics.CLEAR({"PRINT_CONFIG": False})])
    return {k: v["COMBINED_SEQ"]["pedestrian"] for k, v in res["MotChallenge2DBox"].items()}


def test_truth_is_valid_trackeval_input(tmp_path):
    res = generate(with_overrides(preset("tiny"), max_duration_s=4.0), tmp_path / "sim", seed=0, workers=1)
    gt_file, ini = truth_path(res.truth, "mot_gt"), truth_path(res.truth, "mot_seqinfo")
    gt = np.loadtxt(gt_file, delimiter=",", ndmin=2)
    cfg = configparser.ConfigParser()
    cfg.read(ini)
    assert gt[:, 0].max() <= int(cfg["Sequence"]["seqLength"])
    shifted = gt.copy()
    shifted[:, 2] += 10 * int(cfg["Sequence"]["imWidth"])  # every box moved far off the image: overlaps nothing
    scores = _trackeval(tmp_path / "te", gt_file, ini, {"perfect": gt, "shifted": shifted})
    perfect = scores["perfect"]
    assert np.mean(perfect["HOTA"]["HOTA"]) == pytest.approx(1.0)
    assert perfect["CLEAR"]["MOTA"] == pytest.approx(1.0)
    assert perfect["CLEAR"]["IDSW"] == 0
    # boxes that never overlap their truth: no true positive at IoU 0.5, MOTA = 1 - (FN + FP) / GT = -1
    assert scores["shifted"]["CLEAR"]["CLR_TP"] == 0
    assert scores["shifted"]["CLEAR"]["MOTA"] == pytest.approx(-1.0)
