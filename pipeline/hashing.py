"""Content hashes of files, folders, parameters and source code."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any


def file_sha256(path: Path) -> str:
    with open(path, "rb") as fh:
        return "sha256:" + hashlib.file_digest(fh, "sha256").hexdigest()


def path_sha256(path: Path) -> str:
    """Hash of a file, or of a folder's relative file names and contents in sorted order."""
    path = Path(path)
    if path.is_file():
        return file_sha256(path)
    h = hashlib.sha256()
    for p in sorted(q for q in path.rglob("*") if q.is_file()):
        h.update(str(p.relative_to(path)).encode() + b"\0" + file_sha256(p).encode() + b"\0")
    return "sha256:" + h.hexdigest()


def json_sha256(obj: Any) -> str:
    return "sha256:" + hashlib.sha256(canonical_json(obj)).hexdigest()


def canonical_json(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str).encode()


def sources_sha256(files: Iterable[Path], root: Path, read: Callable[[Path], bytes] = Path.read_bytes) -> str:
    """Hash of source files: each one's path relative to ``root`` and its bytes, in sorted order (a file
    moved between packages changes the hash). ``read`` gives a file's bytes (a cache shared by several hashes)."""
    h = hashlib.sha256()
    for p in sorted(set(Path(f) for f in files)):
        h.update(p.relative_to(root).as_posix().encode() + b"\0" + read(p) + b"\0")
    return "sha256:" + h.hexdigest()


def stat_of(path: Path) -> dict:
    """Size and mtime of a file, or totals over a folder's files (cheap change detection)."""
    path = Path(path)
    if path.is_file():
        st = path.stat()
        return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}
    files = [q for q in path.rglob("*") if q.is_file()]
    return {"size": sum(q.stat().st_size for q in files),
            "mtime_ns": max((q.stat().st_mtime_ns for q in files), default=0), "files": len(files)}
