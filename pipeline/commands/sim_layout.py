"""``orchard sim-layout TRUTH --out layout.csv``: the twin's planting plan as the layout file a grower would have."""

from __future__ import annotations

from pathlib import Path

EPILOG = """example:
  orchard sim-layout data/artifacts/demo/simulate/work/truth --out data/raw/demo/layout.csv
then point the run config at it:  yieldmap: {rows: {layout: layout.csv}}
"""


def register(subparsers) -> None:
    import argparse

    p = subparsers.add_parser("sim-layout", help="write a synthetic twin's planting plan as a layout CSV",
                              description="Write the twin's block layout (every row and tree, fruitless ones "
                                          "included, WGS84 trunk positions and trunk diameters) as the CSV layout "
                                          "file yieldmap.rows.layout reads.",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("truth", type=Path, metavar="TRUTH", help="the twin's truth folder (scene.json, trees.parquet)")
    p.add_argument("--out", type=Path, required=True, metavar="CSV", help="the layout CSV to write")
    p.add_argument("--form", choices=("trees", "rows"), default="trees",
                   help="one line per tree (default, with trunk diameters) or per row (first and last tree, count)")
    p.set_defaults(func=cmd_sim_layout)


def cmd_sim_layout(args) -> int:
    from sim.planting import write_planting_plan

    print(f"layout: {write_planting_plan(args.truth, args.out, args.form)}")
    return 0
