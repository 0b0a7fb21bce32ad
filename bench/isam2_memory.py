"""Where a full iSAM2 spends its memory on the paper graph, against the Bayes tree LM eliminates.

On bench/refine.py's paper-scale world (``--scale``: a fraction of its 11,307 frames) each case runs in a
fresh process and reports its resident memory after building the graph and after the solve's
elimination, with the shape of the tree:

* ``colamd``: the graph linearised at the initial values and eliminated multifrontally in COLAMD order,
  as one LM iteration does. Per clique with ``f`` frontal and ``s`` separator dimensions its conditional
  holds ``f (f + s + 1)`` doubles; the dense factor on the separator that elimination passes to the
  parent would hold ``(s + 1)^2``. LM frees each such factor once the parent is eliminated; iSAM2 keeps
  it in every clique (``ISAM2Clique::cachedFactor_``) to re-eliminate the top of the tree later.
* ``isam2``: one batch iSAM2 update with the whole graph (isam2-batch's first step), with ISAM2Params
  variants: ``cacheLinearizedFactors`` off, QR factorisation. Its tree's nonzeros (``treeNnz``) against
  COLAMD's show whether the fill differs.

    python -m bench.isam2_memory [--scales 0.25 0.5 1.0] [--isam2-max-scale 0.5]

The problem files are bench/refine.py's (built there if missing). The machine may be shared: the
memory figures do not depend on it.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np

ISAM2_CASES = {"isam2": {}, "isam2 cacheLinearizedFactors=False": {"cacheLinearizedFactors": False},
               "isam2 QR": {"factorization": "QR"}}


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmRSS"))


def tree_shape(tree, keys) -> dict:
    """Cliques of a GaussianBayesTree, their separator sizes, and the dense storage of their conditionals
    and of the separator factors elimination passed up [MB]."""
    dims = {}
    for k in keys:
        c = tree[k].conditional()
        dims.setdefault(c.firstFrontalKey(), (c.rows(), c.cols() - c.rows()))
    f, s = np.array(list(dims.values()), float).T
    return {"cliques": len(f), "mean_separator": float(s.mean()), "max_separator": int(s.max()),
            "tree_nnz": int(np.sum(f * (f + 1) / 2 + f * s)),
            "conditionals_mb": float(np.sum(f * (f + s + 1)) * 8 / 2**20),
            "separator_factors_mb": float(np.sum((s + 1) ** 2) * 8 / 2**20)}


def child(problem: Path, case: str) -> dict:
    import gtsam

    from bench.refine import load_problem
    from stages.refine.config import RefineConfig
    from stages.refine.graph import paper_graph

    cfg = RefineConfig()
    g = paper_graph(load_problem(problem), cfg)
    out = {"case": case, "graph_rss_mb": _rss_mb()}
    if case == "colamd":
        tree = g.graph.linearize(g.initial).eliminateMultifrontal(gtsam.Ordering.ColamdNonlinearFactorGraph(g.graph))
        out.update(tree_shape(tree, g.initial.keys()))
    else:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(cfg.isam2_relinearize_threshold)
        for k, v in ISAM2_CASES[case].items():
            params.setFactorization(v) if k == "factorization" else setattr(params, k, v)
        isam = gtsam.ISAM2(params)
        isam.update(g.graph, g.initial)
        out["tree_nnz"] = int(isam.treeNnz())
    out["solved_rss_mb"] = _rss_mb()
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["held_mb"] = out["solved_rss_mb"] - out["graph_rss_mb"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scales", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    ap.add_argument("--isam2-max-scale", type=float, default=0.5,
                    help="iSAM2 cases only up to this scale (a full iSAM2 needs ~7 GB at 1.0)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dir", type=Path, default=Path("/tmp/orchard-bench-refine"))
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(Path(a.child[0]), a.child[1])))
        return 0
    from bench.refine import _table, build_problem_file

    a.dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for scale in a.scales:
        problem = a.dir / f"problem_s{scale:g}_seed{a.seed}.npz"
        if not problem.exists():
            build_problem_file(problem, scale, a.seed)
        for case in ["colamd", *(ISAM2_CASES if scale <= a.isam2_max_scale else [])]:
            r = subprocess.run([sys.executable, "-m", "bench.isam2_memory", "--child", str(problem), case],
                               capture_output=True, text=True, check=False)
            row = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else {
                "case": case, "error": (r.stderr or r.stdout).strip().splitlines()[-1:]}
            rows.append({"scale": scale, **row})
            print(json.dumps(rows[-1]), flush=True)
    print(_table(rows, ["scale", "case", "tree_nnz", "cliques", "mean_separator", "max_separator",
                        "conditionals_mb", "separator_factors_mb", "graph_rss_mb", "solved_rss_mb", "held_mb",
                        "peak_rss_mb", "error"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
