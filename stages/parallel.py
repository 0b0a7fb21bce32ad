"""How a stage runs its heavy work in partitions without knowing about Dask.

A stage that can split its work takes a ``pmap`` argument: a callable that
applies a module-level (picklable) function to each item of a sequence and
returns the results in order. The engine passes one backed by Dask tasks;
tests and callers outside the engine use :func:`serial_map`.
"""

from __future__ import annotations

from typing import Callable, Protocol, Sequence, TypeVar

T = TypeVar("T")
R = TypeVar("R")


class PartitionMap(Protocol):
    """Apply ``fn`` to every item, possibly in parallel, and return results in item order."""

    def __call__(self, fn: Callable[[T], R], items: Sequence[T], /) -> list[R]: ...


def serial_map(fn: Callable[[T], R], items: Sequence[T], /) -> list[R]:
    """The in-process default: a plain ordered map."""
    return [fn(item) for item in items]


def chunk_ranges(n: int, size: int) -> list[tuple[int, int]]:
    """Split ``range(n)`` into consecutive ``(start, stop)`` chunks of at most ``size``."""
    size = max(1, int(size))
    return [(s, min(n, s + size)) for s in range(0, n, size)]
