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

``--fit``: instead, the law along the tree (``tree_law``) and a whole ``fit_tree`` of leaves
simulated from it (root known), each with the process's closed-form ``Process.transition``
and with the transitions read off its law (the default of ``Process.transition``), in turn.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from common import best_in_turn, table, write_json
from threadpoolctl import threadpool_limits

from stochshape import Process, Registry
from stochshape.speed import _contrast_kernel
from stochshape.trees import fit_tree, read_tree, simulate_tree, tree_law, tree_loglik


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
    parser.add_argument("--fit", action="store_true", help="time tree_law and fit_tree, closed form against law")
    args = parser.parse_args()
    if args.fit:
        return fits(args)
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


def fits(args: argparse.Namespace) -> None:
    """The law along the tree and a fit on it, with the closed-form transitions and with those of the law."""
    import scipy.optimize  # noqa: F401  (imported by the first fit: not timed)

    tree = read_tree(random_newick(args.leaves, 1))
    K = args.coefficients
    lam = 1.0 / (1.0 + np.arange(K))
    x0 = np.zeros((K, 3))
    rows = []
    for name in ("brownian", "ou"):
        proc = Registry().create("process", name)
        leaves = simulate_tree(tree_law(proc, tree, x0, lam), [np.random.default_rng(3)])[0][tree.leaves]
        read_off = type(proc)  # the same process with the transitions read off its law
        read_off = type(f"{read_off.__name__}FromLaw", (read_off,), {"transition": Process.transition})
        slow = read_off(**proc.get_params())
        t_fast, t_slow = best_in_turn([lambda p=proc: tree_law(p, tree, x0, lam, check=False),
                                       lambda p=slow: tree_law(p, tree, x0, lam, check=False)], repeat=args.repeats)
        timed = {}
        for label, p in (("closed", proc), ("law", slow)):
            start = time.perf_counter()
            fit = fit_tree(tree, leaves, p, lam, x0=x0)
            timed[label] = (time.perf_counter() - start, fit)
        rows.append({"process": name, "tree_law_closed_s": t_fast, "tree_law_from_law_s": t_slow,
                     "fit_closed_s": timed["closed"][0], "fit_from_law_s": timed["law"][0],
                     "estimates": ", ".join(f"{k} {v:.4f}" for k, v in timed["closed"][1].estimates.items()),
                     "same_estimates": all(abs(v - timed["law"][1].estimates[k]) <= 1e-6 * abs(v)
                                           for k, v in timed["closed"][1].estimates.items())})
    print(table(rows, ["process", "tree_law_closed_s", "tree_law_from_law_s", "fit_closed_s", "fit_from_law_s",
                       "estimates", "same_estimates"]))
    print(write_json("tree_fits", {"leaves": args.leaves, "coefficients": K, "rows": rows}))


if __name__ == "__main__":
    main()
