"""Issue 17's cases that already held when it was filed (item 0), kept in the matrix so they keep holding: unsafe
YAML tags, hostile model files, a model path that is a device."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from tests.faults.conftest import Done, one_line


@pytest.mark.parametrize("tag", [
    pytest.param("!!python/object/apply:os.system ['touch PWNED']", id="os.system",
                 marks=pytest.mark.fault(item=0, case="YAML tag !!python/object/apply -> refused, nothing executed")),
    pytest.param("!!python/name:os.system", id="name",
                 marks=pytest.mark.fault(item=0, case="YAML tag !!python/name -> refused")),
    pytest.param("!!binary AAAA", id="binary",
                 marks=pytest.mark.fault(item=0, case="YAML !!binary as a value -> refused by the field's type")),
])
def test_unsafe_yaml_tag_is_refused(done: Done, tag):
    done.husky(old="rotation: yaw", new=f"rotation: {tag}")
    cwd = os.getcwd()
    os.chdir(done.p.root)
    try:
        line = one_line(*done.p.cli("run", "husky")[::2])
    finally:
        os.chdir(cwd)
    assert "data/runs/husky.yaml" in line
    assert not (done.p.root / "PWNED").exists()
    assert done.unchanged()


def _image_set(root) -> None:
    (root / "images").mkdir(parents=True)
    cv2.imwrite(str(root / "images" / "a.jpg"), np.zeros((32, 32, 3), np.uint8))
    (root / "images" / "a.txt").write_text("0 0.5 0.5 0.2 0.2\n")


@pytest.mark.parametrize("content", [
    pytest.param(np.random.default_rng(0).bytes(4096), id="random-bytes",
                 marks=pytest.mark.fault(item=0, case="hostile model file (random bytes as .onnx) -> one line")),
    pytest.param(b"\x80\x04\x95" + b"cos\nsystem\n(S'touch PWNED'\ntR." , id="pickle",
                 marks=pytest.mark.fault(item=0, case="a pickle posing as a .onnx model -> one line, not run")),
    pytest.param(b"", id="empty", marks=pytest.mark.fault(item=0, case="an empty .onnx model -> one line")),
])
def test_hostile_model_file(project, content):
    from pipeline.cli import main

    _image_set(project.root / "set")
    model = project.root / "model.onnx"
    model.write_bytes(content)
    rc = main(["eval-detect", str(project.root / "set"), "--model", str(model)])
    line = one_line(rc, project.capsys.readouterr().err)
    assert "model.onnx" in line
    assert not (project.root / "PWNED").exists()


@pytest.mark.fault(item=7, case="/dev/zero as the ONNX model -> one line, never read")
def test_device_as_model(project):
    from pipeline.cli import main

    _image_set(project.root / "set")
    rc = main(["eval-detect", str(project.root / "set"), "--model", "/dev/zero"])
    assert "not a regular file" in one_line(rc, project.capsys.readouterr().err)
