"""Run configs: every shipped config parses; defaults are the papers'; the CLI prints the effective config."""

from __future__ import annotations


import pytest
import yaml

from pipeline.config import RunConfig, dump_config, parse_run_config
from pipeline.runs import RunPaths, available_runs
from schemas.errors import ConfigError, RunNameError
from tests.conftest import ROOT


@pytest.mark.parametrize("run", available_runs(ROOT))
def test_shipped_run_configs_parse(run):
    cfg = parse_run_config((ROOT / "data" / "runs" / f"{run}.yaml").read_text(), where=run)
    assert isinstance(cfg, RunConfig)


def test_defaults_are_the_papers_values():
    cfg = RunConfig()
    assert cfg.ingest.pose_tolerance_ns == 80_000_000  # Table A2: pose-image timestamp tolerance 80 ms


def test_effective_config_round_trips_through_yaml():
    cfg = parse_run_config("georef:\n  min_status: 1\n")
    again = parse_run_config(dump_config(cfg))
    assert again == cfg and again.georef.min_status == 1


def test_every_config_field_is_documented():
    from tests.conftest import field_docs

    def walk(model, prefix=""):
        docs = field_docs(model)
        for name, f in model.model_fields.items():
            yield f"{prefix}{name}", f.description or docs.get(name)
            ann = f.annotation
            if isinstance(ann, type) and hasattr(ann, "model_fields"):
                yield from walk(ann, f"{prefix}{name}.")

    undocumented = [n for n, doc in walk(RunConfig) if not doc]
    assert not undocumented, undocumented


def test_config_models_are_frozen_and_strict():
    cfg = RunConfig()
    with pytest.raises(Exception):
        cfg.georef.min_status = 3  # type: ignore[misc]
    with pytest.raises(ConfigError, match="unknown key 'nosuchstage'"):
        parse_run_config("nosuchstage: {}\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        parse_run_config("georef: [\n")


def test_run_paths_layout(tmp_path):
    p = RunPaths(tmp_path, "field_2025-03")
    assert p.config == tmp_path.resolve() / "data" / "runs" / "field_2025-03.yaml"
    assert p.artifacts == tmp_path.resolve() / "data" / "artifacts" / "field_2025-03"
    assert p.reports == tmp_path.resolve() / "reports" / "field_2025-03"
    with pytest.raises(RunNameError):
        RunPaths(tmp_path, "../etc")


def test_cli_config_prints_effective_config(husky_project):
    rc, out, _ = husky_project.cli("config", "husky")
    assert rc == 0
    data = yaml.safe_load(out)
    assert data["ingest"]["source"]["topics"]["gnss"] == "/fix"
    assert data["ingest"]["pose_tolerance_ns"] == 80_000_000  # a default, filled in


def test_cli_stages_lists_the_dag(husky_project):
    rc, out, _ = husky_project.cli("stages", "husky")
    assert rc == 0 and "georef" in out and "ingest.gnss" in out


def test_vacaria_without_its_bag_says_where_to_put_it(tmp_path, capsys):
    from pipeline.cli import main

    root = tmp_path / "p"
    (root / "data" / "runs").mkdir(parents=True)
    (root / "data" / "runs" / "vacaria_2025.yaml").write_text((ROOT / "data/runs/vacaria_2025.yaml").read_text())
    rc = main(["run", "vacaria_2025", "--root", str(root)])
    err = capsys.readouterr().err
    assert rc == 1
    assert "data/raw/vacaria_2025/vacaria_2025.bag" in err and "make yield-map" in err
    assert not (root / "data" / "artifacts").exists()  # stopped before anything ran
