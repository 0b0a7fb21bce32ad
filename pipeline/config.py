"""The run config: one section per stage, loaded from ``data/runs/<RUN>.yaml``.

Every section is that stage's own frozen model with ``extra="forbid"``, so a
mistyped key is an error naming the file and the key, never a silent default.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import (
    AliasChoices,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from pipeline.dag import STAGE_ALIASES
from pipeline.errors import ConfigError, InputNotFoundError, RunNameError
from pipeline.runs import RunPaths, available_runs, check_run_name
from pipeline.yamlsafe import clip, excerpt, load_config_yaml, read_config_text
from stages.branches.config import BranchesConfig
from stages.detect.config import DetectConfig
from stages.export.config import ExportConfig
from stages.georef.config import GeorefConfig
from stages.ingest.config import IngestConfig
from stages.placerec.config import PlacerecConfig
from stages.refine.config import RefineConfig
from stages.report.config import ReportConfig
from stages.semantic.config import SemanticConfig
from stages.simulate.config import SimConfig
from stages.track.config import TrackConfig
from stages.triangulate.config import TriangulateConfig
from stages.yieldmap.config import YieldConfig

M = TypeVar("M", bound=BaseModel)


class RunConfig(BaseModel):
    """The whole configuration of a run."""

    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)

    description: str = ""
    """free text shown in reports"""
    simulate: SimConfig = Field(SimConfig(), validation_alias=AliasChoices("simulate", "sim"))
    """simulate: the synthetic twin (used when ingest.source.kind is synthetic); former name ``sim`` accepted"""
    ingest: IngestConfig = IngestConfig()
    """ingest: recording -> sensor tables"""
    georef: GeorefConfig = GeorefConfig()
    """georef: GNSS -> ENU, trajectory alignment, ENU priors, CRS"""
    placerec: PlacerecConfig = PlacerecConfig()
    """placerec: LiDAR keyframes, place descriptors, FAISS index, cross-run candidates"""
    detect: DetectConfig = DetectConfig()
    """detect: apple boxes per frame"""
    track: TrackConfig = TrackConfig()
    """track: detections -> apple tracks"""
    triangulate: TriangulateConfig = TriangulateConfig()
    """triangulate: tracks -> initial 3D landmarks (DLT + RANSAC + gates)"""
    refine: RefineConfig = RefineConfig()
    """refine: factor-graph refinement of poses and landmarks (GTSAM)"""
    semantic: SemanticConfig = SemanticConfig()
    """semantic: labelled LiDAR map, fruit clusters, canopy metrics, occupancy grid (paper 004)"""
    branches: BranchesConfig = BranchesConfig()
    """branches: branch capsules and their clearance to the vehicle's swept volume (paper 000)"""
    yieldmap: YieldConfig = Field(YieldConfig(), validation_alias=AliasChoices("yieldmap", "yield"))
    """yieldmap: radius, mass and intervals; grid, row and tree totals; former name ``yield`` accepted"""
    export: ExportConfig = ExportConfig()
    """export: GeoPackage, KML, GeoTIFF, PLY, CSV, MOT deliverables"""
    report: ReportConfig = ReportConfig()
    """report: the HTML report"""

    @model_validator(mode="before")
    @classmethod
    def _one_name_per_section(cls, data):
        if isinstance(data, dict):
            for old, new in STAGE_ALIASES.items():
                if old in data and new in data:
                    raise ValueError(f"sections {old!r} and {new!r} are the same stage ({old!r} is its former "
                                     f"name): keep one")
        return data

    def section(self, name: str) -> BaseModel:
        return getattr(self, name)


EXTENDS = "extends"
"""top-level key of a run config naming another run in the same folder whose config it starts from"""


def load_run_config(paths: RunPaths) -> RunConfig:
    """Load and validate the config of ``paths.run``, with the runs it ``extends`` merged under it; errors name
    the file and the offending key."""
    f = paths.config
    if not f.is_file():
        runs = ", ".join(available_runs(paths.root)) or "none"
        raise InputNotFoundError(f"no run config {paths.rel(f)} for run {paths.run!r} (available runs: {runs})")
    where = paths.rel(f)
    return validate_section(RunConfig, run_config_data(f, where), where)


def parse_run_config(text: str, where: str = "<config>") -> RunConfig:
    """Validate the YAML ``text`` of a run config; errors name ``where`` and the key, and quote at most a short,
    escaped excerpt of a value (see :mod:`pipeline.yamlsafe`). A text alone cannot ``extends`` another run:
    :func:`load_run_config` reads that from the run's folder."""
    data = _mapping(text, where)
    if EXTENDS in data:
        raise ConfigError(f"{where}: {EXTENDS} names another run config, which a config text alone cannot read; "
                          f"load the run from its folder")
    return validate_section(RunConfig, data, where)


def run_config_data(path: Path, where: str, _chain: tuple[str, ...] = ()) -> dict:
    """The mapping of the run config file ``path``: when it ``extends: BASE``, the config ``BASE.yaml`` beside it
    (itself possibly extending another) with this file's sections merged over it, key by key (a mapping merges
    into the base's mapping; any other value, a list included, replaces the base's)."""
    data = _mapping(read_config_text(path, where), where)
    base = data.pop(EXTENDS, None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{where}: {EXTENDS}: the name of another run config, got {excerpt(base)}")
    chain = (*_chain, path.stem)
    try:
        check_run_name(base)
    except RunNameError as exc:
        raise ConfigError(f"{where}: {EXTENDS}: {exc}") from None
    if base in chain:
        raise ConfigError(f"{where}: {EXTENDS}: {' -> '.join((*chain, base))} is a cycle")
    base_path = path.with_name(f"{base}.yaml")
    base_where = str(Path(where).with_name(base_path.name))
    if not base_path.is_file():
        raise InputNotFoundError(f"{where}: {EXTENDS}: no run config {base_where}")
    return _merged(run_config_data(base_path, base_where, chain), data)


def _mapping(text: str, where: str) -> dict:
    """A config text's top-level mapping, the stages' former section names replaced by their names."""
    data = load_config_yaml(text, where) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: a run config is a mapping of stage sections, got {type(data).__name__}")
    for old, new in STAGE_ALIASES.items():
        if old in data and new not in data:  # both: RunConfig refuses the pair, naming them
            data[new] = data.pop(old)
    return data


def _merged(base: dict, over: dict) -> dict:
    """``over`` merged into a copy of ``base``: mappings key by key, everything else replaced."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def validate_section(model: type[M], data: object, where: str) -> M:
    """``model`` validated from ``data``; the first error as one :class:`ConfigError` line."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        loc = ".".join(_key(p) for p in err["loc"] if not (isinstance(p, str) and p in _UNION_TAGS))
        if err["type"] == "extra_forbidden":
            msg = f"unknown key '{loc}'"
        else:
            msg = f"{loc}: {clip(err['msg'], 200)} (got {excerpt(err.get('input'))})"
        more = f" (+{exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        raise ConfigError(f"{where}: {msg}{more}") from None


_UNION_TAGS = {"bag", "folder", "synthetic"}
_KEY = re.compile(r"[A-Za-z0-9_-]{1,60}")


def _key(part: object) -> str:
    """A key or index of an error's location as shown: a name-like key as it is, anything else (a line of a
    file that is not a config, such as ``user:hash:...``) only by its length."""
    text = str(part)
    return text if _KEY.fullmatch(text) else f"<a key of {len(text)} characters>"


def dump_config(cfg: RunConfig) -> str:
    """The effective config as YAML (defaults filled in)."""
    return yaml.safe_dump(cfg.model_dump(mode="json", by_alias=True), sort_keys=False)
