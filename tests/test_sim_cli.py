"""``orchard sim`` end to end on a short tiny run, and the simulate stage function."""

from __future__ import annotations

import cv2
import pytest
from pydantic import ValidationError

from pipeline.cli import main
from schemas.ground_truth import TRUTH_FILES, read_scene, truth_path
from stages.simulate import SimConfig, simulate


def test_cli_writes_bag_truth_and_preview(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["-q", "sim", "tiny", "--out", str(out), "--seed", "2", "--duration", "3", "--width", "192",
               "--height", "120", "--preview", "--workers", "1"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "bag:" in text and "preview:" in text
    assert (out / "tiny.bag").is_file()
    for name in TRUTH_FILES:
        assert truth_path(out / "truth", name).is_file(), name
    scene = read_scene(out / "truth")
    assert scene["seed"] == 2 and scene["camera"]["width_px"] == 192 and scene["camera"]["height_px"] == 120
    img = cv2.imread(str(out / "preview.png"))
    assert img is not None and img.shape[0] > 500 and img.shape[1] > 1000
    # writing over an existing recording is refused with one line and status 1
    assert main(["-q", "sim", "tiny", "--out", str(out), "--duration", "1"]) == 1
    assert "already exists" in capsys.readouterr().err


def test_stage_function_returns_its_outputs(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    res = simulate(config=SimConfig(preset="tiny", bag_format="mcap", max_duration_s=2.0, workers=1), workdir=work)
    assert set(res) == {"bag", "truth"}
    assert res["bag"].is_dir() and res["bag"].parent == work and list(res["bag"].glob("*.mcap"))
    assert read_scene(res["truth"])["bag"] == res["bag"].name
    with pytest.raises(ValidationError):
        SimConfig(preset="tiny", sed=1)
    with pytest.raises(ValidationError):
        SimConfig(preset="huge")


def test_the_cli_offers_exactly_the_twin_presets():
    """The parser takes its preset names from the simulate stage's config (so it need not import the twin):
    they are the presets sim.presets defines."""
    from typing import get_args

    from sim.presets import PRESETS
    from stages.simulate.config import SimConfig

    assert set(get_args(SimConfig.model_fields["preset"].annotation)) == set(PRESETS)
