"""bench.e2e writes a run's config into its own bench folder: the config must stand alone there (the runs it
extends merged in, project paths pointing at this checkout) and load like the committed one."""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from bench.e2e import ROOT, run_config
from pipeline.config import load_run_config
from pipeline.runs import RunPaths


def _args(**kw) -> argparse.Namespace:
    base = {"run": "demo", "preset": None, "fraction": None, "max_duration_s": None, "label": None}
    return argparse.Namespace(**{**base, **kw})


def test_the_demo_s_bench_config_loads_alone_and_equals_the_committed_run_s(tmp_path: Path):
    label, cfg = run_config(_args())
    assert label == "demo" and "extends" not in cfg
    (tmp_path / "data" / "runs").mkdir(parents=True)
    (tmp_path / "data" / "runs" / "demo.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    alone = load_run_config(RunPaths(tmp_path, "demo"))
    committed = load_run_config(RunPaths(ROOT, "demo"))
    model = alone.detect.onnx.model_path
    assert Path(model).is_file() and Path(model).is_relative_to(ROOT)
    assert alone.model_dump(exclude={"detect"}) == committed.model_dump(exclude={"detect"})


def test_a_preset_bench_keeps_the_run_s_settings_and_changes_the_sim_alone():
    _, cfg = run_config(_args(preset="paper-lite", max_duration_s=60.0))
    _, demo = run_config(_args())
    assert cfg["simulate"]["preset"] == "paper-lite" and cfg["simulate"]["max_duration_s"] == 60.0
    assert {k: v for k, v in cfg.items() if k not in ("simulate", "description")} == \
        {k: v for k, v in demo.items() if k not in ("simulate", "description")}
