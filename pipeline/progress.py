"""Progress bars of a run on the terminal: the engine's reporter for :mod:`stages.common.progress`, and when to draw.

Bars (tqdm: items done/total, rate, ETA) go to stderr only when it is a terminal and no CI system is named
by the ``CI`` environment variable (CI logs keep one line per event), and never with ``--no-progress``.
Each bar is labelled with the running stage; it is removed when its loop ends, so the log keeps only the
engine's one line per stage. tqdm is imported when the first bar opens: a no-op rerun never loads it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from typing import TextIO

from stages.common.progress import Bar

CI_OFF = ("", "0", "false", "no")
"""values of ``CI`` that do not mean a CI system (unset, or switched off)"""


def wanted(no_progress: bool, stream: TextIO | None = None, env: Mapping[str, str] | None = None) -> bool:
    """Whether a run draws progress bars on ``stream`` (default stderr)."""
    stream = sys.stderr if stream is None else stream
    env = os.environ if env is None else env
    if no_progress or env.get("CI", "").strip().lower() not in CI_OFF:
        return False
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


class TerminalBars:
    """A :class:`stages.common.progress.Reporter` drawing tqdm bars on ``stream``, each labelled with :attr:`stage`."""

    def __init__(self, stream: TextIO | None = None):
        self.stream = stream
        self.stage = ""
        """the stage now running (the engine sets it), the first word of every bar"""

    def __call__(self, label: str, total: int | None, unit: str) -> Bar:
        from tqdm import tqdm

        return tqdm(total=total, desc=f"{self.stage} {label}".strip(), unit=unit, leave=False,
                    file=self.stream if self.stream is not None else sys.stderr, mininterval=0.5,
                    dynamic_ncols=True)
