"""Runs the DAG: decides which stages are stale, executes them and records manifests.

Freshness never re-hashes large files: a stage is up to date when its manifest
records the current code version and parameters, the build ids and hashes of
the upstream outputs it read, unchanged raw inputs (size and mtime) and its
own outputs unchanged on disk (size and mtime). ``verify=True`` re-hashes.
"""

from __future__ import annotations

import contextlib
import logging
import time
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator, Mapping

import pyarrow as pa

from pipeline import __version__
from pipeline.codehash import code_versions
from pipeline.config import RunConfig
from pipeline.dag import Dag, StageSpec
from pipeline.errors import ArtifactError, InputNotFoundError, PipelineError, SchemaError
from pipeline.hashing import json_sha256, path_sha256, stat_of
from pipeline.lock import run_lock
from pipeline.parquet_meta import CRS_KEY, geo_columns
from pipeline.progress import TerminalBars
from pipeline.runs import RunPaths
from pipeline.scheduler import DaskMap, SchedulerSpec
from pipeline.store import STORAGE_ERRNOS, ArtifactStore, plain_json, quick_check, verify_entry
from schemas.reports.base import report_json, validate_report
from schemas.table import TableRef, read_table
from stages.common.progress import reporting

log = logging.getLogger(__name__)
PROJECT_ROOT = Path(__file__).resolve().parent.parent
PUBLISH_TMP_PREFIX = "."
"""a deliverable is copied to ``reports/<RUN>/.<name>.tmp-<id>`` and renamed into place"""


@dataclass(frozen=True)
class Freshness:
    """Whether a stage's artifacts can be reused, and why not."""

    state: str  # "up to date" | "stale" | "missing" | "disabled"
    reason: str = ""
    wall_s: float | None = None

    @property
    def ok(self) -> bool:
        return self.state == "up to date"


@dataclass(frozen=True)
class RunOptions:
    """What part of the DAG to run and how."""

    only: tuple[str, ...] = ()
    from_: str | None = None
    until: str | None = None
    force: bool = False
    downstream: bool = False
    verify: bool = False
    scheduler: SchedulerSpec = SchedulerSpec()
    progress: bool = False


@dataclass
class StageOutcome:
    stage: str
    action: str  # "ran" | "up to date"
    wall_s: float = 0.0
    reason: str = ""
    rows: dict[str, int] = field(default_factory=dict)


class Runner:
    """Executes stages of one run against its artifact store."""

    def __init__(self, paths: RunPaths, cfg: RunConfig, dag: Dag):
        self.paths = paths
        self.cfg = cfg
        self.dag = dag
        self._store: ArtifactStore | None = None
        self._code: dict[str, str] = {}

    @property
    def store(self) -> ArtifactStore:
        if self._store is None:
            self._store = ArtifactStore(self.paths.artifacts)
        return self._store

    def code(self, name: str) -> str:
        if name not in self._code:  # every stage's at once: one scan of the source tree
            mods = {n: s.module for n, s in self.dag.specs.items()}
            by_module = code_versions(mods.values(), PROJECT_ROOT)
            self._code.update({n: by_module[m] for n, m in mods.items()})
        return self._code[name]

    def params(self, spec: StageSpec) -> dict:
        return self.cfg.section(spec.config).model_dump(mode="json")

    # ------------------------------------------------------------------ status
    def check(self, name: str, verify: bool = False) -> Freshness:
        spec = self.dag[name]
        if not spec.enabled(self.cfg):
            return Freshness("disabled", "not used by this run's config")
        man = self.store.manifest(name) if self.paths.artifacts.exists() else None
        if man is None:
            return Freshness("missing", "never run")
        wall = man.get("wall_s")
        if man.get("code_version") != self.code(name):
            return Freshness("stale", "code changed", wall)
        if man.get("params_hash") != json_sha256(self.params(spec)):
            changed = _diff_keys(man.get("params", {}), self.params(spec))
            return Freshness("stale", f"parameters changed: {', '.join(changed) or 'values'}", wall)
        recorded = man.get("inputs", {})
        for inp in spec.active_inputs(self.cfg):
            rec = recorded.get(inp.arg)
            up = self.dag[inp.stage]
            if not up.enabled(self.cfg):
                if rec is None or not rec.get("absent"):
                    return Freshness("stale", f"input {inp.artifact} is no longer produced", wall)
                continue
            upm = self.store.manifest(inp.stage)
            if upm is None:
                return Freshness("stale", f"input {inp.artifact} is missing", wall)
            out = upm.get("outputs", {}).get(inp.output)
            if rec is None or out is None or rec.get("build") != upm.get("build") or rec.get("hash") != out["hash"]:
                return Freshness("stale", f"input {inp.artifact} was rebuilt", wall)
        if set(recorded) - {i.arg for i in spec.active_inputs(self.cfg)} - set(man.get("external", {})):
            return Freshness("stale", "its inputs changed", wall)
        if spec.external is not None:
            try:
                ext = spec.external(self.cfg, self.paths)
            except PipelineError as exc:
                return Freshness("stale", str(exc), wall)
            rec_ext = man.get("external", {})
            for arg, files in ext.items():
                old = rec_ext.get(arg, [])
                if [str(p) for p in files] != [o["path"] for o in old]:
                    return Freshness("stale", f"raw input {arg} now points elsewhere", wall)
                for p, o in zip(files, old):
                    st = stat_of(p)
                    if st["size"] != o["size"] or st["mtime_ns"] != o["mtime_ns"]:
                        if not verify or path_sha256(p) != o["hash"]:
                            return Freshness("stale", f"raw input {self.paths.rel(p)} changed", wall)
        d = self.store.stage_dir(name)
        for oname, entry in man.get("outputs", {}).items():
            if not (verify_entry(d, entry) if verify else quick_check(d, entry)):
                return Freshness("stale", f"output {oname} was modified or removed", wall)
        if set(o.name for o in spec.outputs) - set(man.get("outputs", {})):
            return Freshness("stale", "declares outputs the manifest lacks", wall)
        return Freshness("up to date", "", wall)

    def status(self, verify: bool = False) -> list[tuple[str, Freshness]]:
        """Every stage's freshness; a stage whose own check passes is still stale when a stage it depends on
        is stale or missing (it was built from what is now out of date)."""
        out: dict[str, Freshness] = {n: self.check(n, verify) for n in self.dag.specs}
        for name in self.dag.order(self.cfg):
            f = out[name]
            if f.state != "up to date":
                continue
            behind = [p for p in self.dag.parents(name, self.cfg) if out[p].state in ("stale", "missing")]
            if behind:
                out[name] = Freshness("stale", f"upstream {behind[0]} is stale", f.wall_s)
        return [(n, out[n]) for n in self.dag.specs]

    # ------------------------------------------------------------------ run
    def run(self, opts: RunOptions = RunOptions()) -> list[StageOutcome]:
        selected = self.dag.select(self.cfg, list(opts.only) or None, opts.from_, opts.until, opts.downstream)
        # raw inputs are checked before anything runs, so a missing bag stops the run at once
        for name in selected:
            spec = self.dag[name]
            if spec.external is not None:
                spec.external(self.cfg, self.paths)
        with run_lock(self.paths, "run"):  # one writer per run; taken once the raw inputs are known to exist
            self._clear_leftovers()
            return self._run_selected(selected, opts)

    def _clear_leftovers(self) -> None:
        """Remove what a killed run left: its stages' staging folders and half-published deliverables. Only
        under the run's lock, so nothing removed here belongs to a running process."""
        n = self.store.clear_staging()
        reports = self.paths.reports
        temps = sorted(reports.glob(f"{PUBLISH_TMP_PREFIX}*.tmp-*")) if reports.is_dir() else []
        for t in temps:
            _remove(t)
        if n or temps:
            log.info("removed %d staging folder(s) and %d temporary deliverable(s) left by an interrupted run",
                     n, len(temps))

    def _run_selected(self, selected: list[str], opts: RunOptions) -> list[StageOutcome]:
        bars = TerminalBars() if opts.progress else None
        pmap = DaskMap(opts.scheduler, bars)
        outcomes: list[StageOutcome] = []
        to_publish: list[tuple[StageSpec, bool]] = []  # published once every selected stage has passed
        started = False
        with contextlib.ExitStack() as running:
            running.callback(pmap.close)
            for name in selected:
                fresh = self.check(name, opts.verify)
                if fresh.ok and not opts.force:
                    to_publish.append((self.dag[name], True))
                    log.info("%-12s up to date", name)
                    outcomes.append(StageOutcome(name, "up to date", fresh.wall_s or 0.0))
                    continue
                if not started:
                    self._start_running(running, pmap, bars, opts)
                    started = True
                why = "forced" if fresh.ok else f"{fresh.state}: {fresh.reason}"
                log.info("%-12s running (%s)", name, why)
                if bars is not None:
                    bars.stage = name
                man = self._execute(self.dag[name], pmap, opts.scheduler)
                to_publish.append((self.dag[name], False))
                rows = {k: v["rows"] for k, v in man["outputs"].items() if "rows" in v}
                log.info("%-12s done in %.2f s %s", name, man["wall_s"],
                         " ".join(f"{k}={v}" for k, v in rows.items()))
                outcomes.append(StageOutcome(name, "ran", man["wall_s"], why, rows))
        # deliverables come only from a run that passed: a stage that fails leaves reports/<RUN>/ as it was
        for spec, only_changed in to_publish:
            self._publish(spec, only_changed=only_changed)
        return outcomes

    @staticmethod
    def _start_running(running: contextlib.ExitStack, pmap: DaskMap, bars: TerminalBars | None,
                       opts: RunOptions) -> None:
        """Before the first stage that runs (a run with every stage up to date imports no Dask and no tqdm,
        so the no-op rerun stays fast): reach the cluster, so a wrong address fails before any stage runs;
        install the progress bars, with log lines printed above them rather than through them."""
        if opts.scheduler.remote:
            pmap.client()
        if bars is not None:
            from tqdm.contrib.logging import logging_redirect_tqdm

            running.enter_context(reporting(bars))
            running.enter_context(logging_redirect_tqdm())

    def _load_inputs(self, spec: StageSpec) -> tuple[dict[str, Any], dict[str, dict]]:
        kwargs: dict[str, Any] = {}
        record: dict[str, dict] = {}
        for inp in spec.active_inputs(self.cfg):
            up = self.dag[inp.stage]
            if not up.enabled(self.cfg):
                if not inp.optional:
                    raise InputNotFoundError(f"stage {spec.name} needs {inp.artifact}, but stage {inp.stage} is "
                                             "disabled for this run")
                kwargs[inp.arg] = None
                record[inp.arg] = {"artifact": inp.artifact, "absent": True}
                continue
            man = self.store.manifest(inp.stage)
            entry = (man or {}).get("outputs", {}).get(inp.output)
            if entry is None:
                raise InputNotFoundError(
                    f"stage {spec.name} needs {inp.artifact}, which does not exist yet: run "
                    f"`orchard run {self.paths.run} --until {inp.stage}` first")
            path = self.store.output_path(inp.stage, entry)
            out = up.output(inp.output)
            if out.kind == "table":
                kwargs[inp.arg] = TableRef(str(path), out.schema) if inp.lazy else read_table(str(path), out.schema)
            elif out.kind == "json":
                import json

                try:
                    doc = json.loads(path.read_text())
                except (OSError, ValueError) as exc:
                    raise ArtifactError(f"{path}: unreadable JSON artifact {inp.artifact}: {exc}") from None
                kwargs[inp.arg] = validate_report(out.model, doc, where=str(path))
            else:
                kwargs[inp.arg] = path
            record[inp.arg] = {"artifact": inp.artifact, "hash": entry["hash"], "build": man["build"]}
        return kwargs, record

    def _execute(self, spec: StageSpec, pmap: DaskMap, sched: SchedulerSpec) -> dict:
        started = datetime.now(timezone.utc)
        t0 = time.perf_counter()
        kwargs, record = self._load_inputs(spec)
        external: dict[str, list[dict]] = {}
        if spec.external is not None:
            for arg, files in spec.external(self.cfg, self.paths).items():
                kwargs[arg] = files
                external[arg] = [{"path": str(p), **stat_of(p), "hash": path_sha256(p)} for p in files]
        kwargs["config"] = self.cfg.section(spec.config)
        if spec.parallel:
            kwargs["pmap"] = pmap
        if "run_name" in spec.extras:
            kwargs["run_name"] = self.paths.run
        if "provenance" in spec.extras:
            kwargs["provenance"] = self.provenance()
        staging = self.store.staging(spec.name)
        try:
            if spec.workdir:
                kwargs["workdir"] = staging.dir / "work"
                kwargs["workdir"].mkdir()
            result = spec.load()(**kwargs)
            self._write(spec, staging, result)
            manifest = {
                "stage": spec.name, "build": uuid.uuid4().hex, "code_version": self.code(spec.name),
                "orchard_version": __version__, "params_hash": json_sha256(self.params(spec)),
                "params": self.params(spec), "inputs": record, "external": external,
                "started_at": started.isoformat(timespec="seconds"), "scheduler": sched.describe(),
                "wall_s": round(time.perf_counter() - t0, 3),
            }
            staging.commit(manifest)
        except PipelineError as exc:
            staging.abort()
            if str(exc).startswith(f"stage {spec.name}:"):
                raise
            try:
                new = type(exc)(f"stage {spec.name}: {exc}")
            except TypeError:
                raise exc from None
            raise new from exc
        except OSError as exc:
            staging.abort()
            if exc.errno not in STORAGE_ERRNOS:
                raise
            raise ArtifactError(f"stage {spec.name}: {exc.strerror}{f': {exc.filename}' if exc.filename else ''}; "
                                f"its partial outputs were discarded and the previous artifacts are unchanged"
                                ) from exc
        except BaseException:
            staging.abort()
            raise
        return self.store.manifest(spec.name)

    def _write(self, spec: StageSpec, staging, result) -> None:
        outs = {o.name: o for o in spec.outputs}
        tables = {n: o.schema for n, o in outs.items() if o.kind == "table"}
        items: Iterator[tuple[str, Any]]
        items = iter(result.items()) if isinstance(result, Mapping) else iter(result)
        seen: set[str] = set()
        streamed = not isinstance(result, Mapping)
        for name, value in items:
            out = outs.get(name)
            if out is None:
                raise SchemaError(f"stage {spec.name} returned undeclared output {name!r}")
            if out.kind == "table":
                if not isinstance(value, (pa.Table, pa.RecordBatch)):
                    raise SchemaError(f"stage {spec.name} output {name!r} must be an Arrow table, got "
                                      f"{type(value).__name__}")
                value = self._with_crs(value, out.schema)
                if streamed:
                    staging.append_table(name, value, out.schema)
                else:
                    staging.write_table(name, value, out.schema)
            elif out.kind == "json":
                where = f"{spec.name}/{name}.json"
                report = validate_report(out.model, plain_json(value, where), where=where)
                staging.write_json(name, report_json(report))
            else:
                staging.add_file(name, Path(value))
            seen.add(name)
        staging.close_tables(tables)
        missing = set(outs) - seen - set(tables)
        if missing:
            raise SchemaError(f"stage {spec.name} did not produce output(s) {sorted(missing)}")

    def _with_crs(self, table, schema):
        """A table with WKB geometry columns, tagged with the run's projected CRS (``georef.json``'s crs_epsg) so
        its GeoParquet metadata names the CRS (:mod:`pipeline.parquet_meta`); other tables unchanged."""
        if not geo_columns(schema) or CRS_KEY in (table.schema.metadata or {}):
            return table
        man = self.store.manifest("georef")
        entry = (man or {}).get("outputs", {}).get("georef")
        if entry is None:
            return table
        import json

        try:
            epsg = json.loads(self.store.output_path("georef", entry).read_text()).get("crs_epsg")
        except (OSError, ValueError):
            return table
        if epsg is None:
            return table
        return table.replace_schema_metadata({**(table.schema.metadata or {}), CRS_KEY: str(int(epsg)).encode()})

    def _publish(self, spec: StageSpec, only_changed: bool = False) -> None:
        """Copy published outputs into reports/<RUN>/ (each file atomically; ``only_changed``: where missing or
        differing). Called only after every selected stage of the run has passed."""
        import os
        import shutil

        if not any(o.publish for o in spec.outputs):
            return
        man = self.store.manifest(spec.name) or {}
        for out in spec.outputs:
            if not out.publish:
                continue
            src = self.store.output_path(spec.name, man["outputs"][out.name])
            self.paths.reports.mkdir(parents=True, exist_ok=True)
            dst = self.paths.reports / src.name
            if only_changed and dst.exists() and stat_of(dst) == stat_of(src):
                continue
            tmp = dst.with_name(f"{PUBLISH_TMP_PREFIX}{dst.name}.tmp-{uuid.uuid4().hex[:8]}")
            try:
                if src.is_dir():
                    shutil.copytree(src, tmp)
                    if dst.exists():
                        shutil.rmtree(dst)
                else:
                    shutil.copy2(src, tmp)
                os.replace(tmp, dst)
            except BaseException as exc:  # a full disk, an interrupt: no half-copied hidden file stays behind
                _remove(tmp)
                if isinstance(exc, OSError) and exc.errno in STORAGE_ERRNOS:
                    raise ArtifactError(
                        f"stage {spec.name}: its artifacts are committed, but publishing {dst.name} into "
                        f"{self.paths.rel(self.paths.reports)}/ failed: {exc.strerror}; the deliverable there is "
                        f"the previous one (the next run publishes it again)") from exc
                raise

    def provenance(self) -> dict:
        """What produced this run: versions, config, and every stage's manifest summary."""
        stages = {}
        for name in self.dag.order(self.cfg):
            man = self.store.manifest(name)
            if man is None:
                continue
            stages[name] = {k: man.get(k) for k in ("build", "code_version", "params_hash", "started_at", "wall_s",
                                                     "scheduler")}
            stages[name]["inputs"] = {k: v.get("hash") for k, v in man.get("inputs", {}).items()}
            stages[name]["external"] = {k: [e["hash"] for e in v] for k, v in man.get("external", {}).items()}
            stages[name]["outputs"] = {k: v["hash"] for k, v in man.get("outputs", {}).items()}
        return {"run": self.paths.run, "orchard_version": __version__,
                "config": self.cfg.model_dump(mode="json"), "stages": stages}


def _remove(path: Path) -> None:
    """Delete a file or folder if it exists, never raising (clean-up on the way out of an error)."""
    import shutil

    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    except OSError:
        log.warning("could not remove the temporary %s", path)


def _diff_keys(old: dict, new: dict, prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            keys += _diff_keys(a, b, f"{prefix}{k}.")
        elif a != b:
            keys.append(f"{prefix}{k}")
    return keys
