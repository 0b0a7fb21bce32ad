"""CSF's ground mask is the same on 1 and 2 OpenMP threads (its cloth settles differently on each unpinned)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = """
import sys
if "torch" in sys.argv[1:]:
    import torch  # noqa: F401  (its libgomp is loaded globally: the extension's GOMP calls then bind to it)
import hashlib, numpy as np
from stages.common.ground import CsfConfig, csf_ground
rng = np.random.default_rng(3)
# rolling ground with furrows, and trunks + canopy blobs standing on it: a few hundred thousand points
xy = rng.uniform(0, 40, (300_000, 2))
z = 0.3 * np.sin(xy[:, 0] / 3) + 0.1 * np.cos(xy[:, 1] / 2) + rng.normal(0, 0.02, len(xy))
c = rng.uniform(0, 40, (400, 2))
k = rng.integers(0, 400, 150_000)
tree = np.c_[c[k] + rng.normal(0, 0.4, (len(k), 2)), rng.uniform(0.2, 3.0, len(k))]
p = np.r_[np.c_[xy, z], tree]
print(hashlib.sha1(csf_ground(p, CsfConfig()).tobytes()).hexdigest())
"""


def _mask_hash(threads: int, torch_first: bool = False) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", SCRIPT, *(["torch"] if torch_first else [])], env=env, capture_output=True, text=True, timeout=600, cwd=ROOT,
                       check=False)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_csf_ground_does_not_depend_on_the_openmp_thread_count():
    assert _mask_hash(1) == _mask_hash(2)


def test_csf_ground_is_pinned_when_torch_was_imported_first():
    # torch's libgomp, loaded globally, takes the extension's OpenMP calls: the pin must reach it too
    assert _mask_hash(2, torch_first=True) == _mask_hash(1)
