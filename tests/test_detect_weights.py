"""The committed detector: its files are the ones its model card names (sha256), the twin and field runs
point at them, and a damaged file fails in one line naming it."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest

from schemas.errors import PipelineError
from stages.detect.backends import make_detector
from stages.detect.config import DetectConfig, OnnxConfig

ROOT = Path(__file__).resolve().parents[1]
WEIGHTS = ROOT / "stages" / "detect" / "weights"


def _card_hashes() -> dict[str, str]:
    """``file name -> sha256`` from the model card's table rows ``| `apple_det_WxH.onnx` | WxH | `<sha256>` |``."""
    text = (WEIGHTS / "MODEL_CARD.md").read_text()
    return dict(re.findall(r"`(apple_det_[0-9x]+\.onnx)`\s*\|\s*[0-9x]+\s*\|\s*`([0-9a-f]{64})`", text))


def test_model_card_names_every_committed_model_with_its_hash():
    files = sorted(p.name for p in WEIGHTS.glob("*.onnx"))
    hashes = _card_hashes()
    assert files and sorted(hashes) == files
    for name, digest in hashes.items():
        assert hashlib.sha256((WEIGHTS / name).read_bytes()).hexdigest() == digest, name


@pytest.mark.parametrize("run", ["vacaria_2025", "demo", "calib", "calib_d20", "dates2002_d0", "dates2002_d20"])
def test_runs_use_a_committed_model_at_its_input_size(run):
    """The field run and the twins detect with the trained model, each at the input size of its export (the twins
    through the configs they extend)."""
    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths, expand_project

    d = load_run_config(RunPaths(ROOT, run)).detect
    assert d.backend == "onnx"
    path = Path(expand_project(d.onnx.model_path, ROOT))
    assert path.parent == WEIGHTS and path.is_file()
    w, h = d.onnx.input_size, d.onnx.input_height or d.onnx.input_size
    assert path.name == (f"apple_det_{w}.onnx" if w == h else f"apple_det_{w}x{h}.onnx")


@pytest.mark.parametrize("runtime", ["opencv", "onnxruntime"])
def test_truncated_model_gives_one_line_error_naming_the_file(tmp_path, runtime):
    if runtime == "onnxruntime":
        pytest.importorskip("onnxruntime")
    model = min(WEIGHTS.glob("*.onnx"))
    bad = tmp_path / "truncated.onnx"
    bad.write_bytes(model.read_bytes()[: model.stat().st_size // 2])
    with pytest.raises(PipelineError) as info:
        make_detector(DetectConfig(backend="onnx", onnx=OnnxConfig(model_path=str(bad), runtime=runtime)))
    message = str(info.value)
    assert str(bad) in message and "\n" not in message


def test_wrong_input_size_says_so(tmp_path):
    """A fixed-size model run at another detect.onnx.input_size fails in one line naming the setting."""
    import numpy as np

    model = WEIGHTS / "apple_det_320.onnx"
    det = make_detector(DetectConfig(backend="onnx", onnx=OnnxConfig(model_path=str(model), input_size=352)))
    with pytest.raises(PipelineError, match="input_size") as info:
        det.detect(np.zeros((64, 96, 3), np.uint8))
    assert str(model) in str(info.value) and "\n" not in str(info.value)
