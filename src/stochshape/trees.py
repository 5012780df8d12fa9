"""Shapes on a phylogeny: a process run along a rooted tree, its exact likelihood, fits and ancestral shapes.

A tree is read from Newick with ``treeswift`` (:func:`read_tree`); branch lengths are
times. The process runs from the root's state, and **each branch continues its parent
node's state**: the value at a child is drawn from the process's transition over the
branch, given the value at the parent. Everything is written against
:meth:`Process.law <stochshape.Process.law>` alone; the transition of branch ``p -> c`` is
read off the law of the process started at the root on the grid
``[0, depth(p), depth(c)]``::

    x_c = a_c + b_c x_p + sqrt(v_c) z,    b_c = C12 / C11,  v_c = C22 - C12^2 / C11,
                                          a_c = mean2 - b_c mean1

(for a child of a root without variance, ``b_c`` is the slope of the mean in the start
``x0``, found by evaluating the law at ``x0`` and at ``x0 + 1``). So the parameters of the
process, an Ornstein–Uhlenbeck optimum ``mean="start"`` included, are the **root's**, not
each branch's start. This is exact for a Markov process whose law on a grid does not
depend on where the grid ends; both are checked on the law (:func:`tree_law`), so a
fractional Brownian motion with ``H != 1/2`` or a bridge is refused in one line.

Per coefficient (and coordinate) the node values are then a linear Gaussian model on the
tree, and:

* :func:`tree_loglik`: the exact log-likelihood of the leaves by Felsenstein's pruning, one
  pass from the leaves to the root, vectorised over coefficients and over the nodes of one
  height; the root is known, drawn from the law (a stationary start), or integrated out
  under a flat prior (``root="flat"``);
* :func:`reconstruct`: the posterior mean and standard deviation of every node given the
  leaves (a downward pass after the pruning);
* :func:`fit_tree`: maximum-likelihood estimates of process parameters, with standard errors
  from the observed information;
* :func:`simulate_tree` and :func:`run_tree`: coefficient values at every node, and a
  simulator's run on a mesh along a tree (:class:`TreeRun`), saved into a run folder read
  by ``stochshape.load(DIR).node(NAME)``.

See ``docs/trees.md``.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError, InvalidParameterError, NumericalError
from .law import transitions_from_law
from .process import Process
from .random import path_generators

if TYPE_CHECKING:
    from .simulator import Simulator

__all__ = [
    "Tree",
    "read_tree",
    "TreeLaw",
    "tree_law",
    "simulate_tree",
    "tree_loglik",
    "Reconstruction",
    "reconstruct",
    "TreeFit",
    "fit_tree",
    "TreeRun",
    "run_tree",
]

_LOG2PI = math.log(2.0 * math.pi)
_FLAT_REFUSAL = (
    "the process's transitions depend on the root's shape (e.g. an optimum mean='start'), so the root cannot be "
    "integrated out; give the root shape, or a fixed optimum (mean='sphere' or a mesh: --set process.mean=sphere)"
)


# -- the tree ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Tree:
    """A rooted tree with branch lengths, its nodes in preorder (file order), root first.

    Attributes
    ----------
    names : tuple of str
        Node names: the Newick labels; an unnamed root is ``"root"``, an unnamed internal
        node ``"n<i>"`` with ``i`` its preorder index (stable for a given file).
    parent : (N,) int array
        Index of each node's parent, ``-1`` for the root.
    length : (N,) float array
        Length of the branch above each node, ``0`` for the root.
    """

    names: tuple[str, ...]
    parent: np.ndarray
    length: np.ndarray

    @cached_property
    def depth(self) -> np.ndarray:
        """(N,) time from the root to each node."""
        d = np.zeros(len(self.names))
        for i in range(1, len(d)):
            d[i] = d[self.parent[i]] + self.length[i]
        return d

    @cached_property
    def children(self) -> tuple[tuple[int, ...], ...]:
        """The children of each node, in file order."""
        kids: list[list[int]] = [[] for _ in self.names]
        for i, p in enumerate(self.parent):
            if p >= 0:
                kids[p].append(i)
        return tuple(tuple(k) for k in kids)

    @cached_property
    def leaves(self) -> np.ndarray:
        """Indices of the leaves, in file order."""
        return np.array([i for i, k in enumerate(self.children) if not k], dtype=np.intp)

    @cached_property
    def internal(self) -> np.ndarray:
        """Indices of the internal nodes (the root included), in preorder."""
        return np.array([i for i, k in enumerate(self.children) if k], dtype=np.intp)

    @property
    def leaf_names(self) -> list[str]:
        return [self.names[i] for i in self.leaves]

    def index(self, name: str) -> int:
        """The index of the node called ``name``."""
        try:
            return self._index[name]
        except KeyError:
            raise InputError(f"the tree has no node {name!r}; its nodes are {', '.join(self.names)}") from None

    @cached_property
    def _index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    @cached_property
    def _up_levels(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Pruning order: per height ``h >= 1``, (parents, their children grouped by parent, group starts)."""
        N = len(self.names)
        height = np.zeros(N, dtype=np.intp)
        for i in range(N - 1, 0, -1):  # preorder reversed: children before parents
            p = self.parent[i]
            height[p] = max(height[p], height[i] + 1)
        levels = []
        for h in range(1, int(height[0]) + 1):
            nodes = np.nonzero(height == h)[0]
            kids = [np.asarray(self.children[n], dtype=np.intp) for n in nodes]
            starts = np.cumsum([0] + [len(k) for k in kids[:-1]]).astype(np.intp)
            levels.append((nodes, np.concatenate(kids), starts))
        return levels

    @cached_property
    def _plan(self) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, np.ndarray, np.ndarray]]]:
        """The pruning layout: nodes reordered so that each height's children are one contiguous block.

        Returns ``(order, position, levels)``: ``order[j]`` is the node at position ``j``
        (the root last), ``position`` its inverse, and per height ``(lo, hi, starts, dest)``:
        the block of children, the start of each parent's group in it, and the positions
        of the parents.
        """
        blocks = [kids for _, kids, _ in self._up_levels]
        order = np.concatenate(blocks + [np.array([0], dtype=np.intp)])
        position = np.empty_like(order)
        position[order] = np.arange(len(order))
        levels, lo = [], 0
        for (nodes, kids, starts) in self._up_levels:
            levels.append((lo, lo + len(kids), starts, position[nodes]))
            lo += len(kids)
        return order, position, levels

    @cached_property
    def _contrast_layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """The order of :func:`stochshape.speed.prune_contrasts`: ``(order, starts, kids, leaf, slot, rows)``.

        ``order``: the internal nodes in postorder (children before parents, subtree by
        subtree; the root last); the children of ``order[t]`` are ``kids[starts[t]:starts[t + 1]]``;
        ``leaf``: each node's row among the leaves, or -1; ``slot``: each internal node's
        scratch row, taken from the rows its predecessors have freed once read, never one of
        its own children's; ``rows``: the scratch rows needed.
        """
        N = len(self.names)
        post: list[int] = []
        stack = [(0, False)]
        while stack:
            n, done = stack.pop()
            if done:
                post.append(n)
                continue
            stack.append((n, True))
            stack.extend((c, False) for c in reversed(self.children[n]))
        leaf = np.full(N, -1, dtype=np.int64)
        leaf[self.leaves] = np.arange(len(self.leaves))
        order = [n for n in post if self.children[n]]
        starts, kids = [0], []
        slot = np.full(N, -1, dtype=np.int64)
        free: list[int] = []
        rows = 0
        for n in order:
            kids.extend(self.children[n])
            starts.append(len(kids))
            if free:
                slot[n] = free.pop()
            else:
                slot[n], rows = rows, rows + 1
            free.extend(int(slot[c]) for c in self.children[n] if self.children[c])  # read by now
        order_, starts_, kids_ = (np.array(x, dtype=np.int64) for x in (order, starts, kids))
        return order_, starts_, kids_, leaf, slot, rows

    @cached_property
    def _down_levels(self) -> list[np.ndarray]:
        """Preorder by generations: the nodes at 1, 2, ... branches from the root."""
        gen = np.zeros(len(self.names), dtype=np.intp)
        for i in range(1, len(self.names)):  # preorder: a parent before its children
            gen[i] = gen[self.parent[i]] + 1
        return [np.nonzero(gen == g)[0] for g in range(1, int(gen.max()) + 1)]

    def shared_time(self) -> np.ndarray:
        """(N, N) depth of the most recent common ancestor of each pair of nodes (``O(N^3)``: for checks)."""
        N = len(self.names)
        anc = np.zeros((N, N), dtype=bool)  # anc[i, j]: j is i or an ancestor of i
        for i in range(N):
            anc[i, i] = True
            if i:
                anc[i] |= anc[self.parent[i]]
        d = self.depth
        shared = np.zeros((N, N))
        for j in range(N):  # preorder: a deeper common ancestor comes later and wins
            below = anc[:, j]
            shared[np.ix_(below, below)] = d[j]
        return shared

    def to_newick(self) -> str:
        """The tree in Newick, with every node named and every branch length given."""

        def write(i: int) -> str:
            kids = self.children[i]
            inner = "(" + ",".join(write(c) for c in kids) + ")" if kids else ""
            return inner + self.names[i] + (f":{float(self.length[i])!r}" if i else "")

        return write(0) + ";"

    @classmethod
    def from_newick(cls, text: str, *, source: str = "the Newick text") -> Tree:
        """Parse Newick text (with ``treeswift``) and check it; see :func:`read_tree`."""
        import treeswift

        text = text.strip()
        if not text.endswith(";"):
            raise InputError(f"{source} is not a Newick tree (it must end with ';'); fix the file or give another")
        try:
            parsed = treeswift.read_tree_newick(text)
        except Exception as exc:  # treeswift raises RuntimeError, IndexError, ... on bad text
            raise InputError(f"{source} does not parse as Newick ({type(exc).__name__}); fix the file") from None
        if isinstance(parsed, list):
            raise InputError(f"{source} holds {len(parsed)} trees; give a file with one tree")
        names: list[str | None] = []
        parent: list[int] = []
        length: list[float] = []
        stack = [(parsed.root, -1)]
        while stack:
            node, up = stack.pop()
            i = len(names)
            label = None if node.label is None or str(node.label).strip() == "" else str(node.label).strip()
            names.append(label)
            parent.append(up)
            length.append(node.edge_length if up >= 0 else 0.0)
            stack.extend((c, i) for c in reversed(node.children))  # file order
        leaves = {i for i in range(len(names))} - set(parent)
        for i, (name, ell) in enumerate(zip(names, length)):
            what = repr(name) if name is not None else f"node {i} (unnamed)"
            if i in leaves and name is None:
                raise InputError(f"leaf number {i} of {source} has no name; name every leaf (its shape's file name)")
            if i == 0:
                continue
            if ell is None:
                raise InputError(
                    f"the branch to {what} in {source} has no length; give every branch a length (NAME:LENGTH)"
                )
            ell = float(ell)
            if not math.isfinite(ell) or ell <= 0:
                raise InputError(
                    f"the branch to {what} in {source} has length {ell!r}; branch lengths must be positive times "
                    "(collapse zero-length branches into their parent)"
                )
            length[i] = ell
        if len(names) < 2:
            raise InputError(f"{source} has a single node; a tree needs at least one branch")
        given = {n for n in names if n is not None}
        out = []
        for i, n in enumerate(names):
            if n is None:
                n = "root" if i == 0 else f"n{i}"
                while n in given:
                    n = "_" + n
            out.append(n)
        seen: set[str] = set()
        for n in out:
            if n in seen:
                raise InputError(f"{source} names two nodes {n!r}; give every node a distinct name")
            seen.add(n)
        return cls(tuple(out), np.asarray(parent, dtype=np.intp), np.asarray(length, dtype=np.float64))


def read_tree(tree: str | os.PathLike | Tree) -> Tree:
    """A :class:`Tree` from a Newick file path, Newick text, or a tree (returned as is).

    Raises :class:`~stochshape.errors.InputError` for text that does not parse, a leaf
    without a name, two nodes of one name, and a missing, zero or negative branch length.
    The length of a branch above the root, if given, is ignored.
    """
    if isinstance(tree, Tree):
        return tree
    text = str(tree)
    if isinstance(tree, os.PathLike) or not text.strip().endswith(";"):
        path = Path(tree)
        if not path.is_file():
            raise InputError(f"no tree file {text!r}; give the path of a Newick file (.nwk) or Newick text")
        return Tree.from_newick(path.read_text(), source=f"tree file {text!r}")
    return Tree.from_newick(text)


# -- the law along the tree ------------------------------------------------------------------------


@dataclass(frozen=True)
class TreeLaw:
    """The linear Gaussian model of a process along a tree, for each coefficient and coordinate.

    Node ``c`` with parent ``p``: ``x_c = offset[c] + gain[c] x_p + sqrt(variance[c]) z``;
    the root ``x_0 ~ N(root_mean, root_variance)`` (``root_variance = 0`` for a known start).

    Attributes
    ----------
    tree : Tree
    offset : (N, K, 3); row 0 unused.
    gain : (N, K); row 0 unused.
    variance : (N, K); row 0 unused.
    root_mean : (K, 3).
    root_variance : (K,).
    start_free : whether the transitions do not depend on the start ``x0`` (needed to
        integrate the root out, ``root="flat"``).
    """

    tree: Tree
    offset: np.ndarray
    gain: np.ndarray
    variance: np.ndarray
    root_mean: np.ndarray
    root_variance: np.ndarray
    start_free: bool = True

    @cached_property
    def planned(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``offset`` ``(N, 3, K)``, ``gain`` and ``variance`` in the pruning layout (:attr:`Tree._plan`).

        The coordinates come before the coefficients there, so that every elementwise step
        runs along the ``K`` coefficients.
        """
        order = self.tree._plan[0]
        return np.ascontiguousarray(self.offset[order].transpose(0, 2, 1)), self.gain[order], self.variance[order]

    @cached_property
    def _workspace(self) -> np.ndarray:
        """(N, 3, K) the pruning's message means, allocated once per law (a pruning writes all of it)."""
        return np.empty((len(self.tree.names), 3, self.offset.shape[1]))

    def _variance_pass(
        self, noise: float
    ) -> tuple[list[tuple[np.ndarray, np.ndarray, bool, np.ndarray]], float, np.ndarray]:
        """The data-free half of the pruning, per height: ``1/s``, the gains, whether they are 1, and ``1/J``.

        The message variances do not depend on the leaves' values, only on the law and the
        leaves' noise, so they are computed once per law and noise. Returns the per-height
        tuples, ``sum log s + sum log J`` and the message variances ``(N, K)`` in the
        pruning layout.
        """
        cache = self.__dict__.setdefault("_passes", {})
        if noise in cache:
            return cache[noise]
        tr = self.tree
        _, position, levels = tr._plan
        _, gain, var = self.planned
        p = np.empty(var.shape)
        p[position[tr.leaves]] = noise**2
        out, logdet = [], 0.0
        for lo, hi, starts, dest in levels:
            s = var[lo:hi] + p[lo:hi]
            if np.any(s <= 0):
                raise NumericalError(
                    "a branch and the data below it have no variance in some coefficient; leave out coefficients "
                    "with a zero eigenvalue, or give the leaves noise"
                )
            b = gain[lo:hi]
            J = _group_sum(b * b / s, starts, hi - lo)
            inv_J = 1.0 / J
            p[dest] = inv_J
            logdet += float(np.sum(np.log(s))) + float(np.sum(np.log(J)))
            out.append((1.0 / s, b, bool(np.all(b == 1.0)), inv_J))
        cache[noise] = (out, logdet, p)
        return cache[noise]

    @cached_property
    def factors(self) -> _Factors | None:
        """The law's factors by node and coefficient, when it has them (else ``None``).

        Brownian motion and Ornstein–Uhlenbeck with one rate for every coefficient have
        branch variances ``alpha_c beta_k``, gains ``b_c`` and offsets ``a_c mu_kj``: the
        pruning's weights are then one number per node, shared by every coefficient
        (Felsenstein's independent contrasts), which :func:`stochshape.speed.prune_contrasts`
        uses. Checked to ``1e-12`` relative on the law itself.
        """
        var, gain, off = self.variance[1:], self.gain[1:], self.offset[1:]
        c, k = np.unravel_index(int(np.argmax(var)), var.shape)
        if not var.min() > 0:
            return None
        beta = var[c] / var[c, k]
        alpha = var[:, k]
        if (np.abs(var - np.outer(alpha, beta)) > 1e-12 * var).any():  # each entry to 1e-12 of itself
            return None
        if (np.abs(gain - gain[:, k : k + 1]) > 1e-12 * np.abs(gain)).any():
            return None
        j = int(np.argmax(np.abs(off).reshape(len(off), -1).max(axis=1)))
        scale = float(np.abs(off[j]).max())
        tol = 1e-12 * (1.0 + scale + float(np.abs(self.root_mean).max()))  # the rounding of the means' differences
        if scale <= tol:
            mu, a = np.zeros(off.shape[1:]), np.zeros(len(off))
        else:
            mu = off[j] / scale
            a = off.reshape(len(off), -1) @ mu.reshape(-1) / float(mu.reshape(-1) @ mu.reshape(-1))
            if np.abs(off - a[:, None, None] * mu).max() > tol:
                return None
        pad = np.zeros(1)
        return _Factors(np.r_[pad, alpha], beta, np.r_[pad, gain[:, k]], np.r_[pad, a], mu)

    @cached_property
    def zero_offset(self) -> bool:
        """Whether every branch's offset is zero (Brownian motion: the pruning skips it)."""
        return not np.any(self.offset[1:])

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """The joint law of all nodes, per coefficient: mean ``(N, K, 3)`` and covariance ``(K, N, N)``.

        Built by unrolling the recursion (``O(N^2 K)``); for checks and small trees.
        """
        N, K = self.gain.shape
        par = self.tree.parent
        mean = np.empty((N, K, 3))
        mean[0] = self.root_mean
        A = np.zeros((K, N, N))  # x = A z, z standard normal per node
        A[:, 0, 0] = np.sqrt(self.root_variance)
        for c in range(1, N):
            p = par[c]
            mean[c] = self.offset[c] + self.gain[c][:, None] * mean[p]
            A[:, c, :] = self.gain[c][:, None] * A[:, p, :]
            A[:, c, c] = np.sqrt(self.variance[c])
        return mean, A @ A.transpose(0, 2, 1)


def _check_law_on_tree(process: Process, x0: np.ndarray, lam: np.ndarray, span: float) -> None:
    """Refuse a law that is not Markov or that depends on where its grid ends."""
    g4 = np.linspace(0.0, span, 4)
    law4 = process.law(x0, g4, lam)
    if law4 is None:
        raise InputError(
            f"{process.describe()} declares no Gaussian law, so it cannot run on a tree exactly; use brownian or ou"
        )
    law3 = process.law(x0, g4[:3], lam)
    C4, C3 = np.asarray(law4.covariance), np.asarray(law3.covariance)
    scale = max(float(np.max(np.abs(C4))), 1e-300)
    if np.max(np.abs(C4[:, :3, :3] - C3)) > 1e-9 * scale or np.max(np.abs(law4.mean[:3] - law3.mean)) > 1e-9 * (
        1.0 + float(np.max(np.abs(law4.mean)))
    ):
        raise InputError(
            f"the law of {process.describe()} depends on where its time grid ends (a bridge), so it has no "
            "transition along a branch; use brownian or ou on a tree"
        )
    lhs = C4[:, 1, 3] * C4[:, 2, 2]
    rhs = C4[:, 1, 2] * C4[:, 2, 3]
    if np.max(np.abs(lhs - rhs)) > 1e-9 * scale**2:
        raise InputError(
            f"{process.describe()} is not Markov (its covariance in time does not factor), so a branch cannot "
            "continue its parent's state alone; use brownian or ou on a tree"
        )


def tree_law(process: Process, tree: Tree | str, x0: Any, eigenvalues: Any, *, check: bool = True) -> TreeLaw:
    """The :class:`TreeLaw` of a (bound) process started at ``x0`` at the root of ``tree``.

    Parameters
    ----------
    process : Process
        A Gaussian Markov process (checked on its law unless ``check=False``).
    tree : Tree or Newick
    x0 : (K, 3) the root's start coefficients.
    eigenvalues : (K,)

    Raises
    ------
    InputError
        The process has no Gaussian law, is not Markov (fBM with ``H != 1/2``) or its law
        depends on the grid's end (a bridge).
    """
    tr = read_tree(tree)
    d = tr.depth
    lam, x, _ = process.validate(x0, np.array([0.0, float(d.max())]), eigenvalues)
    if check:
        _check_law_on_tree(process, x, lam, float(d.max()))
    N, K = len(tr.names), lam.size
    first = process.law(x, np.array([0.0, float(d.max())]), lam)
    children = np.arange(1, N)
    start, end = d[tr.parent[children]], d[children]
    if type(process).transition is Process.transition:  # read off the law, with the offsets from x0 + 1
        read = transitions_from_law(process, x, start, end, lam) if first is not None else None
    else:  # a closed form
        step, other = process.transition(x, start, end, lam), process.transition(x + 1.0, start, end, lam)
        read = None if first is None or step is None or other is None else (step, other.offset)
    if read is None:
        raise InputError(f"{process.describe()} declares no Gaussian law, so it cannot run on a tree exactly")
    step, moved = read
    offset, gain, var = np.zeros((N, K, 3)), np.zeros((N, K)), np.zeros((N, K))  # row 0, the root's, unused
    offset[1:], gain[1:], var[1:] = step.offset, step.gain, step.variance
    # the transitions do not depend on the start when their offsets are the same from x0 + 1,
    # to 1e-9 of the largest (one pass each: a fit builds a law per evaluation)
    scale = 1.0 + float(np.max(np.abs(step.offset), initial=0.0))
    start_free = bool(np.max(np.abs(moved - step.offset), initial=0.0) <= 1e-9 * scale)
    return TreeLaw(tr, offset, gain, var, np.array(first.mean[0], dtype=np.float64),
                   np.array(first.covariance[:, 0, 0], dtype=np.float64), start_free)


# -- simulation ------------------------------------------------------------------------------------------


def simulate_tree(law: TreeLaw, rngs: Sequence[np.random.Generator]) -> np.ndarray:
    """Coefficients ``(P, N, K, 3)`` at every node, path ``p`` drawn from ``rngs[p]`` alone (``(N, K, 3)`` draws)."""
    N, K = law.gain.shape
    P = len(rngs)
    z = np.empty((P, N, K, 3))
    for p, rng in enumerate(rngs):
        z[p] = rng.standard_normal((N, K, 3))
    x = np.empty((P, N, K, 3))
    x[:, 0] = law.root_mean + np.sqrt(law.root_variance)[:, None] * z[:, 0]
    for nodes in law.tree._down_levels:
        par = law.tree.parent[nodes]
        x[:, nodes] = (
            law.offset[nodes]
            + law.gain[nodes][..., None] * x[:, par]
            + np.sqrt(law.variance[nodes])[..., None] * z[:, nodes]
        )
    return x


# -- pruning ---------------------------------------------------------------------------------------------


def _leaf_data(law: TreeLaw, leaves: Any, *, check_finite: bool = True) -> np.ndarray:
    """The leaves' ``(L, K, 3)`` coefficients; ``check_finite=False`` leaves the finiteness to the caller.

    A pass of :func:`np.isfinite` over the leaves costs three matrix-vector products of
    them; :func:`tree_loglik` instead checks the leaves only when its result is not finite
    (NaN and infinities reach it through every path).
    """
    tr = law.tree
    K = law.gain.shape[1]
    if isinstance(leaves, Mapping):
        missing = [n for n in tr.leaf_names if n not in leaves]
        extra = sorted(set(leaves) - set(tr.leaf_names))
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"leaves without a shape: {', '.join(missing)}")
            if extra:
                parts.append(f"shapes without a leaf: {', '.join(extra)}")
            raise InputError("; ".join(parts) + "; give one shape per leaf, named as the leaf")
        y = np.stack([np.asarray(leaves[n], dtype=np.float64) for n in tr.leaf_names])
    else:
        y = np.asarray(leaves, dtype=np.float64)
    if y.shape != (len(tr.leaves), K, 3) or (check_finite and not np.all(np.isfinite(y))):
        raise InputError(
            f"leaf coefficients have shape {y.shape}; need finite ({len(tr.leaves)}, {K}, 3), in the tree's leaf order"
        )
    return y


@dataclass(frozen=True)
class _Factors:
    """A tree law's factors (:attr:`TreeLaw.factors`): variance ``alpha_c beta_k``, gain ``b_c``, offset ``a_c mu``."""

    alpha: np.ndarray  # (N,), row 0 unused
    beta: np.ndarray  # (K,)
    gain: np.ndarray  # (N,)
    a: np.ndarray  # (N,)
    mu: np.ndarray  # (K, 3)


@dataclass
class _Pruned:
    mean: np.ndarray  # (N, K, 3) message means, in node order
    var: np.ndarray  # (N, K) message variances, in node order
    logc: float  # log normaliser of the root's message


def _group_sum(x: np.ndarray, starts: np.ndarray, n: int) -> np.ndarray:
    """Sums of consecutive groups of rows of ``x`` starting at ``starts`` (``np.add.reduceat``, by slices)."""
    sizes = np.diff(np.append(starts, n))
    g = int(sizes[0])
    if np.all(sizes == g):  # the common case of a binary tree: strided slices, no index arrays
        if g == 1:
            return x.copy()
        out = np.add(x[0::g], x[1::g])
        for j in range(2, g):
            out += x[j::g]
        return out
    out = x[starts].copy()
    for j in range(1, int(sizes.max())):
        sel = sizes > j
        out[sel] += x[starts[sel] + j]
    return out


def _prune(law: TreeLaw, y: np.ndarray, noise: float, *, messages: bool = False) -> _Pruned:
    """Felsenstein's pruning, from the leaves up, one height at a time.

    The nodes are laid out so that the children of each height are one contiguous block
    (:attr:`Tree._plan`): every step works on slices, and the data pass once through a
    weighted sum per parent. With ``messages`` the means and variances of every node's
    message come back in node order (for :func:`reconstruct`); otherwise only the root's,
    computed by the independent contrasts of :func:`_prune_factored` when the law factors
    and the leaves are exact (the same value, to rounding).
    """
    if not messages and noise == 0.0 and law.factors is not None:
        factored = _prune_factored(law, y, law.factors)
        if factored is not None:
            return factored
    tr = law.tree
    order, position, levels = tr._plan
    off = law.planned[0]
    N, K = law.gain.shape
    passes, logdet, p = law._variance_pass(float(noise))
    m = law._workspace
    m[position[tr.leaves]] = y.transpose(0, 2, 1)
    zero_offset = law.zero_offset
    widest = max(hi - lo for lo, hi, _, _ in levels)
    buf = np.empty((widest, 3, K))  # children divided by their variances, reused by every height
    res = None if zero_offset else np.empty((widest, 3, K))
    quad = 0.0  # sum of r^2 / s over children minus h^2 / J over parents
    for (lo, hi, starts, dest), (inv_s, b, unit, inv_J) in zip(levels, passes):
        nc = hi - lo
        r = m[lo:hi] if zero_offset else np.subtract(m[lo:hi], off[lo:hi], out=res[:nc])
        q = np.multiply(r, inv_s[:, None, :], out=buf[:nc])  # r / s
        quad += float(np.einsum("ick,ick->", r, q))  # numpy's own loop: a BLAS dot's threads stall on busy cores
        if not unit:
            q *= b[:, None, :]
        h = _group_sum(q, starts, nc)  # (np, 3, K): sum of b r / s
        mn = h * inv_J[:, None, :]  # the parents' message means
        quad -= float(np.einsum("ick,ick->", h, mn))  # h^2 / J
        m[dest] = mn
    logc = -1.5 * logdet - 0.5 * quad - 1.5 * _LOG2PI * (N - 1 - len(tr.internal)) * K
    if messages:
        return _Pruned(m[position].transpose(0, 2, 1), p[position], logc)
    return _Pruned(m[-1:].transpose(0, 2, 1).copy(), p[-1:], logc)


def _prune_factored(law: TreeLaw, y: np.ndarray, f: _Factors) -> _Pruned | None:
    """The root's message of exact leaves under a law that factors, by one compiled pass (``None`` without numba).

    The message variances are ``beta_k pi_n`` with one number ``pi_n`` per node
    (``pi = 0`` at a leaf, ``1 / pi_p = sum_c b_c^2 / (alpha_c + pi_c)``), so the weights
    of the data are one number per node: :func:`stochshape.speed.prune_contrasts` reads
    the leaves once. The log-determinant follows from the ``pi`` alone.
    """
    from .speed import prune_contrasts

    tr = law.tree
    N, K = law.gain.shape
    cache = law.__dict__.setdefault("_passes", {}).setdefault("factored", [])  # beside the numpy path's passes
    if not cache:
        pi = np.zeros(N)
        for nodes, kids, starts in tr._up_levels:  # one height at a time, children first
            s = f.alpha[kids] + pi[kids]
            pi[nodes] = 1.0 / np.add.reduceat(f.gain[kids] ** 2 / s, starts)
        u = np.zeros(N)
        u[1:] = 1.0 / (f.alpha[1:] + pi[1:])
        inner = tr.internal
        log_beta = float(np.sum(np.log(f.beta)))
        logdet = K * float(np.sum(np.log(f.alpha[1:] + pi[1:]))) + (N - 1) * log_beta
        logdet -= K * float(np.sum(np.log(pi[inner]))) + len(inner) * log_beta
        cache.append((pi, u, f.gain * u, np.repeat(1.0 / f.beta, 3), logdet))
    pi, u, bu, w, logdet = cache[0]
    out = prune_contrasts(np.ascontiguousarray(y.reshape(len(y), -1)), tr._contrast_layout, u, bu, pi, f.a,
                          np.ascontiguousarray(f.mu.reshape(-1)), w)
    if out is None:
        return None
    quad, root_sum = out
    logc = -1.5 * logdet - 0.5 * quad - 1.5 * _LOG2PI * (N - 1 - len(tr.internal)) * K
    mean = (pi[0] * root_sum).reshape(1, K, 3)
    return _Pruned(mean, (f.beta * pi[0])[None, :], logc)


def tree_loglik(law: TreeLaw, leaves: Any, *, root: str = "law", noise: float = 0.0) -> float:
    """The exact log-likelihood of the leaf coefficients, by Felsenstein's pruning.

    Parameters
    ----------
    law : TreeLaw
    leaves : (L, K, 3) array in the tree's leaf order, or a mapping leaf name -> (K, 3)
    root : ``"law"`` (the root as the law says: the start ``x0``, or the stationary law)
        or ``"flat"`` (integrated out under a flat prior: the restricted likelihood, which
        needs transitions that do not depend on the start, :attr:`TreeLaw.start_free`)
    noise : standard deviation of an observation error of the leaves (coefficient units)

    Returns
    -------
    float, summed over coefficients and coordinates. Cost ``O(N K)``.
    """
    y = _leaf_data(law, leaves, check_finite=False)
    with np.errstate(invalid="ignore", over="ignore"):  # a NaN or infinity among the leaves is named below
        value = _root_term(law, _prune(law, y, float(noise)), root)
    if not math.isfinite(value):
        _leaf_data(law, leaves)  # names a leaf value that is not finite
    return value


def _root_term(law: TreeLaw, pr: _Pruned, root: str) -> float:
    K = law.gain.shape[1]
    if root == "flat":
        if not law.start_free:
            raise InputError(_FLAT_REFUSAL)
        return pr.logc
    if root != "law":
        raise InvalidParameterError(f"root must be 'law' or 'flat', got {root!r}")
    v = pr.var[0] + law.root_variance
    d = law.root_mean - pr.mean[0]
    return pr.logc - 1.5 * K * _LOG2PI - 1.5 * float(np.sum(np.log(v))) - 0.5 * float(np.sum(d * d / v[:, None]))


# -- ancestral reconstruction ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Reconstruction:
    """The posterior law of every node given the leaves.

    Attributes
    ----------
    tree : Tree
    mean : (N, K, 3) posterior means (the leaves' own values where they are exact).
    sd : (N, K) posterior standard deviations of each coordinate of each coefficient.
    loglik : the log-likelihood of the leaves.
    """

    tree: Tree
    mean: np.ndarray
    sd: np.ndarray
    loglik: float

    def node(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(mean (K, 3), sd (K,))`` of the node called ``name``."""
        i = self.tree.index(name)
        return self.mean[i], self.sd[i]


def reconstruct(law: TreeLaw, leaves: Any, *, root: str = "law", noise: float = 0.0) -> Reconstruction:
    """Ancestral states: the posterior mean and sd at every node, by pruning then one pass down.

    The root's posterior combines its law (or a flat prior) with the pruned message; a
    child's is ``g (a + b mean_parent) + (1 - g) m`` with variance ``v g + (g b)^2 var_parent``,
    ``g = p / (v + p)``, where ``N(m, p)`` is the message of the data below the child.
    """
    y = _leaf_data(law, leaves)
    pr = _prune(law, y, float(noise), messages=True)
    ll = _root_term(law, pr, root)
    N, K = law.gain.shape
    mean = np.empty((N, K, 3))
    var = np.empty((N, K))
    if root == "flat":
        mean[0], var[0] = pr.mean[0], pr.var[0]
    else:
        pv, rv = pr.var[0], law.root_variance
        fixed = rv <= 0
        prec = np.where(fixed, 1.0, 1.0 / np.where(fixed, 1.0, rv) + 1.0 / pv)
        var[0] = np.where(fixed, 0.0, 1.0 / prec)
        mix = np.where(fixed, 1.0, var[0] / np.where(fixed, 1.0, rv))  # weight of the law's mean
        mean[0] = mix[:, None] * law.root_mean + (1.0 - mix)[:, None] * pr.mean[0]
    for nodes in law.tree._down_levels:
        par = law.tree.parent[nodes]
        v, pm = law.variance[nodes], pr.var[nodes]
        total = v + pm
        g = np.where(total > 0, pm / np.where(total > 0, total, 1.0), 0.0)
        b = law.gain[nodes]
        mean[nodes] = (
            g[..., None] * (law.offset[nodes] + b[..., None] * mean[par]) + (1.0 - g)[..., None] * pr.mean[nodes]
        )
        var[nodes] = v * g + (g * b) ** 2 * var[par]
    return Reconstruction(law.tree, mean, np.sqrt(np.maximum(var, 0.0)), ll)


# -- fitting ------------------------------------------------------------------------------------------------


def _real_params(process: Process) -> list[str]:
    return [
        k for k, v in process.get_params().items()
        if isinstance(v, (int, float)) and not isinstance(v, bool) and float(v) > 0
    ]


def _with_params(process: Process, values: Mapping[str, float]) -> tuple[Process, float]:
    """A copy of a bound process with new parameter values (checked by its constructor), and the rate."""
    vals = dict(values)
    rate = float(vals.pop("rate", 1.0))
    if vals:
        type(process)(**{**process.get_params(), **vals})  # raises InvalidParameterError when out of range
        process = copy.copy(process)
        for k, v in vals.items():
            setattr(process, k, v)
    return process, rate


@dataclass(frozen=True)
class TreeFit:
    """Maximum-likelihood estimates of process parameters on a tree.

    Attributes
    ----------
    estimates, standard_errors : dict name -> float (``"rate"`` multiplies the eigenvalues).
    intervals : dict name -> (low, high), 95 % intervals, symmetric on the log scale.
    loglik, aic, bic : float; ``n_obs`` is the number of leaf values ``L K 3``.
    process : the process with the estimates.
    rate : the fitted rate (1 unless estimated).
    root : ``"law"`` or ``"flat"``.
    """

    estimates: dict[str, float]
    standard_errors: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    loglik: float
    aic: float
    bic: float
    n_obs: int
    process: Process
    rate: float
    root: str
    converged: bool = True
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "process": self.process.to_config(),
            "estimates": self.estimates,
            "standard_errors": self.standard_errors,
            "intervals_95": {k: list(v) for k, v in self.intervals.items()},
            "loglik": self.loglik,
            "aic": self.aic,
            "bic": self.bic,
            "n_obs": self.n_obs,
            "root": self.root,
            "converged": self.converged,
        }


def fit_tree(
    tree: Tree | str,
    leaves: Any,
    process: Process,
    eigenvalues: Any,
    *,
    x0: Any = None,
    root: str = "law",
    estimate: Sequence[str] | None = None,
    noise: float = 0.0,
) -> TreeFit:
    """Fit process parameters to leaf coefficients by the exact tree likelihood.

    Parameters
    ----------
    tree : Tree or Newick
    leaves : (L, K, 3) in the tree's leaf order, or a mapping leaf name -> (K, 3)
    process : a bound Gaussian Markov process; its current parameters start the search.
    eigenvalues : (K,)
    x0 : (K, 3) the root's shape (``root="law"``); by default the mean of the leaves, which
        only matters through a process's parameters that name the start (with ``"flat"``).
    root : ``"law"`` (root known: ``x0``) or ``"flat"`` (integrated out: restricted likelihood)
    estimate : names of the parameters to estimate: positive real parameters of the process
        and ``"rate"`` (a factor of the eigenvalues). By default every positive real
        parameter of the process, or ``("rate",)`` if it has none.
    noise : observation noise of the leaves (coefficient units).

    Returns
    -------
    TreeFit
        Estimates on the log scale, standard errors from the observed information (a
        central finite-difference Hessian) by the delta method.
    """
    from scipy.optimize import minimize

    tr = read_tree(tree)
    lam = np.asarray(eigenvalues, dtype=np.float64)
    K = lam.size
    probe = TreeLaw(tr, np.zeros((len(tr.names), K, 3)), np.ones((len(tr.names), K)), np.ones((len(tr.names), K)),
                    np.zeros((K, 3)), np.zeros(K))
    y = _leaf_data(probe, leaves)
    start = y.mean(axis=0) if x0 is None else np.asarray(x0, dtype=np.float64)
    names = list(estimate) if estimate is not None else (_real_params(process) or ["rate"])
    allowed = set(_real_params(process)) | {"rate"}
    bad = [n for n in names if n not in allowed]
    if bad or not names:
        raise InvalidParameterError(
            f"cannot estimate {', '.join(map(repr, bad)) or 'nothing'}; choose among {', '.join(sorted(allowed))}"
        )
    current = process.get_params()
    u0 = np.log([float(current[n]) if n != "rate" else 1.0 for n in names])
    _check_law_on_tree(process, start, lam, float(tr.depth.max()))
    active = lam > 0

    if root not in ("law", "flat"):
        raise InvalidParameterError(f"root must be 'law' or 'flat', got {root!r}")
    if root == "flat" and not tree_law(process, tr, start, lam, check=False).start_free:
        raise InputError(_FLAT_REFUSAL)

    def loglik(u: np.ndarray) -> float:
        try:
            proc, rate = _with_params(process, dict(zip(names, np.exp(u))))
            law = tree_law(proc, tr, start, rate * lam, check=False)
            with np.errstate(all="raise"):
                return tree_loglik(_restrict(law, active), y[:, active], root=root, noise=noise)
        except (InvalidParameterError, NumericalError, FloatingPointError, OverflowError):
            return -np.inf

    base = loglik(u0)
    if not np.isfinite(base):
        raise NumericalError("the tree likelihood is not finite at the starting parameters; start elsewhere")
    if len(u0) > 1:
        res = minimize(lambda u: -loglik(u) / abs(base), u0, method="Nelder-Mead",
                       options={"xatol": 1e-5, "fatol": 1e-11, "maxiter": 4000})
    else:
        from scipy.optimize import minimize_scalar

        res = minimize_scalar(lambda v: -loglik(np.array([v])) / abs(base), bracket=(u0[0] - 0.5, u0[0] + 0.5),
                              method="brent", options={"xtol": 1e-9})
    u = np.asarray(res.x, dtype=np.float64).reshape(-1)
    ll = loglik(u)
    H = _hessian(loglik, u)
    try:
        cov_u = np.linalg.inv(-H)
        se_u = np.sqrt(np.maximum(np.diag(cov_u), 0.0))
    except np.linalg.LinAlgError:
        se_u = np.full(len(u), np.nan)
    est = {n: float(np.exp(v)) for n, v in zip(names, u)}
    se = {n: float(np.exp(v) * s) for n, v, s in zip(names, u, se_u)}
    ci = {n: (float(np.exp(v - 1.959964 * s)), float(np.exp(v + 1.959964 * s))) for n, v, s in zip(names, u, se_u)}
    proc, rate = _with_params(process, est)
    n_obs = int(y[:, active].size)
    k = len(names)
    return TreeFit(est, se, ci, ll, 2 * k - 2 * ll, k * math.log(n_obs) - 2 * ll, n_obs, proc, rate, root,
                   bool(res.success))


def _restrict(law: TreeLaw, active: np.ndarray) -> TreeLaw:
    if np.all(active):
        return law
    return TreeLaw(law.tree, law.offset[:, active], law.gain[:, active], law.variance[:, active],
                   law.root_mean[active], law.root_variance[active], law.start_free)


def _hessian(f, u: np.ndarray) -> np.ndarray:
    n = len(u)
    h = 1e-3 * np.ones(n)
    H = np.empty((n, n))
    f0 = f(u)
    for i in range(n):
        for j in range(i, n):
            if i == j:
                e = np.zeros(n)
                e[i] = h[i]
                H[i, i] = (f(u + e) - 2 * f0 + f(u - e)) / h[i] ** 2
            else:
                ei, ej = np.zeros(n), np.zeros(n)
                ei[i], ej[j] = h[i], h[j]
                H[i, j] = H[j, i] = (
                    (f(u + ei + ej) - f(u + ei - ej) - f(u - ei + ej) + f(u - ei - ej)) / (4 * h[i] * h[j])
                )
    return H


# -- runs of a simulator on a mesh -------------------------------------------------------------------------


class TreeRun:
    """A simulator's run along a tree: the coefficients and the mesh at every node.

    Attributes
    ----------
    tree : Tree
    paths : (N, K, 3) (or (P, N, K, 3)) coefficients at the nodes, in the units and from the
        origin of the run's paths (:class:`~stochshape.Trajectory`).
    origin : (K, 3)
    law : the :class:`TreeLaw`
    prepared : the :class:`~stochshape.PreparedRun` (its map, frame and bound process)
    config : the run's configuration, with ``[tree]``.
    """

    def __init__(self, tree: Tree, paths: np.ndarray, law: TreeLaw, prepared: Any, config: dict[str, Any]) -> None:
        from .synthesis import BlockLayout, Synthesis

        self.tree = tree
        self.paths = paths
        self.law = law
        self.prepared = prepared
        self.origin = prepared.x0
        self.config = config
        mesh, smap = prepared.mesh, prepared.map
        self.layout = BlockLayout.for_run(len(tree.names), mesh.n_vertices, prepared.simulator.basis.size,
                                          prepared.synthesis.method)
        gains = smap.gains(mesh.vertices)
        self.synthesis = Synthesis(prepared.basis_rows, mesh.vertices,
                                   prepared.frame.scale if gains is None else gains,
                                   self.layout, precision=prepared.synthesis.precision,
                                   method=prepared.synthesis.method)

    @property
    def nodes(self) -> list[str]:
        return list(self.tree.names)

    @property
    def n_paths(self) -> int | None:
        return None if self.paths.ndim == 3 else self.paths.shape[0]

    @cached_property
    def vertices(self) -> np.ndarray:
        """(N, V, 3) (or (P, N, V, 3)) the mesh at every node, in node order."""
        paths = self.paths if self.paths.ndim == 4 else self.paths[None]
        out = self.synthesis.frames(paths, self.origin).transpose(0, 1, 3, 2)
        return out if self.paths.ndim == 4 else out[0]

    def node(self, name: str) -> np.ndarray:
        """(V, 3) (or (P, V, 3)) the vertices of the node called ``name``."""
        return self.vertices[..., self.tree.index(name), :, :]

    def save(self, folder: str | os.PathLike, *, overwrite: bool = False) -> None:
        """Write the run into a run folder: the nodes take the place of frames, their depths that of times."""
        from .runfolder import RunFolder

        with RunFolder(folder, overwrite=overwrite) as out:
            self.write(out.path)

    def write(self, path: str | os.PathLike) -> None:
        """Write the run's files into the folder ``path`` (:meth:`save` does so inside a run folder)."""
        group = self.prepared.create_store(
            path, n_paths=self.n_paths, coefficients=False, times=self.tree.depth, layout=self.layout,
            attributes={"nodes": list(self.tree.names), "tree": self.tree.to_newick()},
        )
        group["vertices"][...] = self.vertices
        group["paths"][...] = self.paths
        self.prepared.describe(path, self.config)


def run_tree(
    simulator: Simulator,
    vertices: Any,
    faces: Any = None,
    *,
    tree: Tree | str | os.PathLike,
    seed: int = 0,
    n_paths: int | None = None,
    scale: str | float = "rms-radius",
    allow_folds: bool = False,
    precision: str = "float64",
    synthesis: str = "auto",
) -> TreeRun:
    """Run ``simulator``'s process along ``tree`` from the mesh's shape at the root.

    Path ``i`` draws its ``(N, K, 3)`` normal numbers from its own generator (the seed's
    child ``i``), so it is the same in any batch. See the module docstring for the law.
    """
    from .validation import int_parameter

    tr = read_tree(tree)
    P = 1 if n_paths is None else int_parameter(n_paths, "n_paths", low=1)
    prepared = simulator.prepare(
        vertices, faces, times=np.array([0.0, float(tr.depth.max())]), seed=seed, scale=scale,
        allow_folds=allow_folds, precision=precision, synthesis=synthesis, n_paths=n_paths,
    )
    law = tree_law(prepared.process, tr, prepared.x0, simulator.eigenvalues)
    x = simulate_tree(law, path_generators(seed, P))
    config = dict(prepared.config)
    run = dict(config["run"])
    run.pop("times", None)
    config["run"] = run
    config["tree"] = {"newick": tr.to_newick()}
    return TreeRun(tr, x if n_paths is not None else x[0], law, prepared, config)
