"""The shared-layer example of docs/DESIGN.md runs and gives the pixels a pinhole camera must give."""

from __future__ import annotations

import re

import numpy as np

from tests.conftest import ROOT
from tests.worlds.triangulate import K, R_NORTH, camera_table, frame_poses_table
from tests.worlds.yieldmap import ORIGIN, georef_report


def _example() -> dict:
    text = (ROOT / "docs" / "DESIGN.md").read_text()
    section = text[text.index("## The shared layer"):text.index("## Artifacts and freshness")]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "docs/DESIGN.md", "exec"), namespace)
    return namespace


def test_the_design_example_projects_points_into_the_frames_that_saw_them():
    visible_points = _example()["visible_points"]
    # two cameras 1.5 m up looking north, 1 m apart; a point 3 m ahead of the first, one behind the second
    C = np.array([[0.0, 0.0, 1.5], [1.0, 0.0, 1.5]])
    fp = frame_poses_table(np.stack([R_NORTH, R_NORTH]), C)
    points = np.array([[0.0, 3.0, 1.5], [1.0, -2.0, 1.5], [0.5, 3.0, 1.5]])
    frame_id = np.array([0, 1, 7])  # frame 7 has no pose
    uv, inside = visible_points(fp, camera_table(), points, frame_id, georef_report(ORIGIN, 32722))
    # straight ahead of frame 0: the principal point, exactly
    np.testing.assert_allclose(uv[0], [K.cx, K.cy], atol=1e-9)
    assert inside.tolist() == [True, False, False]
    assert np.isnan(uv[1]).all()  # behind the camera: no pixel
