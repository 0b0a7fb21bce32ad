"""TrackEval scores (stages.track.evaluate) of tiny MOT scenarios worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from stages.common.mot import write_mot
from tests.worlds.mot import tracks


def test_trackeval_scores_an_identity_switch_as_worked_out_by_hand(tmp_path):
    pytest.importorskip("trackeval")
    from stages.track.evaluate import evaluate_mot

    # truth: apple 1 at (0,0,10,10) and apple 2 at (50,0,60,10) in frames 1..4
    gt = tmp_path / "gt.txt"
    gt.write_text("".join(f"{f},{i},{x},0,10,10,1,1,1\n" for f in range(1, 5) for i, x in ((1, 0), (2, 50))))
    # tracker: id 7 follows apple 1 throughout; apple 2 is id 8 in frames 1-2 and id 9 in frames 3-4
    rows = [(7, f, 0.0, 0.0, 10.0, 10.0, True, 0.9) for f in range(4)]
    rows += [(8 if f < 2 else 9, f, 50.0, 0.0, 60.0, 10.0, True, 0.9) for f in range(4)]
    write_mot(tracks(rows), tmp_path / "switch.txt")
    perfect = [(7, f, 0.0, 0.0, 10.0, 10.0, True, 0.9) for f in range(4)]
    perfect += [(8, f, 50.0, 0.0, 60.0, 10.0, True, 0.9) for f in range(4)]
    write_mot(tracks(perfect), tmp_path / "perfect.txt")
    s = evaluate_mot(gt, 4, {"switch": tmp_path / "switch.txt", "perfect": tmp_path / "perfect.txt"},
                     tmp_path / "te")
    sw = s["switch"]
    # every box matches (IoU 1): DetA = 1. Association: apple 1's 4 matches score 4/4, apple 2's 4 matches
    # each share 2 of the 4 frames with their id: AssA = (4 * 1 + 4 * 2/4) / 8; HOTA = sqrt(DetA * AssA)
    assert sw.deta == pytest.approx(100.0)
    assert sw.assa == pytest.approx(100 * (4 + 4 * 0.5) / 8)
    assert sw.hota == pytest.approx(100 * np.sqrt((4 + 4 * 0.5) / 8))
    # MOTA = 1 - (FN + FP + IDSW) / GT = 1 - 1/8; IDF1 = 2 IDTP / (GT + pred) = 2 * (4 + 2) / 16
    assert sw.mota == pytest.approx(100 * (1 - 1 / 8))
    assert sw.idf1 == pytest.approx(100 * 2 * 6 / 16)
    assert (sw.ids, sw.gt_ids, sw.id_switches) == (3, 2, 1)
    p = s["perfect"]
    assert (p.hota, p.mota, p.idf1, p.ids) == (pytest.approx(100.0), pytest.approx(100.0), pytest.approx(100.0), 2)
