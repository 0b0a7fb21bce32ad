"""MOTChallenge text I/O (stages.common.mot): tracks written and read back, truth files, read errors."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.errors import InputDataError, InputNotFoundError
from stages.common.mot import read_mot, read_mot_array, read_mot_truth, tracks_to_mot, write_mot
from tests.worlds.mot import tracks


def test_export_uses_one_based_frames_and_box_width_height(tmp_path):
    t = tracks([(3, 0, 10.0, 20.0, 40.0, 60.0, True, 0.75), (3, 1, 12.0, 20.0, 42.0, 60.0, True, None),
                (3, 2, 14.0, 20.0, 44.0, 60.0, False, None)])
    n = write_mot(t, tmp_path / "t.txt")
    lines = (tmp_path / "t.txt").read_text().splitlines()
    assert n == 2 == len(lines), "the invisible row is not exported"
    assert lines[0] == "1,3,10.000,20.000,30.000,40.000,0.75,-1,-1,-1"
    assert lines[1].startswith("2,3,12.000,20.000,30.000,40.000,-1,")
    assert len(tracks_to_mot(t, visible_only=False)) == 3


def test_round_trip_keeps_boxes_ids_frames_and_scores(tmp_path):
    rng = np.random.default_rng(0)
    rows = []
    for tid in (1, 2, 5):
        for f in range(6):
            x, y = rng.uniform(0, 500, 2)
            rows.append((tid, f, x, y, x + 30.5, y + 28.25, True, None if f % 3 == 2 else round(rng.uniform(), 3)))
    t = tracks(rows)
    write_mot(t, tmp_path / "t.txt")
    back = read_mot(tmp_path / "t.txt")
    order = np.lexsort((t.column("frame_id").to_numpy(), t.column("track_id").to_numpy()))
    border = np.lexsort((back.column("frame_id").to_numpy(), back.column("track_id").to_numpy()))
    for c in ("track_id", "frame_id"):
        assert back.column(c).to_numpy()[border].tolist() == t.column(c).to_numpy()[order].tolist()
    for c in ("x1_px", "y1_px", "x2_px", "y2_px", "u_px", "v_px"):
        # three decimals in the text file: at most 5e-4 px per coordinate, 1e-3 for sums of two
        np.testing.assert_allclose(back.column(c).to_numpy()[border], t.column(c).to_numpy()[order], atol=1.001e-3)
    src_back, src_in = back.column("source").to_pylist(), t.column("source").to_pylist()
    assert [src_back[i] for i in border] == [src_in[i] for i in order]
    s_back = back.column("score").to_pylist()
    s_in = t.column("score").to_pylist()
    for i, j in zip(border, order):
        assert (s_back[i] is None) == (s_in[j] is None)
        if s_in[j] is not None:
            assert abs(s_back[i] - s_in[j]) < 1e-3


def test_read_errors_name_the_file_and_line(tmp_path):
    f = tmp_path / "bad.txt"
    f.write_text("1,1,0,0,10,10,1,-1,-1,-1\n2,1,0,zero,10,10,1,-1,-1,-1\n")
    with pytest.raises(InputDataError, match=r"bad.txt:2: non-numeric"):
        read_mot_array(f)
    f.write_text("1,1,0,0\n")
    with pytest.raises(InputDataError, match=r"bad.txt:1: MOT line has 4 fields"):
        read_mot_array(f)
    f.write_text("0,1,0,0,10,10,1,-1,-1,-1\n")
    with pytest.raises(InputDataError, match="integers from 1"):
        read_mot(f)
    with pytest.raises(InputNotFoundError, match="missing.txt"):
        read_mot(tmp_path / "missing.txt")
    (tmp_path / "empty.txt").write_text("")
    assert read_mot(tmp_path / "empty.txt").num_rows == 0


def test_truth_reader_drops_ignore_rows_and_other_classes(tmp_path):
    f = tmp_path / "gt.txt"
    # frame, id, x, y, w, h, consider, class, visibility: row 2 is an ignore row, row 3 another class
    f.write_text("1,1,0,0,10,10,1,1,1\n1,2,5,5,10,10,0,1,1\n2,3,0,0,4,4,1,2,0.5\n2,1,1,0,10,10,1,1,0.9\n")
    assert read_mot_truth(f)[:, 1].tolist() == [1, 3, 1]
    assert read_mot_truth(f, mot_class=1)[:, [0, 1]].tolist() == [[1, 1], [2, 1]]
    assert read_mot_truth(f, mot_class=3).shape == (0, 9)
    # six-column files carry no flags: every row is kept
    (tmp_path / "six.txt").write_text("1 1 0 0 10 10\n2 1 1 0 10 10\n")
    assert read_mot_truth(tmp_path / "six.txt", mot_class=1).shape == (2, 6)
