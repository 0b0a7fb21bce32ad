"""The FAISS index of key vectors: exact flat L2, or IVF-PQ for large databases; saved and reloaded as a file.

Entry ``i`` of the index is row ``i`` of the descriptors table (keyframe ``i``), so a reloaded index and the
table answer a query without recomputing a descriptor.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from schemas.errors import ArtifactError
from stages.placerec.config import IndexConfig

log = logging.getLogger(__name__)


def index_kind(n: int, cfg: IndexConfig) -> str:
    """``flat`` or ``ivfpq`` for a database of ``n`` entries."""
    if cfg.kind != "auto":
        return cfg.kind
    return "ivfpq" if n >= cfg.ivfpq_min_entries else "flat"


def _pq_m(dim: int, wanted: int) -> int:
    """The largest divisor of ``dim`` not above ``wanted`` (PQ needs equal sub-vectors)."""
    return max(m for m in range(1, min(dim, wanted) + 1) if dim % m == 0)


def build_index(keys: np.ndarray, cfg: IndexConfig, dim: int | None = None):
    """A FAISS index over ``keys (n, d)`` (``dim`` gives ``d`` when there are no keys)."""
    import faiss

    keys = np.ascontiguousarray(keys, np.float32)
    d = keys.shape[1] if keys.ndim == 2 and keys.shape[1] else int(dim or 1)
    n = len(keys)
    if index_kind(n, cfg) == "flat":
        index = faiss.IndexFlatL2(d)
    else:
        nlist = cfg.nlist or max(1, int(4 * math.sqrt(n)))
        nlist = min(nlist, max(1, n // 39))  # k-means wants ~39 points per centroid
        index = faiss.IndexIVFPQ(faiss.IndexFlatL2(d), d, nlist, _pq_m(d, cfg.pq_m), cfg.pq_bits)
        index.cp.seed = cfg.seed
        index.pq.cp.seed = cfg.seed
        index.train(keys)
        index.nprobe = min(cfg.nprobe, nlist)
    if n:
        index.add(keys)
    log.info("placerec index: %s, %d entries of dim %d", type(index).__name__, n, d)
    return index


def kind_of(index) -> str:
    import faiss

    return "ivfpq" if isinstance(index, faiss.IndexIVFPQ) else "flat"


def save_index(index, path: Path) -> Path:
    import faiss

    faiss.write_index(index, str(path))
    return Path(path)


def load_index(path: Path, nprobe: int | None = None):
    """Read an index written by :func:`save_index`; IVF indexes get ``nprobe`` (None: as saved)."""
    import faiss

    if not Path(path).is_file():
        raise ArtifactError(f"{path}: placerec index file not found")
    try:
        index = faiss.read_index(str(path))
    except RuntimeError as exc:
        raise ArtifactError(f"{path}: not a FAISS index ({str(exc).splitlines()[0]})") from None
    if nprobe is not None and hasattr(index, "nprobe"):
        index.nprobe = nprobe
    return index


def search(index, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Squared L2 distances and entry ids ``(Q, k)`` of the ``k`` nearest keys (-1 where fewer exist)."""
    q = np.ascontiguousarray(queries, np.float32)
    if not len(q) or index.ntotal == 0:
        return np.full((len(q), k), np.inf, np.float32), np.full((len(q), k), -1, np.int64)
    return index.search(q, k)
