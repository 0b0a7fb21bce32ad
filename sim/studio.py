"""Rendering chunks of the recording (camera frames and LiDAR scans), in this process or in worker processes.

A chunk is a run of consecutive frames plus the scans stamped in the same
time window. Every random draw is keyed by frame or scan index, so results
do not depend on how the work is split or how many processes share it.
Workers are started with ``spawn`` (no inherited ray-casting state) and each
rebuilds the world from the parameters and the seed.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator

import numpy as np
from scipy.spatial import cKDTree

from schemas.errors import StageError
from schemas.ground_truth import HIDDEN_LISTING_RANGE_M
from sim.appearance import make_appearance
from sim.canopy_light import CanopyLight
from sim.lidar import Lidar, LidarScan
from sim.params import SimParams
from sim.render import Renderer
from sim.scene import Scene
from sim.visibility import FrameBoxes, frame_boxes
from sim.world import World, build_world

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FrameOut:
    frame_id: int
    jpeg: bytes
    boxes: FrameBoxes


@dataclass(frozen=True)
class ScanOut:
    scan_id: int
    scan: LidarScan


@dataclass(frozen=True)
class Chunk:
    """Frames ``[f0, f1)`` and scans ``[s0, s1)`` rendered together."""

    f0: int
    f1: int
    s0: int
    s1: int


@dataclass(frozen=True)
class ChunkOut:
    chunk: Chunk
    frames: list[FrameOut]
    scans: list[ScanOut]


def plan_chunks(world: World, frames_per_chunk: int) -> list[Chunk]:
    """Split the recording into chunks; chunk ``k`` owns the scans stamped before chunk ``k + 1``'s first frame."""
    n = len(world.frame_stamps)
    starts = list(range(0, n, max(frames_per_chunk, 1)))
    bounds = [world.frame_stamps[s] for s in starts[1:]]
    scan_cut = np.searchsorted(world.scan_stamps, bounds, side="left").tolist()
    s_lo = [0] + scan_cut
    s_hi = scan_cut + [len(world.scan_stamps)]
    return [Chunk(f0, min(f0 + frames_per_chunk, n), a, b) for f0, a, b in zip(starts, s_lo, s_hi)]


class Studio:
    """Ray-casting scene, renderer and LiDAR of one world."""

    def __init__(self, world: World, nthreads: int = 0):
        import cv2

        self.world = world
        self.nthreads = nthreads
        if nthreads:
            cv2.setNumThreads(nthreads)
        o = world.orchard
        self.scene = Scene(o, nthreads=nthreads)
        light = CanopyLight(o.frame, o.rows, o.terrain, world.sun, world.seed)
        self.renderer = Renderer(self.scene, o, make_appearance(o, world.seed), light, world.camera,
                                 world.params.camera, world.seed, noise_seed=world.recording_seed)
        self.lidar = Lidar(self.scene, o, world.params.lidar, world.recording_seed)
        self.apple_tree = cKDTree(o.apples.centre) if o.apples.n else None

    def _boxes(self, apple_buf: np.ndarray, T_wc: np.ndarray) -> FrameBoxes:
        o = self.world.orchard
        if self.apple_tree is None:
            cand = np.zeros(0, np.int64)
        else:
            cand = np.asarray(sorted(self.apple_tree.query_ball_point(T_wc[:3, 3], HIDDEN_LISTING_RANGE_M)), np.int64)
        return frame_boxes(apple_buf, self.world.camera, T_wc, o.apples.centre, o.apples.radius, cand,
                           self.world.params.truth)

    def blur(self, t: float) -> tuple[float, float]:
        """Image motion [px] during the exposure around ``t`` of the scene point on the optical axis at the row."""
        w = self.world
        e = w.params.camera.exposure_s
        T = w.traj.camera([t - e / 2, t, t + e / 2])
        X = T[1, :3, 3] + T[1, :3, 2] * w.params.traversal.camera_to_row_m
        uv = []
        for k in (0, 2):
            Xc = T[k, :3, :3].T @ (X - T[k, :3, 3])
            uv.append(w.camera.project(Xc[None])[0])
        return float(uv[1][0] - uv[0][0]), float(uv[1][1] - uv[0][1])

    def render(self, c: Chunk) -> ChunkOut:
        import cv2

        w = self.world
        q = [int(cv2.IMWRITE_JPEG_QUALITY), int(w.params.camera.jpeg_quality)]
        tf = w.t(w.frame_stamps[c.f0:c.f1])
        Ts = w.traj.camera(tf) if len(tf) else np.zeros((0, 4, 4))
        frames = []
        for k, (t, T) in enumerate(zip(tf, Ts)):
            fid = c.f0 + k
            fr = self.renderer.render(T, fid, self.blur(float(t)))
            ok, enc = cv2.imencode(".jpg", fr.bgr, q)
            if not ok:
                raise StageError(f"sim: OpenCV could not JPEG-encode frame {fid} ({w.camera.width}x{w.camera.height})")
            frames.append(FrameOut(fid, enc.tobytes(), self._boxes(fr.apple, T)))
        ts = w.t(w.scan_stamps[c.s0:c.s1])
        TL = w.traj.lidar(ts) if len(ts) else np.zeros((0, 4, 4))
        scans = [ScanOut(c.s0 + k, self.lidar.scan(T, c.s0 + k)) for k, T in enumerate(TL)]
        return ChunkOut(c, frames, scans)


_STUDIO: Studio | None = None


def _init_worker(params: SimParams, seed: int, parent_pid: int) -> None:
    global _STUDIO
    exit_with_parent(parent_pid)
    _STUDIO = Studio(build_world(params, seed), nthreads=1)


def exit_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """End this worker process within ``poll_s`` once process ``parent_pid`` is gone (a ``kill -9`` of the run
    gives the pool no chance to stop its workers; without this they would render on, orphaned). A daemon
    thread watches the parent pid: an orphan is re-parented, so its parent pid changes."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)  # the parent is gone: nobody reads our results, and no clean-up of ours matters

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _render_in_worker(c: Chunk) -> ChunkOut:
    if _STUDIO is None:
        raise StageError("sim: a rendering worker process was used before its initialiser ran")
    return _STUDIO.render(c)


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Set the BLAS/OpenMP thread counts to 1 for processes started inside the block, then restore them."""
    old = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class ChunkRenderer:
    """Renders chunks in order, from ``workers`` processes (``<= 1``: in this process, all cores ray casting).

    Used as a context manager: entering starts the worker processes (they build their world while the
    caller prepares other work), iterating yields :class:`ChunkOut` in chunk order, leaving shuts the
    workers down. At most two chunks per worker are in flight, so results never pile up in memory; a worker
    that dies raises ``BrokenProcessPool`` instead of hanging the run.
    """

    def __init__(self, world: World, chunks: list[Chunk], workers: int):
        self.world = world
        self.chunks = chunks
        self.workers = 1 if mp.current_process().daemon else workers
        self._pool = None
        self._pending: deque = deque()
        self._todo: Iterator[Chunk] = iter(chunks)

    def __enter__(self) -> "ChunkRenderer":
        if self.workers > 1:
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                             initializer=_init_worker,
                                             initargs=(self.world.params, self.world.seed, os.getpid()))
            # each worker is one core: its numpy/BLAS must not start a thread pool of its own (spawned children
            # read these variables at start-up, which happens at the first submission)
            with _single_threaded_children():
                for c in self._todo:
                    self._pending.append(self._pool.submit(_render_in_worker, c))
                    if len(self._pending) >= 2 * self.workers:
                        break
        return self

    def __iter__(self) -> Iterator[ChunkOut]:
        if self._pool is None:
            studio = Studio(self.world, nthreads=0)
            for c in self._todo:
                yield studio.render(c)
            return
        while self._pending:
            out = self._pending.popleft().result()
            nxt = next(self._todo, None)
            if nxt is not None:
                self._pending.append(self._pool.submit(_render_in_worker, nxt))
            yield out

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
