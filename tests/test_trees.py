"""Shapes on a tree: Newick reading, the tree law, pruning, ancestral states, fits and tree runs.

Tolerances: the pruning likelihood equals the dense multivariate-normal log-density to
1e-10 relative; ancestral means and sds equal the dense Gaussian conditional to 1e-9;
sampled covariances within 5 standard errors entrywise (se^2 = (S_ii S_jj + S_ij^2) / n);
coverage of 95 % intervals within 0.95 +- 3 sqrt(0.95 * 0.05 / n).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

import stochshape.trees as trees
from stochshape import InputError, Simulator, load
from stochshape.random import path_generators
from stochshape.trees import (
    fit_tree,
    read_tree,
    reconstruct,
    run_tree,
    simulate_tree,
    tree_law,
    tree_loglik,
)

K = 4
LAM = np.array([1.0, 0.6, 0.3, 0.1])


def random_newick(n: int, seed: int) -> str:
    rng = np.random.default_rng(seed)
    parts = [f"L{i}:{rng.uniform(0.1, 1.0):.3f}" for i in range(n)]
    while len(parts) > 1:
        i, j = sorted(rng.choice(len(parts), 2, replace=False))
        b, a = parts.pop(j), parts.pop(i)
        parts.append(f"({a},{b}):{rng.uniform(0.05, 0.8):.3f}")
    return parts[0].rsplit(":", 1)[0] + ";"


# -- reading -------------------------------------------------------------------------------------


def test_read_names_and_lengths(tmp_path):
    tree = read_tree("((A:1,B:2)x:0.5,(C:1,D:1):2);")
    assert tree.names == ("root", "x", "A", "B", "n4", "C", "D")
    np.testing.assert_array_equal(tree.depth, [0, 0.5, 1.5, 2.5, 2, 3, 3])
    assert tree.leaf_names == ["A", "B", "C", "D"]
    assert read_tree(tree.to_newick()).names == tree.names
    f = tmp_path / "t.nwk"
    f.write_text("((A:1,B:2)x:0.5,(C:1,D:1):2);\n")
    assert read_tree(f).names == tree.names and read_tree(str(f)).names == tree.names
    assert read_tree("((n4:1,B:2):1,C:1);").names[2] == "n4"  # a given name wins; the generated one moves
    assert "_n1" in read_tree("((n4:1,B:2):1,n1:1);").names


@pytest.mark.parametrize(
    "text, match",
    [
        ("((A:1,B:2:0.5,C:3);", "does not parse"),
        ("this is not a tree", "no tree file"),
        ("((A,B),C);", "has no length"),
        ("((A:1,B:0):1,C:1);", "length 0.0"),
        ("((A:1,B:-1):1,C:1);", "length -1.0"),
        ("((A:1,:1):1,C:1);", "has no name"),
        ("((A:1,A:1):1,C:1);", "two nodes 'A'"),
    ],
)
def test_bad_trees_refused(text, match):
    with pytest.raises(InputError, match=match) as err:
        read_tree(text)
    assert "\n" not in str(err.value)


# -- the law and the likelihood -------------------------------------------------------------------


def _processes(registry, x0):
    return {
        "brownian": registry.create("process", "brownian"),
        "ou": registry.create("process", "ou", theta=1.3, sigma=0.7, mean=np.zeros((K, 3))),
        "ou-start": registry.create("process", "ou", theta=0.8, sigma=1.1),
        "ou-stationary": registry.create("process", "ou", theta=0.9, sigma=0.5, stationary=True),
    }


@pytest.fixture(scope="module")
def x0():
    return np.random.default_rng(0).normal(size=(K, 3))


@pytest.mark.parametrize("name", ["brownian", "ou", "ou-start", "ou-stationary"])
def test_closed_form_transitions_give_the_tree_law_read_off_the_law(registry, x0, name, monkeypatch):
    """tree_law with the process's own transition equals tree_law with the transitions read off its law."""
    from stochshape import Process

    tree = read_tree(random_newick(9, 4))
    proc = _processes(registry, x0)[name]
    fast = tree_law(proc, tree, x0, LAM)
    monkeypatch.setattr(type(proc), "transition", Process.transition)
    slow = tree_law(proc, tree, x0, LAM)
    assert fast.start_free == slow.start_free == (name in ("brownian", "ou"))  # else the optimum is the start
    np.testing.assert_allclose(fast.variance, slow.variance, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(fast.root_mean, slow.root_mean)
    np.testing.assert_array_equal(fast.root_variance, slow.root_variance)
    # a child of a known root: only its mean given the root is fixed by the law
    at_root = tree.parent == 0
    at_root[0] = False
    random = ~at_root
    random[0] = False
    np.testing.assert_allclose(fast.gain[random], slow.gain[random], rtol=1e-12)
    np.testing.assert_allclose(fast.offset[random], slow.offset[random], rtol=1e-12, atol=1e-14)
    for law in (fast, slow):
        assert np.allclose(law.offset[at_root] + law.gain[at_root][..., None] * law.root_mean, slow.dense()[0][at_root])
    y = np.random.default_rng(1).normal(size=(len(tree.leaves), K, 3))
    assert abs(tree_loglik(fast, y) - tree_loglik(slow, y)) <= 1e-10 * abs(tree_loglik(slow, y))


def test_brownian_tree_covariance_is_shared_time(registry, x0):
    tree = read_tree(random_newick(8, 1))
    mean, cov = tree_law(registry.create("process", "brownian"), tree, x0, LAM).dense()
    np.testing.assert_allclose(cov, LAM[:, None, None] * tree.shared_time()[None], atol=1e-12)
    np.testing.assert_allclose(mean, np.broadcast_to(x0, mean.shape), atol=0)


def test_ou_tree_covariance_closed_form(registry, x0):
    theta, sigma = 1.3, 0.7
    tree = read_tree(random_newick(8, 2))
    m = np.random.default_rng(3).normal(size=(K, 3))
    proc = registry.create("process", "ou", theta=theta, sigma=sigma, mean=m)
    mean, cov = tree_law(proc, tree, x0, LAM).dense()
    d, s = tree.depth, tree.shared_time()
    base = sigma**2 / (2 * theta) * np.exp(-theta * (d[:, None] + d[None, :] - 2 * s)) * (-np.expm1(-2 * theta * s))
    np.testing.assert_allclose(cov, LAM[:, None, None] * base[None], atol=1e-12)
    np.testing.assert_allclose(mean, m + (x0 - m) * np.exp(-theta * d)[:, None, None], atol=1e-12)


@pytest.mark.parametrize("name", ["brownian", "ou"])
def test_sampled_leaf_covariance_matches_tree(registry, x0, name):
    tree = read_tree(random_newick(6, 4))
    law = tree_law(_processes(registry, x0)[name], tree, x0, LAM)
    mean, cov = law.dense()
    n = 4000
    x = simulate_tree(law, path_generators(5, n))[:, tree.leaves]  # (n, L, K, 3)
    L = len(tree.leaves)
    # per coefficient, pooled over the three coordinates: 3 n samples
    dev = (x - mean[tree.leaves]).transpose(2, 0, 3, 1).reshape(K, 3 * n, L)
    S = np.einsum("kni,knj->kij", dev, dev) / (3 * n)
    true = cov[:, tree.leaves][:, :, tree.leaves]
    se = np.sqrt((np.einsum("kii,kjj->kij", true, true) + true**2) / (3 * n))
    assert np.max(np.abs(S - true) / se) < 5.0
    # and a path alone is the same as in the batch
    np.testing.assert_array_equal(simulate_tree(law, path_generators(5, 1, start=7))[0, tree.leaves], x[7])


def _dense_loglik(law, y, noise):
    """The multivariate-normal log-density of the leaves under the dense joint law of the nodes."""
    tree = law.tree
    mean, cov = law.dense()
    leaves = tree.leaves
    total = 0.0
    for k in range(K):
        S = cov[k][np.ix_(leaves, leaves)] + noise**2 * np.eye(len(leaves))
        for c in range(3):
            total += multivariate_normal(mean[leaves, k, c], S).logpdf(y[:, k, c])
    return total


def _flat_loglik(law, y, noise):
    """Dense restricted likelihood: integrate a flat prior on the root state (BM-like gains)."""
    tree = law.tree
    N = len(tree.names)
    leaves = tree.leaves
    total = 0.0
    for k in range(K):
        # beta: how each node's mean moves with the root's value; mu0: mean with root 0
        beta = np.zeros(N)
        beta[0] = 1.0
        for c in range(1, N):
            beta[c] = law.gain[c, k] * beta[tree.parent[c]]
        A = np.zeros((N, N))
        for c in range(1, N):
            A[c] = law.gain[c, k] * A[tree.parent[c]]
            A[c, c] = np.sqrt(law.variance[c, k])
        S = (A @ A.T)[np.ix_(leaves, leaves)] + noise**2 * np.eye(len(leaves))
        Si = np.linalg.inv(S)
        bl = beta[leaves]
        info = bl @ Si @ bl
        _, logdet = np.linalg.slogdet(S)
        for c in range(3):
            mu0 = np.zeros(N)
            for j in range(1, N):
                mu0[j] = law.offset[j, k, c] + law.gain[j, k] * mu0[tree.parent[j]]
            r = y[:, k, c] - mu0[leaves]
            q = r @ Si @ r - (bl @ Si @ r) ** 2 / info
            total += -0.5 * (len(leaves) - 1) * np.log(2 * np.pi) - 0.5 * logdet - 0.5 * np.log(info) - 0.5 * q
    return total


@pytest.mark.parametrize("name", ["brownian", "ou", "ou-start", "ou-stationary"])
@pytest.mark.parametrize("noise", [0.0, 0.3])
@pytest.mark.parametrize("path", ["contrasts", "numpy"])
def test_pruning_equals_dense_loglik(registry, x0, name, noise, path, monkeypatch):
    """Both prunings (the compiled contrasts of a law that factors, exact leaves; the general one) equal the dense."""
    tree = read_tree(random_newick(20, 6))
    law = tree_law(_processes(registry, x0)[name], tree, x0, LAM)
    if path == "numpy":
        law.__dict__["factors"] = None
    elif noise == 0.0:
        pytest.importorskip("numba")
        assert law.factors is not None  # Brownian motion and OU with one rate factor by node and coefficient
        calls = []
        real = trees._prune_factored
        monkeypatch.setattr(trees, "_prune_factored", lambda *a: calls.append(1) or real(*a))
    y = np.random.default_rng(7).normal(size=(20, K, 3))
    ll = tree_loglik(law, y, noise=noise)
    dense = _dense_loglik(law, y, noise)
    assert abs(ll - dense) <= 1e-10 * abs(dense)
    if law.start_free:
        flat = tree_loglik(law, y, root="flat", noise=noise)
        dense_flat = _flat_loglik(law, y, noise)
        assert abs(flat - dense_flat) <= 1e-10 * abs(dense_flat)
    if path == "contrasts" and noise == 0.0:
        assert calls  # the compiled path was taken


@pytest.mark.parametrize("name", ["brownian", "ou-start"])
@pytest.mark.parametrize("path", ["contrasts", "numpy"])
def test_pruning_of_nodes_of_one_and_of_three_children_equals_dense(registry, x0, name, path):
    """Unary and trifurcating nodes (the compiled pruning's child-by-child pass) beside binary ones."""
    tree = read_tree("(((A:0.3):0.2,B:0.4,(C:0.5,D:0.1):0.2):0.3,((E:0.2,F:0.6,G:0.3,H:0.2):0.1,I:0.7):0.4);")
    assert {len(k) for k in tree.children} == {0, 1, 2, 3, 4}
    law = tree_law(_processes(registry, x0)[name], tree, x0, LAM)
    if path == "numpy":
        law.__dict__["factors"] = None
    else:
        pytest.importorskip("numba")
        assert law.factors is not None
    y = np.random.default_rng(8).normal(size=(len(tree.leaves), K, 3))
    dense = _dense_loglik(law, y, 0.0)
    assert abs(tree_loglik(law, y) - dense) <= 1e-10 * abs(dense)


def test_without_numba_the_numpy_pruning_gives_the_likelihood(registry, x0, monkeypatch):
    from stochshape import speed

    tree = read_tree(random_newick(12, 3))
    law = tree_law(_processes(registry, x0)["ou"], tree, x0, LAM)
    y = np.random.default_rng(2).normal(size=(12, K, 3))
    monkeypatch.setattr(speed, "_contrast_kernel", lambda: None)
    assert speed.prune_contrasts(y.reshape(12, -1), tree._contrast_layout, *[np.zeros(1)] * 6) is None
    ll = tree_loglik(law, y)
    dense = _dense_loglik(law, y, 0.0)
    assert abs(ll - dense) <= 1e-10 * abs(dense)


def test_flat_root_refused_when_the_optimum_is_the_start(registry, x0):
    tree = read_tree(random_newick(5, 8))
    law = tree_law(_processes(registry, x0)["ou-start"], tree, x0, LAM)
    assert not law.start_free
    with pytest.raises(InputError, match="depend on the root's shape"):
        tree_loglik(law, np.zeros((5, K, 3)), root="flat")


def test_leaves_by_name(registry, x0):
    tree = read_tree(random_newick(5, 9))
    law = tree_law(registry.create("process", "brownian"), tree, x0, LAM)
    y = np.random.default_rng(1).normal(size=(5, K, 3))
    named = dict(zip(tree.leaf_names, y))
    assert tree_loglik(law, named) == tree_loglik(law, y)
    with pytest.raises(InputError, match="leaves without a shape: L0; shapes without a leaf: Z"):
        tree_loglik(law, {**{k: v for k, v in named.items() if k != "L0"}, "Z": y[0]})


@pytest.mark.parametrize(
    "params, match",
    [({"name": "fbm", "hurst": 0.3}, "not Markov"), ({"name": "bridge", "target": "start"}, "depends on where"),
     ({"name": "ito", "drift": lambda t, x: -x}, "no Gaussian law")],
)
def test_processes_without_a_tree_law_refused(registry, x0, params, match):
    p = dict(params)
    proc = registry.create("process", p.pop("name"), **p)
    with pytest.raises(InputError, match=match) as err:
        tree_law(proc, random_newick(4, 1), x0, LAM)
    assert "\n" not in str(err.value)


def test_fbm_half_is_brownian_on_a_tree(registry, x0):
    tree = read_tree(random_newick(5, 3))
    a = tree_law(registry.create("process", "fbm", hurst=0.5), tree, x0, LAM).dense()[1]
    b = tree_law(registry.create("process", "brownian"), tree, x0, LAM).dense()[1]
    np.testing.assert_allclose(a, b, atol=1e-12)


# -- ancestral states -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["brownian", "ou", "ou-stationary"])
@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_reconstruction_equals_dense_conditional(registry, x0, name, noise):
    tree = read_tree(random_newick(12, 10))
    law = tree_law(_processes(registry, x0)[name], tree, x0, LAM)
    y = simulate_tree(law, path_generators(2, 1))[0, tree.leaves]
    y = y + noise * np.random.default_rng(3).normal(size=(12, K, 3))
    rec = reconstruct(law, y, noise=noise)
    mean, cov = law.dense()
    L, N = tree.leaves, np.arange(len(tree.names))
    for k in range(K):
        S = cov[k][np.ix_(L, L)] + noise**2 * np.eye(len(L))
        G = cov[k][np.ix_(N, L)] @ np.linalg.inv(S)
        m = mean[:, k] + G @ (y[:, k] - mean[L, k])
        v = np.diag(cov[k] - G @ cov[k][np.ix_(L, N)])
        np.testing.assert_allclose(rec.mean[:, k], m, atol=1e-9)
        np.testing.assert_allclose(rec.sd[:, k], np.sqrt(np.maximum(v, 0)), atol=1e-7)
    assert rec.loglik == pytest.approx(tree_loglik(law, y, noise=noise), rel=1e-12)


def test_ancestral_intervals_calibrated(registry, x0):
    """The root and one internal node, integrated root: truths inside their 95 % intervals."""
    tree = read_tree(random_newick(10, 11))
    law = tree_law(registry.create("process", "brownian"), tree, x0, LAM)
    n = 200
    x = simulate_tree(law, path_generators(12, n))
    node = int(tree.internal[len(tree.internal) // 2])
    hits = total = 0
    for p in range(n):
        rec = reconstruct(law, x[p, tree.leaves], root="flat")
        for i in (0, node):
            inside = np.abs(x[p, i] - rec.mean[i]) <= 1.959964 * rec.sd[i][:, None]
            hits += int(inside.sum())
            total += inside.size
    # per node the K * 3 values of a path are independent; the two nodes of a path are not:
    # count them as one draw per path and value, a conservative standard error
    se = np.sqrt(0.95 * 0.05 / (total / 2))
    assert abs(hits / total - 0.95) < 3 * se


# -- fits ----------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_fit_brownian_rate_coverage(registry, x0):
    tree = read_tree(random_newick(12, 13))
    proc = registry.create("process", "brownian")
    true_rate = 2.0
    law = tree_law(proc, tree, x0, true_rate * LAM)
    n = 60
    x = simulate_tree(law, path_generators(14, n))
    inside = 0
    for p in range(n):
        fit = fit_tree(tree, x[p, tree.leaves], proc, LAM, x0=x0)
        lo, hi = fit.intervals["rate"]
        inside += lo <= true_rate <= hi
    assert abs(inside / n - 0.95) < 3 * np.sqrt(0.95 * 0.05 / n)


@pytest.mark.slow
def test_fit_ou_coverage_and_report(registry, x0):
    tree = read_tree(random_newick(16, 15))
    m = np.zeros((K, 3))
    truth = {"theta": 1.5, "sigma": 0.8}
    proc = registry.create("process", "ou", mean=m, **truth)
    law = tree_law(proc, tree, x0, LAM)
    n = 40
    x = simulate_tree(law, path_generators(16, n))
    start = registry.create("process", "ou", mean=m, theta=1.0, sigma=1.0)
    inside = {k: 0 for k in truth}
    for p in range(n):
        fit = fit_tree(tree, x[p, tree.leaves], start, np.tile(LAM, 1), x0=x0)
        for k, v in truth.items():
            lo, hi = fit.intervals[k]
            inside[k] += lo <= v <= hi
    for k in truth:
        assert abs(inside[k] / n - 0.95) < 3 * np.sqrt(0.95 * 0.05 / n)
    assert fit.process.theta == fit.estimates["theta"] and fit.aic == 4 - 2 * fit.loglik
    assert set(fit.as_dict()) >= {"estimates", "standard_errors", "loglik", "aic", "bic"}


# -- runs on a mesh -------------------------------------------------------------------------------------


def test_tree_run_saved_and_loaded(tmp_path):
    from stochshape.shapes import builtin

    sim = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 3}, "process": {"name": "ou"}})
    v, f = builtin("blob")
    tree = "((A:0.3,B:0.5):0.2,C:0.6);"
    run = run_tree(sim, v, f, tree=tree, seed=3, n_paths=2)
    assert run.nodes == ["root", "n1", "A", "B", "C"]
    np.testing.assert_allclose(run.node("root")[0], v, atol=1e-9)  # the root is the run's shape
    assert run.node("A").shape == (2, len(v), 3)
    run.save(tmp_path / "tree")
    back = load(tmp_path / "tree")
    assert back.nodes == run.nodes
    np.testing.assert_allclose(back.node("B"), run.node("B"))
    single = run_tree(sim, v, f, tree=tree, seed=3)
    np.testing.assert_array_equal(single.paths, run.paths[0])
    with pytest.raises(InputError, match="no node 'Z'"):
        back.node("Z")


@pytest.mark.slow
def test_example_tree_of_shapes(tmp_path):
    """examples/tree_of_shapes.py on the built-in blob: the rate's interval and the root's."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "tree_of_shapes.py"
    spec = importlib.util.spec_from_file_location("tree_of_shapes", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main([str(tmp_path / "ex"), "--mesh", "builtin:blob"])
    assert out["rate_low"] < 1.0 < out["rate_high"]
    assert out["root_inside"] > 0.8
    assert (tmp_path / "ex" / "root.ply").is_file() and load(tmp_path / "ex" / "run").nodes[0] == "root"


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("path", ["contrasts", "numpy"])
def test_a_leaf_value_that_is_not_finite_is_refused(registry, x0, bad, path):
    tree = read_tree(random_newick(10, 4))
    law = tree_law(_processes(registry, x0)["brownian"], tree, x0, LAM)
    if path == "numpy":
        law.__dict__["factors"] = None
    y = np.random.default_rng(5).normal(size=(10, K, 3))
    y[7, 1, 2] = bad
    with pytest.raises(InputError, match="need finite"):
        tree_loglik(law, y)
