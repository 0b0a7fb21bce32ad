"""The paper-lite preset (issue 18 item 1) and the twin's progress callback (item 6)."""

from __future__ import annotations

import hashlib

from sim import generate, preset, with_overrides


def test_paper_lite_is_the_papers_block_with_the_demos_sensors():
    lite, paper, demo = preset("paper-lite"), preset("paper"), preset("demo")
    assert lite.name == "paper-lite"
    assert lite.orchard == paper.orchard  # 4 fruit rows x 150 trees, ~10,000 apples
    assert (lite.orchard.fruit_rows, lite.orchard.trees_per_row) == (4, 150)
    assert lite.camera == demo.camera and (lite.camera.width_px, lite.camera.height_px, lite.camera.fps) == (512, 320, 12)
    assert lite.lidar == demo.lidar
    assert lite.traversal == paper.traversal and lite.rig == paper.rig


def test_progress_sees_every_frame_and_changes_no_byte(tmp_path):
    """generate's progress callback gets the frames written so far, ending at the total; the bag and the truth
    are the same bytes as without it."""
    short = with_overrides(preset("tiny"), max_duration_s=1.0)
    calls: list[tuple[int, int]] = []
    a = generate(short, tmp_path / "a", seed=0, workers=1, progress=lambda done, total: calls.append((done, total)))
    b = generate(short, tmp_path / "b", seed=0, workers=1)
    total = a.summary["frames"]
    assert calls and calls[-1] == (total, total)
    assert all(t == total for _, t in calls) and [d for d, _ in calls] == sorted({d for d, _ in calls})

    def digest(res) -> dict[str, str]:
        files = [res.bag, *sorted(p for p in res.truth.rglob("*") if p.is_file())]
        return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files}

    assert digest(a) == digest(b)
