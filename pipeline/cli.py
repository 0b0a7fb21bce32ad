"""The ``orchard`` command line: a thin shell over the engine.

Known errors (:class:`PipelineError`, a malformed command line, a full or read-only disk) are printed as
one line and exit with status 1; an interrupt (Ctrl-C) exits 130 with one line; anything else is a bug and
shows its traceback (status 2).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from pipeline.argtypes import Parser, positive_int, scheduler
from pipeline.errors import PipelineError
from pipeline.store import STORAGE_ERRNOS

log = logging.getLogger("orchard")

EPILOG = """examples:
  orchard run demo                         run every stage that is not up to date
  orchard run demo --only georef           rerun one stage (if stale; --force to insist)
  orchard run demo --only detect --downstream --force
  orchard run demo --from track --until refine
  orchard run demo --scheduler tcp://10.0.0.5:8786
  orchard status demo                      each stage: up to date / stale (why) / missing
  orchard config demo                      the effective config, defaults filled in
  orchard sim tiny --out /tmp/tiny --preview
  orchard sim-calib-board /tmp/calib && orchard calibrate-extrinsic /tmp/calib --out extrinsic.yaml
"""


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--root", type=Path, default=Path.cwd(), help="project root holding data/ and reports/ "
                   "(default: the current folder)")


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog="orchard", description="Orchard yield-mapping pipeline.", epilog=EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    ap.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run the DAG of a run (stages that are not up to date)",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", metavar="RUN", help="run name: data/runs/RUN.yaml")
    p.add_argument("--only", action="append", default=[], metavar="STAGE",
                   help="run only this stage (repeatable or comma-separated)")
    p.add_argument("--from", dest="from_", metavar="STAGE", help="this stage and everything downstream of it")
    p.add_argument("--until", metavar="STAGE", help="this stage and everything upstream of it")
    p.add_argument("--force", action="store_true", help="rerun the selected stages even if up to date")
    p.add_argument("--downstream", action="store_true", help="with --only: also the stages depending on it")
    p.add_argument("--verify", action="store_true", help="re-hash artifacts instead of comparing size/mtime")
    p.add_argument("--scheduler", type=scheduler, metavar="ADDR", help="threads (default), processes, synchronous, "
                   "local-cluster, or a Dask scheduler address such as tcp://host:8786")
    p.add_argument("--workers", type=positive_int, metavar="N", help="Dask workers (default: CPU count)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (they are drawn only when stderr "
                   "is a terminal and CI is not set)")
    _common(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("status", help="freshness of every stage of a run")
    p.add_argument("run", metavar="RUN")
    p.add_argument("--verify", action="store_true", help="re-hash artifacts")
    _common(p)
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("config", help="print the effective config of a run")
    p.add_argument("run", metavar="RUN")
    _common(p)
    p.set_defaults(func=cmd_config)

    p = sub.add_parser("stages", help="list the stages: inputs, outputs, config section")
    p.add_argument("run", metavar="RUN", nargs="?", help="show only the stages enabled for this run")
    _common(p)
    p.set_defaults(func=cmd_stages)

    p = sub.add_parser("clean", help="delete a run's artifacts and reports (keeps its config and raw data)")
    p.add_argument("run", metavar="RUN")
    p.add_argument("--stage", action="append", default=[], help="delete only this stage's artifacts")
    _common(p)
    p.set_defaults(func=cmd_clean)

    import importlib

    from pipeline.commands import COMMANDS

    for mod in COMMANDS:
        importlib.import_module(f"pipeline.commands.{mod}").register(sub)
    return ap


def _load(args):
    from pipeline.config import load_run_config
    from pipeline.graph import DAG
    from pipeline.runner import Runner
    from pipeline.runs import RunPaths

    paths = RunPaths(args.root, args.run)
    cfg = load_run_config(paths)
    return Runner(paths, cfg, DAG)


def cmd_run(args) -> int:
    from pipeline.progress import wanted as progress_wanted
    from pipeline.runner import RunOptions
    from pipeline.scheduler import SchedulerSpec

    runner = _load(args)
    only = tuple(s for item in args.only for s in item.split(",") if s)
    opts = RunOptions(only=only, from_=args.from_, until=args.until, force=args.force, downstream=args.downstream,
                      verify=args.verify, scheduler=SchedulerSpec(args.scheduler, args.workers),
                      progress=progress_wanted(args.no_progress))
    outcomes = runner.run(opts)
    ran = [o for o in outcomes if o.action == "ran"]
    print(f"run {runner.paths.run}: {len(ran)} stage(s) ran, {len(outcomes) - len(ran)} up to date")
    for o in outcomes:
        print(f"  {o.stage:<12} {o.action:<11} {o.wall_s:8.2f} s  {o.reason}")
    partial = bool(opts.only or opts.from_ or opts.until)  # a whole run leaves nothing stale
    stale = [(n, f) for n, f in runner.status() if f.state in ("stale", "missing")] if partial else []
    if stale:
        # a partial run (--only, --until) leaves stages after it stale: the deliverables are then older
        print(f"not up to date: {', '.join(f'{n} ({f.reason})' for n, f in stale)}")
        print(f"the deliverables in {runner.paths.rel(runner.paths.reports)}/ are from an older build; "
              f"`orchard run {runner.paths.run}` brings them up to date")
    elif runner.paths.reports.is_dir() and any(runner.paths.reports.iterdir()):
        print(f"deliverables: {runner.paths.rel(runner.paths.reports)}/")
        for f in sorted(runner.paths.reports.iterdir()):
            if not f.name.startswith("."):
                print(f"  {runner.paths.rel(f)}")
    return 0


def cmd_status(args) -> int:
    runner = _load(args)
    print(f"run {runner.paths.run} ({runner.paths.rel(runner.paths.artifacts)})")
    for name, f in runner.status(verify=args.verify):
        wall = f"{f.wall_s:8.2f} s" if f.wall_s is not None else " " * 10
        why = f" ({f.reason})" if f.reason and f.state != "missing" else ""
        print(f"  {name:<12} {wall}  {f.state}{why}")
    return 0


def cmd_config(args) -> int:
    from pipeline.config import dump_config

    runner = _load(args)
    sys.stdout.write(f"# effective config of run {runner.paths.run} ({runner.paths.rel(runner.paths.config)})\n")
    sys.stdout.write(dump_config(runner.cfg))
    return 0


def cmd_stages(args) -> int:
    from pipeline.graph import DAG

    cfg = _load(args).cfg if args.run else None
    for name, spec in DAG.specs.items():
        if cfg is not None and not spec.enabled(cfg):
            continue
        ins = ", ".join(i.artifact for i in (spec.active_inputs(cfg) if cfg else spec.inputs)) or "raw inputs"
        outs = ", ".join(o.name for o in spec.outputs)
        print(f"{name:<12} [{spec.config}]  in: {ins}\n{'':<12}  out: {outs}")
    return 0


def cmd_clean(args) -> int:
    import shutil

    from pipeline.graph import DAG
    from pipeline.runs import RunPaths

    paths = RunPaths(args.root, args.run)
    # stage names go through the DAG (former names resolve; anything else is an error, never a path)
    targets = [paths.artifacts / DAG.resolve(s) for s in args.stage] if args.stage else [paths.artifacts, paths.reports]
    for t in targets:
        _check_inside_run(t, paths)
    from pipeline.lock import run_lock

    with run_lock(paths, "clean"):
        for t in targets:
            if t.exists():
                shutil.rmtree(t)
                print(f"removed {paths.rel(t)}")
    return 0


def _check_inside_run(target: Path, paths) -> None:
    """Refuse to delete anything that is not the run's artifacts or reports folder or a folder inside them."""
    from pipeline.errors import ConfigError

    t = target.resolve()
    for base in (paths.artifacts.resolve(), paths.reports.resolve()):
        if t == base or base in t.parents:
            return
    raise ConfigError(f"refusing to delete {target}: it is not inside {paths.rel(paths.artifacts)} or "
                      f"{paths.rel(paths.reports)}")


def setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.INFO if verbose < 2 else logging.DEBUG)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname).1s %(name)s: %(message)s", datefmt="%H:%M:%S",
                        stream=sys.stderr)
    if verbose < 2:
        for noisy in ("distributed", "numexpr", "matplotlib", "PIL", "fiona", "rasterio", "pyogrio", "faiss"):
            logging.getLogger(noisy).setLevel(logging.WARNING)


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        setup_logging(args.verbose, args.quiet)
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # inside the handlers: a reader gone before the last buffered write is seen here
        return status
    except PipelineError as exc:
        print(f"orchard: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        return _reader_gone()
    except OSError as exc:
        if exc.errno not in STORAGE_ERRNOS:
            return _bug()
        where = f": {exc.filename}" if exc.filename else ""
        print(f"orchard: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("orchard: interrupted; finished stages are kept, the interrupted one left nothing",
              file=sys.stderr)
        return 130
    except Exception:  # a bug: the whole traceback, and a status that says so (the module docstring)
        return _bug()


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (a message quoting a multi-line value keeps it escaped)."""
    return " ".join(str(exc).splitlines())


def _reader_gone() -> int:
    """The reader of standard output went away (``orchard status RUN | head``): stop quietly, as ``cat`` does.

    Standard output is pointed at the null device so that the interpreter's last flush at exit cannot raise
    again; the status is the shell's for a command killed by SIGPIPE (128 + 13).
    """
    import os

    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 141


def _bug() -> int:
    import traceback

    traceback.print_exc()
    print("orchard: internal error (a bug; please report it with the traceback above)", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
