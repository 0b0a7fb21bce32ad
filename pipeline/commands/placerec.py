"""``orchard placerec query RUN --against REF``: every keyframe of RUN against REF's place-recognition index."""

from __future__ import annotations

import argparse
from pathlib import Path

EPILOG = """examples:
  orchard placerec query later --against first
  orchard placerec query later --against first --top-k 10 --out /tmp/pairs.parquet

Both runs must have run their placerec stage (`orchard run RUN`); nothing is recomputed: RUN's descriptors
table is searched in REF's FAISS index. The pairs (query keyframe, reference keyframe, stamps, distance,
rank) go to reports/RUN/placerec_candidates_REF.parquet unless --out names a file. The same query runs inside
the pipeline when RUN's config sets placerec.reference_run: REF.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("placerec", help="place recognition across runs (query one run against another)",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="placerec_command", required=True, metavar="COMMAND")
    q = sub.add_parser("query", help="top-k candidates of RUN's keyframes in REF's index",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    q.add_argument("run", metavar="RUN", help="the run whose keyframes are queried")
    q.add_argument("--against", required=True, metavar="REF", help="the reference run whose index is searched")
    q.add_argument("--top-k", type=int, metavar="K", help="candidates per keyframe (default: RUN's placerec.top_k)")
    q.add_argument("--out", type=Path, metavar="FILE", help="where to write the candidate pairs (Parquet)")
    q.add_argument("--root", type=Path, default=Path("."), help="project root (default: the current folder)")
    q.set_defaults(func=cmd_query)


def cmd_query(args) -> int:
    import pyarrow.parquet as pq

    from pipeline.config import load_run_config
    from pipeline.errors import ConfigError
    from pipeline.graph import placerec_files
    from pipeline.runs import RunPaths
    from stages.placerec.stage import (
        candidate_table,
        described_from_table,
        query_reference,
    )

    paths = RunPaths(args.root, args.run)
    cfg = load_run_config(paths).placerec
    if args.top_k is not None:
        if args.top_k < 1:
            raise ConfigError(f"--top-k {args.top_k}: the number of candidates must be at least 1")
        cfg = cfg.model_copy(update={"top_k": args.top_k})
    if args.against == args.run:
        raise ConfigError(f"--against {args.against!r} is the queried run itself; name another run of the block")
    own = placerec_files(paths, args.run, "the queried run")
    ref = placerec_files(paths, args.against, "--against")
    desc, stamp = described_from_table(own[0], cfg)
    m, ref_stamp, entries, ms = query_reference(cfg, desc, ref[0], ref[1])
    table = candidate_table(m, stamp, ref_stamp)
    out = args.out or paths.reports / f"placerec_candidates_{args.against}.parquet"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    pq.write_table(table, tmp)
    tmp.replace(out)
    print(f"{len(stamp)} keyframes of {args.run} against {entries} of {args.against}: top-{cfg.top_k}, "
          f"{ms:.3f} ms per query")
    print(f"candidates: {paths.rel(out)} ({table.num_rows} pairs)")
    return 0
