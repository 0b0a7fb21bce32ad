"""How a stage reports the progress of a long loop without knowing who shows it.

A stage (or the library it wraps) calls ``report(done, total)`` from :func:`tracked`; the engine installs a
:class:`Reporter` for the run (terminal bars) with :func:`reporting`. With none installed, as in tests, in
library use and on Dask workers, reporting does nothing. Progress only observes the work: no result depends
on it, so an artifact is byte-identical with progress shown or not.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Protocol


class Bar(Protocol):
    """One progress display: ``update(n)`` adds ``n`` items done, ``close()`` ends it (a ``tqdm`` bar is one)."""

    def update(self, n: int = 1) -> object: ...

    def close(self) -> None: ...


class Reporter(Protocol):
    """Makes a :class:`Bar` for ``total`` items (``None``: unknown) of kind ``unit``, labelled ``label``."""

    def __call__(self, label: str, total: int | None, unit: str) -> Bar: ...


_lock = threading.Lock()
_reporter: list[Reporter] = []
"""the installed reporter (at most one), shared by the threads of a run's partitions"""


@contextmanager
def reporting(reporter: Reporter) -> Iterator[None]:
    """Install ``reporter`` for the duration of the block (the engine does, around a run's stages)."""
    with _lock:
        _reporter.append(reporter)
    try:
        yield
    finally:
        with _lock:
            _reporter.remove(reporter)


@contextmanager
def tracked(label: str, unit: str = "it") -> Iterator[Callable[[int, int | None], None]]:
    """Yield ``report(done, total)``: the loop's items done so far out of ``total``; the bar opens on the first
    report and closes when the block ends."""
    with _lock:
        reporter = _reporter[-1] if _reporter else None
    if reporter is None:
        yield _ignore
        return
    bar: list[Bar] = []
    shown = [0]

    def report(done: int, total: int | None) -> None:
        if not bar:
            bar.append(reporter(label, total, unit))
        if done > shown[0]:
            bar[0].update(done - shown[0])
            shown[0] = done

    try:
        yield report
    finally:
        if bar:
            bar[0].close()


def _ignore(done: int, total: int | None) -> None:
    return None
