"""Faults of ``orchard calibrate-extrinsic``: a board image without its markers, an unreadable image."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.cli import main


@pytest.fixture(scope="module")
def two_views(tmp_path_factory):
    from sim.calibration_board import CalibBoardParams, write_calibration_folder
    from sim.presets import preset

    return write_calibration_folder(preset("demo"), tmp_path_factory.mktemp("faults") / "board", seed=2,
                                    board=CalibBoardParams(views=2))


def _copy(folder, dest):
    import shutil

    shutil.copytree(folder, dest)
    return dest


def _run(folder, out, capsys):
    rc = main(["-q", "calibrate-extrinsic", str(folder), "--out", str(out)])
    return rc, capsys.readouterr().err


@pytest.mark.fault(item=0, case="calibration image without the board's markers -> one line naming the image, exit 1")
def test_markers_not_found(two_views, tmp_path, capsys):
    import cv2

    folder = _copy(two_views, tmp_path / "board")
    img = cv2.imread(str(folder / "view_01.png"), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(folder / "view_01.png"), cv2.GaussianBlur(img, (0, 0), 6))  # markers blurred away
    out = tmp_path / "extrinsic.yaml"
    out.write_text("earlier: result\n")
    before = out.read_bytes()
    rc, err = _run(folder, out, capsys)
    assert rc == 1
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "view_01.png" in err and "markers found" in err
    assert out.read_bytes() == before  # an earlier result is left as it was


@pytest.mark.fault(item=0, case="calibration image that is not an image -> one line naming it, exit 1")
def test_unreadable_image(two_views, tmp_path, capsys):
    folder = _copy(two_views, tmp_path / "board")
    (folder / "view_00.png").write_bytes(b"not a png")
    out = tmp_path / "extrinsic.yaml"
    rc, err = _run(folder, out, capsys)
    assert rc == 1 and len(err.strip().splitlines()) == 1
    assert "view_00.png" in err and "not a readable image" in err
    assert not out.exists()


@pytest.mark.fault(item=0, case="calibration view left out with --skip-bad-views -> the others give the extrinsic")
def test_skip_bad_views(two_views, tmp_path, capsys):
    import yaml

    folder = _copy(two_views, tmp_path / "board")
    (folder / "view_00.png").write_bytes(np.zeros(10, np.uint8).tobytes())
    out = tmp_path / "extrinsic.yaml"
    rc = main(["-q", "calibrate-extrinsic", str(folder), "--out", str(out), "--skip-bad-views"])
    capsys.readouterr()
    # an unreadable file is not a bad view (the board was not looked at): still an error
    assert rc == 1 and not out.exists()
    import cv2

    img = cv2.imread(str(two_views / "view_00.png"), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(folder / "view_00.png"), np.full_like(img, 128))
    assert main(["-q", "calibrate-extrinsic", str(folder), "--out", str(out), "--skip-bad-views"]) == 0
    doc = yaml.safe_load(out.read_text())
    assert [v["name"] for v in doc["views"]] == ["view_01"] and len(doc["skipped"]) == 1
