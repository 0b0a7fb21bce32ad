"""Run configs: every shipped config parses; defaults are the papers'; the CLI prints the effective config."""

from __future__ import annotations


import pytest
import yaml

from pipeline.config import RunConfig, dump_config, load_run_config, parse_run_config
from pipeline.runs import RunPaths, available_runs
from schemas.errors import ConfigError, InputNotFoundError, RunNameError
from tests.conftest import ROOT


@pytest.mark.parametrize("run", available_runs(ROOT))
def test_shipped_run_configs_parse(run):
    cfg = load_run_config(RunPaths(ROOT, run))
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


def _runs(root, **configs):
    folder = root / "data" / "runs"
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in configs.items():
        (folder / f"{name}.yaml").write_text(text)
    return lambda run: load_run_config(RunPaths(root, run))


def test_a_run_extends_another_section_by_section(tmp_path):
    load = _runs(tmp_path,
                 base='description: "base"\ngeoref:\n  min_status: 1\n  lever_arm_m: [0.1, 0.2, 0.3]\n'
                      'track:\n  points:\n    query_interval_frames: 4\n    max_undetected_frames: 4\n',
                 mid='extends: base\ntrack:\n  points:\n    max_undetected_frames: 7\n',
                 top='description: "top"\nextends: mid\ngeoref:\n  lever_arm_m: [0.0, 0.0, 0.5]\n')
    cfg = load("top")
    assert cfg.description == "top"
    # a mapping merges key by key through both levels; a list replaces the base's whole
    assert cfg.georef.min_status == 1 and tuple(cfg.georef.lever_arm_m) == (0.0, 0.0, 0.5)
    assert (cfg.track.points.query_interval_frames, cfg.track.points.max_undetected_frames) == (4, 7)
    assert load("mid").description == "base"


def test_extends_errors_name_the_file_and_the_chain(tmp_path):
    load = _runs(tmp_path, a="extends: b\n", b="extends: a\n", lost="extends: nowhere\n", odd="extends: ../etc\n",
                 typo="extends: a_typo_free_base\n", a_typo_free_base="georef:\n  min_statuss: 1\n")
    with pytest.raises(ConfigError, match=r"data/runs/a.yaml: extends: b -> a -> b is a cycle"):
        load("b")
    with pytest.raises(InputNotFoundError, match=r"data/runs/lost.yaml: extends: no run config data/runs/nowhere.yaml"):
        load("lost")
    with pytest.raises(ConfigError, match=r"odd.yaml: extends: invalid run name"):
        load("odd")
    # an error inside the base names the run config that was loaded
    with pytest.raises(ConfigError, match=r"typo.yaml: unknown key 'georef.min_statuss'"):
        load("typo")
    with pytest.raises(ConfigError, match="a config text alone cannot read"):
        parse_run_config("extends: base\n")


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
