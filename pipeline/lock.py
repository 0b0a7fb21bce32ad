"""One process at a time writes a run: an OS file lock on ``data/artifacts/.locks/<RUN>.lock``.

``orchard run`` and ``orchard clean`` hold it while they work; a second one fails at once with a line
naming the holder's pid and start time. The lock is ``flock`` on an open file, so the kernel releases it
when the holder exits, however it exits (a crash or ``kill -9`` leaves no stale lock to clear by hand).
``orchard status`` takes no lock: manifests and artifacts are swapped in atomically, so it reads a
consistent state during a run.
"""

from __future__ import annotations

import fcntl
import json
import os
from contextlib import contextmanager
from datetime import datetime, timezone
from typing import Iterator

from pipeline.errors import RunLockedError
from pipeline.runs import RunPaths


def lock_path(paths: RunPaths):
    """The lock file of a run (beside, not inside, its artifacts, so ``clean`` can remove those)."""
    return paths.root / "data" / "artifacts" / ".locks" / f"{paths.run}.lock"


@contextmanager
def run_lock(paths: RunPaths, action: str) -> Iterator[None]:
    """Hold the run's lock for ``action`` ("run", "clean"); raise :class:`RunLockedError` if it is held."""
    path = lock_path(paths)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunLockedError(f"run {paths.run!r} is busy: {_holder(fd)}; wait for it to finish "
                                 f"(lock {paths.rel(path)})") from None
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "action": action,
                                 "started_at": datetime.now(timezone.utc).isoformat(timespec="seconds")}).encode())
        yield
    finally:
        os.close(fd)  # closing the file releases the lock


def _holder(fd: int) -> str:
    """Who holds the lock, from what the holder wrote into the file."""
    try:
        info = json.loads(os.pread(fd, 4096, 0) or b"{}")
        return f"{info.get('action', 'a command')} by pid {info.get('pid', '?')} since {info.get('started_at', '?')}"
    except (OSError, ValueError):
        return "another process holds it"
