"""bench.e2e's tables when the bench measured only some stages (``--stages simulate``, to render a block's twin
once and reuse it): the stage table lists what ran, and the worker-count table is left out, not a crash."""

from __future__ import annotations

from bench.e2e import markdown

MACHINE = {"cpu_model": "test CPU", "cpus": 2, "load_avg_1_5_15": [0.1, 0.2, 0.3]}


def _cost(stage: str, workers: int, wall: float) -> dict:
    return {"stage": stage, "workers": workers, "wall_s": wall, "cpu_s": wall, "peak_rss_mb": 100.0, "items": 10,
            "unit": "frames", "rows": {}, "measured_at": "2026-12-18T00:00:00Z", "reused": False}


def _doc(stages: list[dict]) -> dict:
    return {"label": "t", "run": "t", "root": "/t", "config": {"simulate": {"preset": "demo"}}, "workers": [1, 2],
            "partitioned": ["detect", "track"], "machine_start": MACHINE, "machine_end": MACHINE,
            "stages": stages, "frames": 10, "apples": 5}


def test_a_bench_of_the_twin_alone_has_no_worker_table():
    text = markdown(_doc([_cost("simulate", 1, 5.0)]))
    assert "| simulate |" in text
    assert "partitioned stages by worker count" not in text


def test_the_worker_table_lists_the_partitioned_stages_that_ran():
    text = markdown(_doc([_cost("simulate", 1, 5.0), _cost("detect", 1, 4.0), _cost("detect", 2, 2.0)]))
    assert "| detect | 4.00 | 2.00 | 2.00x |" in text
    assert "| track |" not in text
