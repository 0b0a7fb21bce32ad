"""The stage DAG as plain data: what each stage reads, writes and is configured by.

A :class:`StageSpec` is the one place a stage is declared. Edges follow from
inputs (``"ingest.gnss"`` makes ``georef`` depend on ``ingest``), so running
part of the DAG (one stage, from/until a stage, downstream of one) is a graph
query, not special code.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Literal

from pipeline.errors import ConfigError
from schemas.reports.base import Report
from schemas.table import TableSchema

if TYPE_CHECKING:
    from pipeline.config import RunConfig
    from pipeline.runs import RunPaths


def _always(cfg: "RunConfig") -> bool:
    return True


@dataclass(frozen=True)
class Input:
    """An input of a stage: the output ``artifact`` (``"stage.output"``) passed as argument ``arg``."""

    artifact: str
    arg: str
    lazy: bool = False
    """pass a :class:`schemas.table.TableRef` instead of reading the table"""
    when: Callable[["RunConfig"], bool] = _always
    """the input exists only for configs where this holds"""
    optional: bool = False
    """pass ``None`` when the producing stage is disabled for this run"""

    @property
    def stage(self) -> str:
        return self.artifact.split(".", 1)[0]

    @property
    def output(self) -> str:
        return self.artifact.split(".", 1)[1]


@dataclass(frozen=True)
class Output:
    """An output of a stage: a Parquet table (with its schema), a JSON report (with its model), or a file/folder."""

    name: str
    kind: Literal["table", "json", "file"]
    schema: TableSchema | type[Report] | str | None = None
    """the :class:`TableSchema` of a table; the :class:`schemas.reports.base.Report` model of a JSON report, or
    its import path ``"package.module:Model"`` (imported when the report is first written or read, so that
    loading the DAG to check freshness builds no report model)"""
    publish: bool = False
    """copy the file into ``reports/<RUN>/`` after the stage commits"""

    def __post_init__(self) -> None:
        if self.kind == "table" and not isinstance(self.schema, TableSchema):
            raise ConfigError(f"output {self.name!r} of kind 'table' needs a TableSchema, got {self.schema!r}")
        lazy = isinstance(self.schema, str) and ":" in self.schema
        if self.kind == "json" and not (lazy or isinstance(self.schema, type) and issubclass(self.schema, Report)):
            raise ConfigError(f"output {self.name!r} of kind 'json' needs a Report model or its import path "
                              f"'module:Model', got {self.schema!r}")

    @property
    def model(self) -> type[Report]:
        """The report model of a JSON output, imported on first use."""
        if not isinstance(self.schema, str):
            return self.schema  # type: ignore[return-value]
        import importlib

        module, _, attr = self.schema.partition(":")
        model = getattr(importlib.import_module(module), attr)
        if not (isinstance(model, type) and issubclass(model, Report)):
            raise ConfigError(f"output {self.name!r}: {self.schema} is not a Report model")
        return model


@dataclass(frozen=True)
class StageSpec:
    """Declaration of one stage."""

    name: str
    """the stage's name: also its package (``stages/<name>``) and its config section"""
    func: str
    """the stage function as ``"stages.<name>:function"``, imported only when the stage runs"""
    section: str | None = None
    """the run-config section, when not the stage's name: only for stages outside ``stages/`` (tests)"""
    inputs: tuple[Input, ...] = ()
    outputs: tuple[Output, ...] = ()
    external: Callable[["RunConfig", "RunPaths"], dict[str, list[Path]]] | None = None
    """resolves arguments that come from raw input files (bags, folders), not from artifacts"""
    enabled: Callable[["RunConfig"], bool] = _always
    parallel: bool = False
    """the function takes ``pmap`` (a partition map backed by Dask)"""
    workdir: bool = False
    """the function takes ``workdir``, a folder to write its file outputs into"""
    extras: tuple[str, ...] = ()
    """further engine-provided arguments: ``run_name``, ``provenance``"""

    @property
    def module(self) -> str:
        return self.func.split(":", 1)[0]

    @property
    def config(self) -> str:
        """The section of :class:`pipeline.config.RunConfig` holding the stage's config model."""
        return self.section or self.name

    def load(self) -> Callable:
        """Import and return the stage function."""
        import importlib

        module, _, attr = self.func.partition(":")
        return getattr(importlib.import_module(module), attr)

    def active_inputs(self, cfg: "RunConfig") -> tuple[Input, ...]:
        return tuple(i for i in self.inputs if i.when(cfg))

    def output(self, name: str) -> Output:
        for o in self.outputs:
            if o.name == name:
                return o
        raise KeyError(name)


STAGE_ALIASES = {"yield": "yieldmap", "sim": "simulate"}
"""former stage names, still accepted on the command line and as run-config sections"""


class Dag:
    """The declared stages, in declaration order, with graph queries for a given run config."""

    def __init__(self, specs: list[StageSpec]):
        self.specs = {s.name: s for s in specs}
        if len(self.specs) != len(specs):
            raise ConfigError("two stages share a name")
        for s in specs:
            if s.module.startswith("stages.") and (s.module != f"stages.{s.name}" or s.config != s.name):
                raise ConfigError(f"stage {s.name!r} must live in package stages.{s.name} and be configured by "
                                  f"section {s.name!r}, not {s.module} / {s.config!r}")
            for i in s.inputs:
                if i.stage not in self.specs:
                    raise ConfigError(f"stage {s.name!r} reads {i.artifact!r} from an undeclared stage")
                self.specs[i.stage].output(i.output)

    def __getitem__(self, name: str) -> StageSpec:
        try:
            return self.specs[STAGE_ALIASES.get(name, name)]
        except KeyError:
            raise ConfigError(f"unknown stage {name!r}; stages: {', '.join(self.specs)}") from None

    def resolve(self, name: str) -> str:
        """The stage's current name for ``name`` or a former name of it (``yield`` -> ``yieldmap``)."""
        return self[name].name

    def enabled(self, cfg: "RunConfig") -> list[str]:
        return [n for n, s in self.specs.items() if s.enabled(cfg)]

    def parents(self, name: str, cfg: "RunConfig") -> list[str]:
        spec = self[name]
        out: list[str] = []
        for i in spec.active_inputs(cfg):
            if self.specs[i.stage].enabled(cfg) and i.stage not in out:
                out.append(i.stage)
        return out

    def order(self, cfg: "RunConfig") -> list[str]:
        """Enabled stages in a topological order (declaration order breaks ties)."""
        names = self.enabled(cfg)
        done: list[str] = []
        seen: set[str] = set()

        def visit(n: str, stack: tuple[str, ...]) -> None:
            if n in seen:
                return
            if n in stack:
                raise ConfigError(f"stage cycle: {' -> '.join(stack + (n,))}")
            for p in self.parents(n, cfg):
                visit(p, stack + (n,))
            seen.add(n)
            done.append(n)

        for n in names:
            visit(n, ())
        return done

    def upstream(self, name: str, cfg: "RunConfig") -> set[str]:
        out: set[str] = set()
        todo = [name]
        while todo:
            for p in self.parents(todo.pop(), cfg):
                if p not in out:
                    out.add(p)
                    todo.append(p)
        return out

    def downstream(self, name: str, cfg: "RunConfig") -> set[str]:
        return {n for n in self.enabled(cfg) if name in self.upstream(n, cfg)}

    def select(self, cfg: "RunConfig", only: list[str] | None = None, from_: str | None = None,
               until: str | None = None, downstream: bool = False) -> list[str]:
        """Stages to consider, in order: ``only`` (plus dependents with ``downstream``), from/until bounds."""
        order = self.order(cfg)
        only = [self.resolve(n) for n in only or []]
        from_ = self.resolve(from_) if from_ else None
        until = self.resolve(until) if until else None
        for n in only + [x for x in (from_, until) if x]:
            if n not in order:
                raise ConfigError(f"stage {n!r} is disabled for this run (e.g. sim runs only for synthetic sources)")
        chosen = set(order)
        if only:
            chosen = set(only)
            if downstream:
                for n in only:
                    chosen |= self.downstream(n, cfg)
        if from_:
            chosen &= {from_} | self.downstream(from_, cfg)
        if until:
            chosen &= {until} | self.upstream(until, cfg)
        return [n for n in order if n in chosen]
