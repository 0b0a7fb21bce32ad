"""The command line's parser and argument types: values that cannot be meant (``--workers -3``, ``--iou nan``,
``--limit 0``, ``--scheduler bogus``) are refused before anything runs, as one line with exit status 1 like
every known error (argparse's own status 2 means a bug in this CLI)."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable

from pipeline.errors import UsageError

SCHEDULER_NAMES = ("threads", "processes", "synchronous", "local-cluster")
"""local Dask schedulers; anything else must be a scheduler address"""
SCHEDULER_ADDRESS = re.compile(r"(tcp|tls|inproc|ucx|ws|wss)://[^\s/]+")
"""a Dask scheduler address, e.g. tcp://10.0.0.5:8786"""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors raise :class:`UsageError` (one line, exit 1) instead of exiting 2."""

    def error(self, message: str):
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def _int_at_least(low: int, text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text[:40]!r} is not an integer") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be at least {low}, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer of at least 1 (a count: workers, images, a stride)."""
    return _int_at_least(1, text)


def non_negative_int(text: str) -> int:
    """An integer of at least 0 (a seed; a worker count where 0 means 'one per core')."""
    return _int_at_least(0, text)


def finite_float(low: float | None = None, high: float | None = None) -> Callable[[str], float]:
    """A type accepting a finite float within ``[low, high]`` (either bound may be open: ``None``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text[:40]!r}")
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"must be within [{low}, {high}], got {value}")
        return value

    parse.__name__ = "number"  # argparse names the type in its 'invalid ... value' message
    return parse


def scheduler(text: str) -> str:
    """A local scheduler name or a Dask scheduler address."""
    if text in SCHEDULER_NAMES or SCHEDULER_ADDRESS.fullmatch(text):
        return text
    raise argparse.ArgumentTypeError(f"{text[:60]!r} is neither one of {', '.join(SCHEDULER_NAMES)} nor a "
                                     f"scheduler address such as tcp://host:8786")
