"""Manifold harmonics: the eigenfunctions of a mesh's own Laplace–Beltrami operator.

The basis ``manifold-harmonics`` lives on the surface itself (its
:attr:`~stochshape.basis.Basis.domain` is ``"mesh"``), not on the sphere: it needs no
spherical map, so it runs on any manifold triangle mesh, closed of any genus or open with
boundary. The parameterisation ``intrinsic`` goes with it: it maps each vertex to itself.

**The operator.** With the cotangent stiffness matrix ``L`` (libigl's ``cotmatrix``,
negated so that it is positive semi-definite) and a diagonal mass matrix ``M`` (libigl's
``massmatrix``, Voronoi or barycentric), the elements are the first ``K`` solutions of
the generalised problem ``L phi = lambda M phi``, in increasing ``lambda``, normalised so
that ``Phi^T M Phi = I``. On an open mesh the unconstrained cotangent operator is the
Neumann (natural) condition: the boundary is free.

**Units.** The operator is computed on the mesh in units of its own size ``R``, its
area-weighted RMS radius about its area-weighted centroid (what
:class:`~stochshape.simulator.ShapeFrame` uses): ``M`` is the mass of the scaled mesh and
``lambda_k`` the eigenvalue of the scaled mesh, ``R^2`` times that of the mesh in its
file's units. So the elements and the law are unit-free: a mesh scaled by ``c`` has the
same basis values and eigenvalues. On the unit sphere the elements tend to the spherical
harmonics (``lambda = l (l + 1)``, with multiplicity ``2 l + 1``) and ``M`` to the area
measure, total ``4 pi``.

**Frequencies.** Covariances act on the degree-equivalent frequency (see
:mod:`stochshape_plugins.covariances`); the frequency of element ``k`` is the ``f >= 1``
with ``f (f - 1) = lambda_k``, so that the Bessel potential is ``(1 + lambda_k)^(-s)``
(the eigenvalue in units of ``R``), as on the sphere, where ``f = l + 1``. Levels are
``round(f - 1)``, the nearest degree.

**Solver.** Shift-invert Lanczos (``scipy.sparse.linalg.eigsh`` with ``sigma`` slightly
below 0, so that ``L - sigma M`` is positive definite although ``L`` is singular): one
sparse factorisation (:class:`ShiftedFactor`), reused by every Lanczos step, on one BLAS
thread. An update of the operator (a bound basis bound to another shape of the same
connectivity, as ``update_every`` does) makes block shift-invert subspace iterations from
the previous eigenvectors and guard vectors (:func:`update_eigenpairs`) and accepts them
once a bound on the error of the step covariance they give, weighted by the run's
covariance (:func:`law_error_bound`), is at most :data:`UPDATE_TOLERANCE`; otherwise it
makes the full solve on the same factorisation.

**Meshes.** The mesh must be manifold (no edge shared by more than two faces, no bow-tie
vertex), without unreferenced vertices or zero-area faces, and have more vertices than
modes. A mesh of several components is supported: the operator is block-diagonal, with
one zero eigenvalue (a constant mode, a translation) per component, so the components
move independently, each with the variance of the covariance's value at ``lambda = 0``.
"""

from __future__ import annotations

import copy
import hashlib
import math
from collections.abc import Callable
from functools import cached_property
from typing import ClassVar, NamedTuple

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from stochshape import Basis, MapQuality, MeshError, Parameterisation, SphericalMap, hookimpl
from stochshape.errors import InputError, NumericalError
from stochshape.mesh import Mesh
from stochshape.meshcheck import check_mesh
from stochshape.speed import SPDFactor, side_by_side
from stochshape.validation import as_points, choice_parameter, int_parameter

#: The mass matrices offered (both diagonal, so the vertices are an exact quadrature).
MASS_KINDS: tuple[str, ...] = ("voronoi", "barycentric")
#: The shift of the shift-invert solve, in units of the shape's size (``lambda_1`` of the unit sphere is 2).
SHIFT = -1e-2
#: Lanczos iterations allowed per mode before the solve is reported as not converging.
MAXITER_PER_MODE = 100
#: Relative tolerance of the eigenpairs (ARPACK's ``tol``; 0 means machine precision).
TOLERANCE = 1e-10
#: Block solves an update of the operator tries before the full solve.
UPDATE_MAX_ITERATIONS = 3
#: The largest bound on the relative error of a step's covariance that an update accepts (see ``docs/model.md``).
UPDATE_TOLERANCE = 2e-3
#: The relative residual ``tau / rho`` in ``T`` below which the ``(k+1)``-th Ritz pair brackets ``lambda_{k+1}``.
NEXT_BRACKET = 1e-2
#: Seed of the fixed vector against which each eigenvector's sign is chosen.
SIGN_SEED = 20230607
#: Largest distance, relative to the mesh's RMS radius, at which a point counts as a vertex in :meth:`evaluate`.
VERTEX_TOLERANCE = 1e-9


def _sphere_levels(n: int) -> np.ndarray:
    """The degrees of the first ``n`` spherical harmonics: ``l`` repeated ``2 l + 1`` times."""
    L = math.isqrt(max(n - 1, 0))
    return np.repeat(np.arange(L + 1, dtype=np.int64), 2 * np.arange(L + 1) + 1)[:n]


def mesh_operator(vertices: np.ndarray, faces: np.ndarray, mass: str = "voronoi") -> tuple[sp.csc_matrix, np.ndarray]:
    """The cotangent stiffness ``L`` (positive semi-definite, CSC) and the diagonal of the mass ``M``.

    Parameters
    ----------
    vertices : (V, 3) float64, faces : (F, 3) int64.
    mass : ``"voronoi"`` or ``"barycentric"`` (libigl's lumped mass matrices).

    Returns
    -------
    L : (V, V) sparse ``-cotmatrix``; m : (V,) the mass of each vertex.
    """
    import igl

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    L = -igl.cotmatrix(v, f)
    kind = igl.MASSMATRIX_TYPE_VORONOI if mass == "voronoi" else igl.MASSMATRIX_TYPE_BARYCENTRIC
    m = np.asarray(igl.massmatrix(v, f, kind).diagonal(), dtype=np.float64)
    return sp.csc_matrix(L), m


class ShiftedFactor:
    """One sparse factorisation of ``L - SHIFT M``, reused by every solve of an eigen-solve.

    ``L - sigma M`` with ``sigma < 0`` is symmetric positive definite, so it is factored as
    such (:class:`stochshape.speed.SPDFactor`, an ``L D L^T`` in a minimum-degree order).
    :meth:`refactor` factors the operator of another shape of the same connectivity in
    place, reusing the ordering and symbolic analysis (an update of ``update_every``).

    Parameters
    ----------
    L : (V, V) symmetric positive semi-definite sparse matrix.
    m : (V,) positive masses.
    what : the mesh, for messages.

    Raises
    ------
    NumericalError
        If the shifted matrix is singular, with what to change.
    """

    def __init__(self, L: sp.spmatrix, m: np.ndarray, what: str = "the mesh") -> None:
        self._factor: SPDFactor | None = None
        self.refactor(L, m, what)

    def refactor(self, L: sp.spmatrix, m: np.ndarray, what: str = "the mesh") -> ShiftedFactor:
        """Factor ``L - SHIFT M`` of these matrices in place of the last; returns this factorisation."""
        A = sp.csc_matrix(L - SHIFT * sp.diags(m))
        try:
            self._factor = SPDFactor(A) if self._factor is None else self._factor.update(A)
        except RuntimeError as exc:  # a zero pivot
            self._factor = None
            raise NumericalError(
                f"the shifted operator of {what} could not be factorised ({exc}): remove its degenerate triangles "
                "(stochshape simulate --repair) or remesh it"
            ) from None
        self.shape = A.shape
        return self

    def solve(self, b: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
        """``(L - SHIFT M)^(-1) (scale b)`` for a vector or a block of columns (``scale``: row weights, say ``m``)."""
        assert self._factor is not None
        return self._factor.solve(b, scale)

    def operator(self) -> spla.LinearOperator:
        """The inverse as a :class:`~scipy.sparse.linalg.LinearOperator` (``eigsh``'s ``OPinv``)."""
        return spla.LinearOperator(self.shape, matvec=self.solve, matmat=self.solve, dtype=np.float64)

    def __getstate__(self) -> dict:
        raise TypeError("a ShiftedFactor is a workspace of one process and is not pickled")


def _fix_signs(phi: np.ndarray, m: np.ndarray) -> np.ndarray:
    """M-normalise each column and make it positive against a fixed generic vector of the vertex indices.

    Not the largest entry, which a mirror symmetry of the mesh makes ambiguous.
    """
    phi = phi / np.sqrt(np.einsum("vk,v,vk->k", phi, m, phi))
    probe = np.random.default_rng(SIGN_SEED).standard_normal(len(m))
    return phi * np.where(probe @ phi < 0, -1.0, 1.0)


def eigenpairs(
    L: sp.spmatrix,
    m: np.ndarray,
    k: int,
    *,
    v0: np.ndarray | None = None,
    what: str = "the mesh",
    factor: ShiftedFactor | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest eigenpairs of ``L phi = lambda diag(m) phi``, by shift-invert Lanczos.

    One factorisation of ``L - SHIFT M`` (``factor``, made here if not given) serves every
    Lanczos step. ARPACK's dense work is level-2 BLAS on ``(V, ncv)`` blocks, which extra
    BLAS threads do not speed up (they busy-wait on a shared machine), so the solve runs on
    one BLAS thread.

    Parameters
    ----------
    L : (V, V) symmetric positive semi-definite sparse matrix.
    m : (V,) positive masses.
    k : number of pairs, ``1 <= k < V``.
    v0 : optional start vector of the Lanczos iteration (for example a previous eigenvector).
    what : the mesh, for messages.
    factor : the factorisation of ``L - SHIFT M``, if already made.

    Returns
    -------
    lam : (k,) increasing eigenvalues, clipped at 0 (the cotangent operator is positive
        semi-definite; round-off gives ``-1e-14``).
    phi : (V, k) eigenvectors with ``phi^T diag(m) phi = I``.

    Raises
    ------
    NumericalError
        If the Lanczos iteration does not converge or the shifted matrix is singular; the
        message says what to change.
    """
    from threadpoolctl import threadpool_limits

    M = sp.diags(m).tocsc()
    with threadpool_limits(1):
        factor = ShiftedFactor(L, m, what) if factor is None else factor
        try:
            lam, phi = spla.eigsh(
                L, k=k, M=M, sigma=SHIFT, which="LM", v0=v0, tol=TOLERANCE, maxiter=MAXITER_PER_MODE * max(k, 20),
                OPinv=factor.operator(),
            )
        except spla.ArpackNoConvergence as exc:
            raise NumericalError(
                f"the eigen-solve of {what} did not converge ({len(exc.eigenvalues)} of {k} modes): ask for fewer "
                "modes (basis.n_modes), or remesh the surface without near-degenerate triangles"
            ) from None
    order = np.argsort(lam, kind="stable")
    # M-normalise once more (ARPACK's vectors are M-orthonormal to its tolerance) and fix each sign.
    return np.maximum(lam[order], 0.0), _fix_signs(phi[:, order], m)


def _rayleigh_ritz(L: sp.spmatrix, m: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All Ritz pairs of ``L phi = lambda M phi`` in the span of the columns of ``X``, increasing.

    The projected pencil ``(X^T L X, X^T M X)``, scaled to unit diagonal (the columns to unit
    ``M``-norm), is solved directly (no orthogonalisation of the tall block): the Ritz
    vectors are ``M``-orthonormal. The columns must be far from dependent (eigenvector
    approximations and their shift-invert images are). The two projections, and then the
    two halves of the Ritz vectors' rows, are made side by side on pool threads, a fixed
    split, so the numbers are the same on any machine.
    """
    H, G = side_by_side(lambda: X.T @ np.asarray(L @ X), lambda: X.T @ (m[:, None] * X))
    d = 1.0 / np.sqrt(np.diag(G))
    dd = np.outer(d, d)
    theta, S = scipy.linalg.eigh(0.5 * (H + H.T) * dd, 0.5 * (G + G.T) * dd)
    S = d[:, None] * S
    out = np.empty((len(X), S.shape[1]))
    half = len(X) // 2
    side_by_side(lambda: np.matmul(X[:half], S, out=out[:half]), lambda: np.matmul(X[half:], S, out=out[half:]))
    return theta, out


def _m_norms(X: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The ``M``-norm of each column."""
    return np.sqrt(np.einsum("vk,v,vk->k", X, m, X))


class UpdateBound(NamedTuple):
    """What the shift-invert residuals of a block of Ritz pairs bound (see :func:`law_error_bound`)."""

    #: The bound on the relative error of the step's covariance (the acceptance test).
    law: float
    #: ``(k,)`` bounds on the sine of the angle of each Ritz vector to the span of the first ``k`` eigenvectors.
    sines: np.ndarray
    #: ``(k,)`` lower ends of the intervals that hold each eigenvalue (the Ritz values are the upper ends).
    lower: np.ndarray
    #: The lower bound on ``lambda_{k+1}`` the sines use.
    next_eigenvalue: float


def law_error_bound(
    X: np.ndarray,
    theta: np.ndarray,
    Y: np.ndarray,
    m: np.ndarray,
    k: int,
    variances: Callable[[np.ndarray], np.ndarray] | None = None,
) -> UpdateBound:
    """How far the step covariance of the first ``k`` Ritz pairs can be from that of the first ``k`` eigenpairs.

    ``X`` holds ``M``-orthonormal Ritz vectors (at least ``k + 1`` of them) with Ritz values
    ``theta``, and ``Y = (L - SHIFT M)^(-1) M X`` (the next subspace iteration's block solve).
    In the ``M`` inner product, with ``T = (L - SHIFT M)^(-1) M``:

    * **sines.** The shift-invert residual ``s_i = x_i - (theta_i - SHIFT) T x_i`` has the
      component ``(lambda_j - theta_i) / (lambda_j - SHIFT)`` of ``x_i`` along each
      eigenvector ``j``; above ``theta_i`` that factor grows with ``lambda_j``, so the part
      of ``x_i`` outside the span of the first ``k`` eigenvectors has norm (the sine ``e_i``)
      at most ``||s_i|| (lambda_{k+1} - SHIFT) / (lambda_{k+1} - theta_i)``, and at most 1.
    * **eigenvalues.** ``rho_i = x_i^T M T x_i`` and ``tau_i = ||T x_i - rho_i x_i||`` put an
      eigenvalue ``mu`` of ``T`` within ``tau_i`` of ``rho_i``, and, when the next one below is
      under ``rho_{i+1} + tau_{i+1} < rho_i`` (``i + 1 <= k``), at most ``tau_i^2 / (rho_i -
      rho_{i+1} - tau_{i+1})`` above it (Kato–Temple); so an eigenvalue in ``[SHIFT + 1 / (rho_i +
      that), theta_i]`` (Ritz values are upper bounds, by Cauchy interlacing). For
      ``i = k + 1`` the lower end bounds ``lambda_{k+1}``, assuming the
      ``k + p`` vectors miss none of the first ``k + 1`` eigenvalues (they start from the
      previous shape's, a small deformation away) and that the ``(k + 1)``-th pair has
      converged (``tau_{k+1} <= 0.01 rho_{k+1}``); until it has, the bound on ``lambda_{k+1}``
      is ``theta_k`` (the last pair's sine is then 1, which costs the bound
      ``sqrt(2) w(theta_k)``): guard vectors that have not converged may bracket an eigenvalue
      past ``lambda_{k+1}``.

    With ``w`` the covariance's variance as a function of the eigenvalue (``variances``;
    uniform without it, the case of the identity covariance), ``C = Phi_k w(Lambda) Phi_k^T``
    the step covariance of the exact pairs and ``C'`` that of the Ritz pairs (both in
    ``L^2(M)``, per unit time and length), the relative error ``||C' - C||_F / ||C||_F``
    is bounded, to first order in the residuals, by

    ``law = sqrt(a^2 + 2 c^2 + d^2) / sqrt(sum_i w_i^2)``, with ``w_i = w(theta_i)``,
    ``c^2 = sum_i w_i^2 e_i^2``, ``d = sum_i w_i e_i^2`` and
    ``a = sqrt(sum_i (w(lower_i) - w_i)^2) + d``.

    ``C' - C`` splits into three blocks, orthogonal in the Frobenius inner product: inside
    the span of the exact eigenvectors (``a``: the error of each variance, and the parts of
    the Ritz vectors and of the eigenvectors outside the other's span), the two cross
    blocks between that span and its complement (``c`` each: each scaled Ritz vector's part
    outside it), and the complement (``d``). Rotations within the span (a cluster split
    differently) enter only at second order, so no gap inside the block enters.

    Parameters
    ----------
    X : (V, j) ``M``-orthonormal Ritz vectors, ``j > k``, in increasing ``theta``.
    theta : (j,) their Ritz values.
    Y : (V, j) ``(L - SHIFT M)^(-1) M X``.
    m : (V,) the masses.
    k : the pairs the law uses.
    variances : the covariance's variance of a mode as a function of its eigenvalue, or ``None``.

    Returns
    -------
    UpdateBound
    """
    rho = np.einsum("vk,v,vk->k", X, m, Y)
    # the spread of T x_i about rho_i, and the shift-invert residuals of the first k (below)
    tau, s = side_by_side(
        lambda: _m_norms(Y - X * rho, m), lambda: _m_norms(X[:, :k] - Y[:, :k] * (theta[:k] - SHIFT), m)
    )
    # Kato-Temple: with the next eigenvalue of T below rho_i under rho_{i+1} + tau_{i+1}, the one near rho_i
    # is within tau_i^2 / (rho_i - rho_{i+1} - tau_{i+1}) above it (and within tau_i in any case).
    # Only inside the block: a guard vector that has not converged may bracket an eigenvalue past the next one.
    below = np.append(rho[1:] + tau[1:], -np.inf)
    below[k - 1 :] = -np.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        above = np.where(rho > below, np.minimum(tau, tau**2 / (rho - below)), tau)
        lower = np.where(rho + above > 0, SHIFT + 1.0 / (rho + above), -np.inf)
    # No lower end above a later one (the pairing of brackets and eigenvalues is by order).
    lower = np.minimum.accumulate(np.minimum(lower, theta)[::-1])[::-1]
    # The (k+1)-th pair brackets lambda_{k+1} once it has converged (to 1 % in T); before, only theta_k is safe.
    nxt = float(lower[k]) if tau[k] <= NEXT_BRACKET * rho[k] else float(min(lower[k], theta[k - 1]))
    gap = nxt - theta[:k]
    with np.errstate(divide="ignore", invalid="ignore"):
        sines = np.where(gap > 0, s * (nxt - SHIFT) / gap, 1.0)
    sines = np.minimum(sines, 1.0)
    lo = np.maximum(lower[:k], 0.0)
    th = np.maximum(theta[:k], 0.0)
    if variances is None:
        w, w_lo = np.ones(k), np.ones(k)
    else:
        w = np.asarray(variances(th), dtype=np.float64)
        w_lo = np.asarray(variances(lo), dtype=np.float64)
    norm = float(np.sqrt(np.sum(w**2)))
    if not norm > 0.0:
        return UpdateBound(0.0, sines, lower[:k], nxt)
    cross = float(np.sum(w**2 * sines**2))  # squared
    outside = float(np.sum(w * sines**2))
    inside = math.sqrt(np.sum((w_lo - w) ** 2)) + outside
    return UpdateBound(math.sqrt(inside**2 + 2.0 * cross + outside**2) / norm, sines, lower[:k], nxt)


class Update(NamedTuple):
    """The result of :func:`update_eigenpairs`."""

    #: ``(k,)`` increasing eigenvalues, clipped at 0.
    eigenvalues: np.ndarray
    #: ``(V, k)`` ``M``-orthonormal eigenvectors, signs as :func:`eigenpairs` fixes them.
    vectors: np.ndarray
    #: The block solves made, or ``-1`` where the full solve gave the pairs.
    iterations: int
    #: The bound on the relative error of the step covariance that was met (0 after the full solve).
    bound: float
    #: ``(V, p)`` guard vectors for the next update (the Ritz vectors after the first ``k``, one block solve on).
    guards: np.ndarray
    #: The factorisation of this operator, for the next update to refactor.
    factor: ShiftedFactor


def update_eigenpairs(
    L: sp.spmatrix,
    m: np.ndarray,
    k: int,
    previous: np.ndarray,
    *,
    variances: Callable[[np.ndarray], np.ndarray] | None = None,
    tolerance: float = UPDATE_TOLERANCE,
    what: str = "the mesh",
    guard: int | None = None,
    max_iterations: int = UPDATE_MAX_ITERATIONS,
    factor: ShiftedFactor | None = None,
) -> Update:
    """The ``k`` smallest eigenpairs of ``L phi = lambda diag(m) phi`` to the accuracy the law needs.

    For an operator close to one whose eigenvectors are known (the shape a few steps
    earlier). ``L - SHIFT M`` is factorised once. The ``k + p`` start vectors (``previous``,
    padded with fixed pseudo-random guard vectors) are mapped by one block solve
    ``Y = (L - SHIFT M)^(-1) M X``, which is not checked: they are eigenvectors of a shape
    that has moved since, which the law does not take as they are. Then each iteration gives
    ``Y`` the Rayleigh–Ritz step of the generalised problem (scaled to unit ``M``-norm, the
    projected pencil solved directly), makes one block solve of its Ritz vectors, and from
    it the bound :func:`law_error_bound` on the relative error of the step covariance under
    the Ritz pairs against the exact first ``k`` eigenpairs, weighted by the covariance
    (``variances``). If the bound is at most ``tolerance`` the Ritz pairs are accepted;
    otherwise the next subspace is the new ``Y`` (block shift-invert subspace iteration).
    After ``max_iterations`` block solves without acceptance the full shift-invert Lanczos
    solve (:func:`eigenpairs`) runs on the same factorisation.

    Parameters
    ----------
    L : (V, V) symmetric positive semi-definite sparse matrix.
    m : (V,) positive masses.
    k : number of pairs, ``1 <= k < V``.
    previous : (V, j) start vectors, ``j >= k`` (extra ones count as guard vectors).
    variances : the covariance's variance of a mode as a function of its eigenvalue (``None``: uniform).
    tolerance : the largest accepted bound on the relative error of the step covariance.
    what : the mesh, for messages.
    guard : the guard vectors ``p`` (default ``max(8, k // 4)``, at most ``V - 1 - k``).
    max_iterations : the most block solves (at least 2, the first unchecked) before the full solve.
    factor : a factorisation of an earlier operator of the same connectivity, refactored
        in place with its analysis reused (made afresh if ``None``).

    Returns
    -------
    Update

    Raises
    ------
    NumericalError
        As :func:`eigenpairs`, if the fallback fails.
    """
    from threadpoolctl import threadpool_limits

    V = len(m)
    p = max(8, k // 4) if guard is None else guard
    width = max(min(k + p, V - 1), k + 1)
    start = np.asarray(previous, dtype=np.float64)[:, :width]
    if start.shape[1] < width:
        extra = np.random.default_rng(SIGN_SEED + 1).standard_normal((V, width - start.shape[1]))
        start = np.hstack([start, extra])
    with threadpool_limits(1):  # results independent of thread counts; threads only contend here
        factor = ShiftedFactor(L, m, what) if factor is None else factor.refactor(L, m, what)
        Y = factor.solve(start, m)
        for iteration in range(2, max(max_iterations, 2) + 1):
            theta, X = _rayleigh_ritz(L, m, Y)
            Y = factor.solve(X, m)
            bound = law_error_bound(X, theta, Y, m, k, variances)
            if bound.law <= tolerance:
                lam = np.maximum(theta[:k], 0.0)
                # Y is one shift-invert iteration further on: better guard vectors for the next update.
                return Update(lam, _fix_signs(X[:, :k], m), iteration, bound.law, Y[:, k:], factor)
        lam, phi = eigenpairs(L, m, k, v0=X[:, 0], what=what, factor=factor)
    return Update(lam, phi, -1, 0.0, X[:, k:], factor)


def _fingerprint(vertices: np.ndarray, faces: np.ndarray) -> str:
    h = hashlib.blake2b(digest_size=16)
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return h.hexdigest()


class ManifoldHarmonics(Basis):
    """The first ``n_modes`` eigenfunctions of the mesh's cotangent Laplace–Beltrami operator.

    A basis on the domain ``"mesh"`` (see the module docstring for the operator, the units
    and the solver). Built from a config it is a template of ``n_modes`` elements; the
    simulator binds it to the mesh it runs (:meth:`bind`), which computes the eigenpairs.
    Before it is bound, its levels and frequencies are those of the first ``n_modes``
    spherical harmonics (the limit of the bound ones on a round shape), so that a
    :class:`~stochshape.Simulator` can check its components before it sees a mesh.

    Parameters
    ----------
    n_modes : the number ``K`` of eigenfunctions (at least 1, fewer than the mesh's vertices).
    mass : ``"voronoi"`` (the default) or ``"barycentric"`` lumped mass matrix.
    update_every : recompute the operator on the current shape every this many steps
        (0: never, the operator of the start shape throughout); see
        :mod:`stochshape_plugins.evolving` and ``docs/model.md``.

    Once bound, :meth:`evaluate` takes points of the mesh: at a vertex (to
    ``1e-9`` of the RMS radius) it gives the eigenvector's entry, elsewhere the linear
    interpolation at the nearest point of the surface. :meth:`quadrature` is the vertices
    with their masses (in units of ``R^2``): exact for products of elements, since ``M``
    is diagonal.
    """

    name = "manifold-harmonics"
    domain: ClassVar[str] = "mesh"
    #: The elements are piecewise linear on the mesh: in ``H^s`` for ``s < 3/2``.
    smoothness: ClassVar[float] = 1.5
    check_params = ({"n_modes": 16}, {"n_modes": 9, "mass": "barycentric"})
    invalid_params = (
        {"n_modes": 0}, {"n_modes": 2.5}, {"n_modes": "8"}, {"mass": "full"}, {"update_every": -1},
        {"update_every": 1.5},
    )

    def __init__(self, *, n_modes: int = 64, mass: str = "voronoi", update_every: int = 0) -> None:
        int_parameter(n_modes, "n_modes", low=1, high=100_000)
        choice_parameter(mass, "mass", MASS_KINDS)
        int_parameter(update_every, "update_every", low=0)
        self.n_modes = n_modes
        self.mass = mass
        self.update_every = update_every
        self._mesh: tuple[np.ndarray, np.ndarray, str] | None = None
        self._bound_cache: ManifoldHarmonics | None = None
        #: How the eigenpairs were found: 0 a first solve, ``n > 0`` an update accepted after ``n``
        #: block solves from the previous eigenvectors, -1 an update by the full solve.
        self.update_iterations = 0
        #: The bound on the relative error of the step covariance that the update met (0: exact to the solver).
        self.update_bound = 0.0
        self._guards = np.empty((0, 0))
        self._factor: ShiftedFactor | None = None

    def __getstate__(self) -> dict:
        """The state without the factorisation (a workspace of this process; an update makes it afresh)."""
        state = self.__dict__.copy()
        state["_factor"] = None
        return state

    @classmethod
    def with_size(cls, size: int) -> ManifoldHarmonics:
        """``size`` modes exactly (any ``K`` is a member of the family)."""
        int_parameter(size, "size", low=1)
        return cls(n_modes=size)

    # -- binding ------------------------------------------------------------------------------

    @property
    def bound(self) -> bool:
        return self._mesh is not None

    def bound_to(self, vertices: np.ndarray, faces: np.ndarray) -> bool:
        if self._mesh is None:
            return False
        v, f, key = self._mesh
        if v is vertices and f is faces:
            return True
        return np.shape(vertices) == v.shape and np.shape(faces) == f.shape and _fingerprint(vertices, faces) == key

    def bind(
        self,
        mesh: Mesh | np.ndarray,
        faces: np.ndarray | None = None,
        *,
        variances: Callable[[Basis], np.ndarray] | None = None,
    ) -> ManifoldHarmonics:
        """This basis on a mesh (a :class:`~stochshape.mesh.Mesh`, or its two arrays): the eigenpairs of its operator.

        See the module docstring. The mesh's cached centroid and RMS radius give the operator's unit.

        Returns a bound copy (or ``self`` if already bound to this mesh); the last binding
        is kept, so binding the same mesh again costs nothing. A bound basis bound to another
        shape of the same connectivity (an update of the operator) starts from its own
        eigenvectors and guard vectors (:func:`update_eigenpairs`) and accepts eigenpairs whose
        step covariance is within :data:`UPDATE_TOLERANCE` of the exact one; its
        ``update_iterations`` says how (block solves made, ``-1`` where the full solve ran,
        ``0`` for a first solve) and ``update_bound`` the bound met.

        Parameters
        ----------
        mesh, faces : the mesh.
        variances : for an update, the covariance's variances in a basis
            (``Covariance.eigenvalues``), which weight the accepted error; without it every
            mode weighs the same (the strictest case).

        Raises
        ------
        MeshError
            A non-manifold mesh, unreferenced vertices, zero-area faces, or no more
            vertices than modes; each with its fix.
        NumericalError
            An eigen-solve that does not converge, with what to change.
        """
        mesh = Mesh.of(mesh, faces)  # arrays are checked here, once (laid out by column, as the operator reads them)
        v, f = mesh.vertices, mesh.faces
        if self.bound_to(v, f):
            return self
        cached = self._bound_cache
        if cached is not None and cached.bound_to(v, f):
            return cached
        out = type(self)(**self.get_params())
        warm = self._mesh is not None and self._mesh[1].shape == f.shape and np.array_equal(self._mesh[1], f)
        if warm:
            weights = None if variances is None else self._variances_at(variances)
            out._attach(
                mesh, previous=np.hstack([self._phi, self._guards]), variances=weights, components=self.n_components,
                workspace=self._factor,
            )
            self._factor = None  # refactored for the new shape: no longer this shape's
        else:
            out._attach(mesh)
        if self._mesh is None:  # a template keeps its last binding; a bound basis keeps none (no chain of them)
            self._bound_cache = out
        return out

    def _variances_at(self, variances: Callable[[Basis], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        """The covariance's variances as a function of this basis' eigenvalues (a copy with others)."""

        def at(eigenvalues: np.ndarray) -> np.ndarray:
            proxy = copy.copy(self)
            proxy._eigenvalues = np.asarray(eigenvalues, dtype=np.float64)
            return np.asarray(variances(proxy), dtype=np.float64)

        return at

    def _attach(
        self,
        mesh: Mesh,
        previous: np.ndarray | None = None,
        variances: Callable[[np.ndarray], np.ndarray] | None = None,
        components: int | None = None,
        workspace: ShiftedFactor | None = None,
    ) -> None:
        v, f = mesh.vertices, mesh.faces
        V = len(v)
        if components is None:  # else the connectivity of a checked mesh, whose new areas the Mesh checked
            report = check_mesh(mesh)
            if report.non_manifold_edges or report.non_manifold_vertices:
                raise MeshError(
                    f"manifold-harmonics needs a manifold mesh; this one has {report.non_manifold_edges} edges shared "
                    f"by more than two faces and {report.non_manifold_vertices} bow-tie vertices: split them "
                    "(e.g. libigl's split_nonmanifold) or remesh"
                )
            components = report.components  # a Mesh has no unused vertex and no zero-area face
        if self.n_modes >= V:
            raise MeshError(
                f"manifold-harmonics asks for {self.n_modes} modes of a mesh of {V} vertices; a mesh has at most as "
                f"many modes as vertices, and the solver needs fewer: set basis.n_modes below {V} or refine the mesh"
            )
        centre, R = mesh.centroid, mesh.rms_radius
        L, m = mesh_operator((v - centre) / R, f, self.mass)
        what = f"the {V}-vertex mesh"
        if previous is None:
            factor = ShiftedFactor(L, m, what)
            lam, phi = eigenpairs(L, m, self.n_modes, v0=np.sqrt(m) / np.sqrt(m.sum()), what=what, factor=factor)
        else:  # the same connectivity, another shape: start from the eigenvectors of the last one
            update = update_eigenpairs(L, m, self.n_modes, previous, variances=variances, what=what, factor=workspace)
            lam, phi, self.update_iterations, self.update_bound = update[:4]
            self._guards, factor = update.guards, update.factor
        # an operator that will be updated keeps its factorisation, which the update refactors in place
        self._factor = factor if self.update_every else None
        self._mesh = (v, f, _fingerprint(v, f))
        self._R = R
        self._centre = centre
        self._mass = m
        self._eigenvalues = lam
        self._phi = np.ascontiguousarray(phi)
        if self._guards.shape[0] != V:
            self._guards = np.empty((V, 0))
        self.n_components = components

    def _require_bound(self) -> None:
        if self._mesh is None:
            raise InputError(
                "manifold-harmonics is not bound to a mesh: its elements are those of a mesh's own operator; bind it "
                "with basis.bind(vertices, faces) (a Simulator binds it to the mesh it runs)"
            )

    # -- what a basis reports -------------------------------------------------------------

    @property
    def size(self) -> int:
        return self.n_modes

    @property
    def eigenvalues(self) -> np.ndarray:
        """``(K,)`` eigenvalues ``lambda_k`` of ``-Delta`` on the mesh in units of its RMS radius (bound only)."""
        self._require_bound()
        return self._eigenvalues

    @property
    def vectors(self) -> np.ndarray:
        """``(V, K)`` the eigenvectors, ``Phi^T M Phi = I`` (bound only)."""
        self._require_bound()
        return self._phi

    @property
    def masses(self) -> np.ndarray:
        """``(V,)`` the lumped mass of each vertex in units of ``R^2`` (bound only)."""
        self._require_bound()
        return self._mass

    @property
    def radius(self) -> float:
        """The mesh's RMS radius ``R``, the unit of the operator (bound only)."""
        self._require_bound()
        return self._R

    @property
    def frequencies(self) -> np.ndarray:
        if self._mesh is None:
            return _sphere_levels(self.n_modes).astype(np.float64) + 1.0
        return 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * self._eigenvalues))

    @property
    def levels(self) -> np.ndarray:
        if self._mesh is None:
            return _sphere_levels(self.n_modes)
        return np.maximum.accumulate(np.rint(self.frequencies - 1.0).astype(np.int64))

    def evaluate(self, points: np.ndarray) -> np.ndarray:
        self._require_bound()
        pts = self._points(points)
        v, f, _ = self._mesh
        if pts is v or (pts.shape == v.shape and np.array_equal(pts, v)):
            return self._phi.copy()
        dist, idx = self._tree.query(pts)
        out = np.empty((len(pts), self.size))
        at_vertex = dist <= VERTEX_TOLERANCE * self._R
        out[at_vertex] = self._phi[idx[at_vertex]]
        rest = np.flatnonzero(~at_vertex)
        if rest.size:
            import igl

            _, face, closest = igl.point_mesh_squared_distance(np.ascontiguousarray(pts[rest]), v, f)
            tri = f[face]
            bary = igl.barycentric_coordinates(closest, v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]])
            out[rest] = np.einsum("nj,njk->nk", bary, self._phi[tri])
        return out

    @cached_property
    def _tree(self):
        from scipy.spatial import cKDTree

        return cKDTree(self._mesh[0])

    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        self._require_bound()
        return self._mesh[0], self._mass

    def _points(self, points: np.ndarray) -> np.ndarray:
        if self._mesh is not None and points is self._mesh[0]:
            return points
        return as_points(points)


class IntrinsicMap(SphericalMap):
    """The map of a mesh onto itself: ``points`` are the vertices, nothing is distorted.

    Its :attr:`domain` is ``"mesh"``: the points are positions on the surface, for a basis
    of that domain. It never folds and its quality report is that of the identity.
    """

    domain: ClassVar[str] = "mesh"

    @cached_property
    def quality(self) -> MapQuality:
        return MapQuality(
            n_faces=len(self.faces), n_flipped=0, solid_angle=4.0 * math.pi, bijective=True, angle_mean=0.0,
            angle_sd=0.0, angle_p95=0.0, beltrami_mean=0.0, area_log_mean=0.0, area_ratio_min=1.0,
        )

    @property
    def folds(self) -> int:
        return 0

    @property
    def bijective(self) -> bool:
        return True

    @property
    def folding(self) -> str | None:
        return None

    def __repr__(self) -> str:
        return f"IntrinsicMap({len(self.points)} vertices)"


class Intrinsic(Parameterisation):
    """The map-free parameterisation: each vertex stays where it is (for bases on the domain ``"mesh"``).

    :meth:`fit` returns an :class:`IntrinsicMap` whose points are the vertices themselves,
    under the additive rule: ``v_i(t) = v_i + R sum_k phi_k(v_i) (c_k(t) - c_k(0))``.
    """

    name = "intrinsic"
    domain: ClassVar[str] = "mesh"
    check_params = ({},)

    def __init__(self) -> None:
        pass

    def fit(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> SphericalMap:
        mesh = Mesh.of(mesh, faces, order="K")  # arrays are checked here, once
        return IntrinsicMap(mesh.vertices, mesh.vertices, mesh.faces, update="additive")


@hookimpl
def register_bases():
    return [ManifoldHarmonics]


@hookimpl
def register_parameterisations():
    return [Intrinsic]
