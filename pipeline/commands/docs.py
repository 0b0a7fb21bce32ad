"""``orchard docs data``: write (or check) the generated data dictionary ``docs/DATA.md``."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser("docs", help="generate documentation from the code (the data dictionary)")
    p.add_argument("what", choices=("data",), help="data: docs/DATA.md from the table schemas in schemas/")
    p.add_argument("--out", type=Path, default=Path("docs/DATA.md"), help="output file (default docs/DATA.md)")
    p.add_argument("--check", action="store_true", help="only check that the file is current (exit 1 if not)")
    p.set_defaults(func=cmd_docs)


def cmd_docs(args: argparse.Namespace) -> int:
    from pipeline.data_dictionary import render
    from pipeline.errors import ConfigError

    text = render()
    out: Path = args.out
    if args.check:
        current = out.read_text(encoding="utf-8") if out.exists() else ""
        if current != text:
            raise ConfigError(f"{out}: the data dictionary is out of date; run `orchard docs data`")
        log.info("%s is current", out)
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    log.info("wrote %s (%d lines)", out, text.count("\n"))
    return 0
