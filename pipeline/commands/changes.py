"""``orchard changes A B``: run B of a block compared with run A of the same block, apple by apple."""

from __future__ import annotations

import argparse
from pathlib import Path

EPILOG = """examples:
  orchard changes calib calib_d20
  orchard changes first later --root /data/orchard

Both runs must have run up to their yield stage (`orchard run RUN --until yieldmap`). Run B's apples are
aligned onto run A's (block yaw and shift held near zero by GNSS, then a local offset field), matched one to
one by position and size, and every apple is matched, gone, new, or unseen where the other date's drive did
not look. Writes reports/B/apple_changes.parquet, .gpkg (styled by status) and .json; for two twins the JSON
has a truth section (re-identification precision and recall, growth error).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("changes", help="compare two dates of one block apple by apple (matched, gone, new, "
                              "growth)", epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_a", metavar="A", help="the earlier run of the block")
    p.add_argument("run_b", metavar="B", help="the later run of the same block")
    p.add_argument("--root", type=Path, default=Path("."), help="project root (default: the current folder)")
    p.set_defaults(func=cmd_changes)


def cmd_changes(args) -> int:
    from pipeline.changes import compare, write_outputs
    from pipeline.errors import ConfigError
    from pipeline.runs import RunPaths
    from stages.changes import ChangesConfig

    if args.run_a == args.run_b:
        raise ConfigError(f"changes: A and B are both {args.run_a!r}; name two runs of the block")
    comparison = compare(args.root, args.run_a, args.run_b, ChangesConfig())
    files = write_outputs(args.root, args.run_b, comparison)
    report = comparison.report
    c = report.counts
    print(f"{args.run_b} against {args.run_a}: {c.matched} matched, {c.gone} gone, {c.new} new, {c.unseen_on_b} "
          f"unseen on {args.run_b}, {c.unseen_on_a} unseen on {args.run_a}; block yaw {report.alignment.yaw_deg:.3f} "
          f"deg, median growth {report.growth.median_mm or float('nan'):.1f} mm")
    if report.truth is not None:
        t = report.truth
        print(f"truth: re-identification precision {t.precision or float('nan'):.3f}, recall "
              f"{t.recall or float('nan'):.3f} over {t.apples_on_both} apples on both dates; growth MAE "
              f"{t.growth_mae_mm or float('nan'):.2f} mm (bias {t.growth_bias_mm or float('nan'):+.2f}) against a "
              f"true {t.true_growth_median_mm or float('nan'):.2f} mm")
    paths = RunPaths(args.root, args.run_b)
    for f in files:
        print(f"  {paths.rel(f)}")
    return 0
