"""The tree likelihood by pruning against one matrix-vector pass over the same data.

A random binary tree of 1 000 leaves (random joins, branch lengths uniform in [0.05, 1]),
768 coefficients per node (degree 27), Brownian motion and Ornstein–Uhlenbeck: the exact
log-likelihood of the leaves (:func:`stochshape.trees.tree_loglik`, the transitions
computed beforehand; by the compiled independent contrasts of
:func:`stochshape.speed.prune_contrasts` where numba is installed, and by the general numpy
pruning, both timed), against ``Y @ w`` for the leaves' ``(1000, 3 K)`` matrix ``Y``, one
pass over the data, both on one thread. The transitions are computed beforehand; the
likelihood is timed with the message variances (the data-free half of the pruning, cached
per law) known, and computed afresh. Target (issue 19): within 3x. Run::

    .venv/bin/python benchmarks/bench_trees.py [--leaves 1000] [--coefficients 768]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from common import best_in_turn, table, write_json
from threadpoolctl import threadpool_limits

from stochshape import Registry
from stochshape.speed import _contrast_kernel
from stochshape.trees import read_tree, tree_law, tree_loglik


def random_newick(n: int, seed: int) -> str:
    rng = np.random.default_rng(seed)
    parts = [f"L{i}:{rng.uniform(0.05, 1.0):.4f}" for i in range(n)]
    while len(parts) > 1:
        i, j = sorted(rng.choice(len(parts), 2, replace=False))
        b, a = parts.pop(j), parts.pop(i)
        parts.append(f"({a},{b}):{rng.uniform(0.05, 1.0):.4f}")
    return parts[0].rsplit(":", 1)[0] + ";"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leaves", type=int, default=1000)
    parser.add_argument("--coefficients", type=int, default=768)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    tree = read_tree(random_newick(args.leaves, 1))
    K = args.coefficients
    lam = 1.0 / (1.0 + np.arange(K))
    y = np.random.default_rng(0).standard_normal((args.leaves, K, 3))
    Y = y.reshape(args.leaves, -1)
    w = np.ones(Y.shape[1])
    reg = Registry()
    rows = []
    kernel = "numba" if _contrast_kernel() is not None else "numpy (no numba)"
    for name in ("brownian", "ou"):
        law = tree_law(reg.create("process", name), tree, np.zeros((K, 3)), lam)
        plain = dataclasses.replace(law)  # the same law through the general numpy pruning
        plain.__dict__["factors"] = None

        def fresh():  # the data-free half again (message variances, factors), as after a change of parameters
            law.__dict__.pop("_passes", None)
            law.__dict__.pop("factors", None)
            return tree_loglik(law, y)

        tree_loglik(law, y)  # compiles the kernel (cached on disk) before timing
        with threadpool_limits(1):  # one thread each: BLAS threads stall on a shared machine
            t_ll, t_fresh, t_np, t_mv = best_in_turn(
                [lambda: tree_loglik(law, y), fresh, lambda: tree_loglik(plain, y), lambda: Y @ w],
                repeat=args.repeats,
            )
        rows.append({"process": name, "path": kernel if law.factors is not None else "numpy",
                     "levels": len(tree._up_levels), "loglik_s": t_ll, "with_variances_s": t_fresh,
                     "numpy_path_s": t_np, "matvec_s": t_mv, "ratio": t_ll / t_mv,
                     "ratio_with_variances": t_fresh / t_mv, "ratio_numpy_path": t_np / t_mv})
    print(table(rows, ["process", "path", "levels", "loglik_s", "with_variances_s", "numpy_path_s", "matvec_s",
                       "ratio", "ratio_with_variances", "ratio_numpy_path"]))
    print(write_json("trees", {"leaves": args.leaves, "coefficients": K, "rows": rows}))


if __name__ == "__main__":
    main()
