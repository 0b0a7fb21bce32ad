"""Dask scheduling of a stage's partitions: local threads/processes by default, or a cluster.

The engine hands a stage a :class:`DaskMap` as its ``pmap``. The local default
needs no cluster start-up; ``--scheduler tcp://host:8786`` (or Dask's
``scheduler-address`` config) sends partitions to an existing Dask cluster,
``--scheduler local-cluster`` starts a ``LocalCluster`` of ``--workers``
processes for the run. Stage functions must be importable on the workers
(install the project there) and read shared paths for lazy tables. Connecting
to an address gives up after Dask's ``distributed.comm.timeouts.connect``
(30 s by default) with one line naming the address.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

from pipeline.errors import SchedulerError
from stages.common.progress import Reporter

log = logging.getLogger(__name__)
T = TypeVar("T")
R = TypeVar("R")

LOCAL = ("threads", "processes", "synchronous")


@dataclass(frozen=True)
class SchedulerSpec:
    """Which Dask scheduler to use and how many workers."""

    scheduler: str | None = None
    """threads (default), processes, synchronous, local-cluster, or a scheduler address tcp://host:port"""
    workers: int | None = None
    """worker threads/processes for the local schedulers (default: CPU count)"""

    def resolved(self) -> tuple[str, int]:
        import dask

        name = self.scheduler or dask.config.get("scheduler-address", None) or "threads"
        workers = self.workers or os.cpu_count() or 1
        return name, workers

    @property
    def remote(self) -> bool:
        """Whether the scheduler is an address of a running cluster (not a local scheduler)."""
        return self.resolved()[0] not in LOCAL + ("local-cluster",)

    def describe(self) -> str:
        name, workers = self.resolved()
        return f"{name}:{workers}" if name in LOCAL + ("local-cluster",) else name


def _one_native_thread_per_task(name: str) -> contextlib.AbstractContextManager:
    """BLAS, OpenMP and OpenCV limited to one thread while local Dask threads run partitions, as a Dask worker's
    nanny limits them (``OMP_NUM_THREADS=1`` etc.): a partition then computes with the same native kernels and
    thread partitioning on the threaded default and on a cluster, two tasks do not oversubscribe the cores, and
    one worker uses one core. The limit of a pthreads-threaded BLAS (NumPy's, SciPy's) and OpenCV's thread
    count are process-wide, so they are set once around the whole map and restored after. An OpenMP setting
    belongs to the calling thread and does not reach Dask's threads: stages that call OpenMP code pin it in
    their own thread (``stages.common.ground``). The processes scheduler's workers are separate processes and
    keep their own settings."""
    if name != "threads":
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits

    stack = contextlib.ExitStack()
    stack.enter_context(_opencv_threads(1))  # first: importing OpenCV may load a BLAS the limit must see
    stack.enter_context(threadpool_limits(limits=1))
    return stack


@contextlib.contextmanager
def _opencv_threads(n: int):
    """OpenCV's worker threads set to ``n`` inside the block (its own pool: ``threadpoolctl`` does not see it),
    and restored after."""
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(n)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


class DaskMap:
    """A :class:`stages.parallel.PartitionMap` running each item as a Dask task.

    The distributed client (or local cluster) is created on first use, so a run
    in which every stage is up to date starts nothing. With ``bars`` (a
    :class:`stages.common.progress.Reporter`), every map of more than one item shows a
    bar of its partitions done.
    """

    def __init__(self, spec: SchedulerSpec, bars: Reporter | None = None):
        self.spec = spec
        self.bars = bars
        self._client = None
        self._cluster = None

    def __call__(self, fn: Callable[[T], R], items: Sequence[T], /) -> list[R]:
        items = list(items)
        name, workers = self.spec.resolved()
        if len(items) <= 1 or name == "synchronous":
            return [fn(x) for x in items]
        if name in ("threads", "processes"):
            import dask

            tasks = [dask.delayed(fn, pure=False)(x) for x in items]
            with self._progress(len(items)), _one_native_thread_per_task(name):
                return list(dask.compute(*tasks, scheduler=name, num_workers=workers))
        client = self.client()
        futures = client.map(fn, items, pure=False)
        if self.bars is not None:
            from distributed import as_completed

            bar = self.bars("partitions", len(futures), "part")
            try:
                for _ in as_completed(futures):
                    bar.update(1)
            finally:
                bar.close()
        return client.gather(futures)

    def client(self):
        if self._client is None:
            import dask
            from distributed import Client, LocalCluster

            name, workers = self.spec.resolved()
            timeout = dask.config.get("distributed.comm.timeouts.connect")
            try:
                if name == "local-cluster":
                    self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                 dashboard_address=None)
                    self._client = Client(self._cluster, timeout=timeout)
                else:
                    self._client = Client(name, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                self.close()
                what = ("start a local Dask cluster" if name == "local-cluster"
                        else f"reach the Dask scheduler {name}")
                raise SchedulerError(f"cannot {what} within {timeout}: {type(exc).__name__}: "
                                     f"{' '.join(str(exc).split())[:200]}") from None
            log.info("dask: connected to %s", self._client.scheduler.address)
        return self._client

    def _progress(self, total: int):
        import contextlib

        if self.bars is None:
            return contextlib.nullcontext()
        from dask.callbacks import Callback

        bars = self.bars

        class _Bar(Callback):
            def _start(self, dsk):
                self.bar = bars("partitions", total, "part")

            def _posttask(self, key, result, dsk, state, id):
                self.bar.update(1)

            def _finish(self, dsk, state, errored):
                self.bar.close()

        return _Bar()

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None
