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
connectivity, as ``update_every`` does) first tries block shift-invert subspace
iterations from the previous eigenvectors (:func:`update_eigenpairs`) and falls back to
the full solve on the same factorisation when they would not meet its tolerance quickly.

**Meshes.** The mesh must be manifold (no edge shared by more than two faces, no bow-tie
vertex), without unreferenced vertices or zero-area faces, and have more vertices than
modes. A mesh of several components is supported: the operator is block-diagonal, with
one zero eigenvalue (a constant mode, a translation) per component, so the components
move independently, each with the variance of the covariance's value at ``lambda = 0``.
"""

from __future__ import annotations

import hashlib
import math
from functools import cached_property
from typing import ClassVar

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from stochshape import Basis, MapQuality, MeshError, Parameterisation, SphericalMap, hookimpl
from stochshape.errors import InputError, NumericalError
from stochshape.mesh import Mesh
from stochshape.meshcheck import check_mesh
from stochshape.validation import as_points, choice_parameter, int_parameter

#: The mass matrices offered (both diagonal, so the vertices are an exact quadrature).
MASS_KINDS: tuple[str, ...] = ("voronoi", "barycentric")
#: The shift of the shift-invert solve, in units of the shape's size (``lambda_1`` of the unit sphere is 2).
SHIFT = -1e-2
#: Lanczos iterations allowed per mode before the solve is reported as not converging.
MAXITER_PER_MODE = 100
#: Relative tolerance of the eigenpairs (ARPACK's ``tol``; 0 means machine precision).
TOLERANCE = 1e-10
#: Subspace iterations an update of the operator tries before the full solve (about half a full solve's cost).
UPDATE_MAX_ITERATIONS = 3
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

    ``L - sigma M`` with ``sigma < 0`` is symmetric positive definite, so the factorisation
    is SuperLU's with a symmetric fill-reducing ordering (minimum degree on ``A^T + A``) and
    diagonal pivoting: about a fifth less fill than the column ordering a general LU uses.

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
        A = sp.csc_matrix(L - SHIFT * sp.diags(m))
        try:
            self._lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        except RuntimeError as exc:  # a singular factorisation
            raise NumericalError(
                f"the shifted operator of {what} could not be factorised ({exc}): remove its degenerate triangles "
                "(stochshape simulate --repair) or remesh it"
            ) from None
        self.shape = A.shape

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``(L - SHIFT M)^(-1) b`` for a vector or a block of columns."""
        return self._lu.solve(np.asarray(b, dtype=np.float64))

    def operator(self) -> spla.LinearOperator:
        """The inverse as a :class:`~scipy.sparse.linalg.LinearOperator` (``eigsh``'s ``OPinv``)."""
        return spla.LinearOperator(self.shape, matvec=self.solve, matmat=self.solve, dtype=np.float64)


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


def _m_orthonormal(X: np.ndarray, sqrt_m: np.ndarray) -> np.ndarray:
    """An ``M``-orthonormal basis of the columns of ``X`` (Householder QR of ``M^(1/2) X``)."""
    Q, _ = np.linalg.qr(sqrt_m[:, None] * X)
    return Q / sqrt_m[:, None]


def _rayleigh_ritz(
    L: sp.spmatrix, m: np.ndarray, Q: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The Ritz pairs of ``L phi = lambda M phi`` in the span of the ``M``-orthonormal ``Q``.

    Returns the Ritz vectors (all of them, increasing), the first ``k`` Ritz values, their
    largest residual ``||L phi_i - lambda_i M phi_i||_{M^-1}`` and the target it must meet,
    ``TOLERANCE (lambda_k - SHIFT)``.
    """
    H = Q.T @ (L @ Q)
    theta, S = np.linalg.eigh(0.5 * (H + H.T))
    X = Q @ S
    lam = theta[:k]
    R = L @ X[:, :k] - (m[:, None] * X[:, :k]) * lam
    residual = float(np.sqrt(np.einsum("vk,v,vk->k", R, 1.0 / m, R)).max())
    return X, lam, residual, TOLERANCE * (max(lam[-1], 0.0) - SHIFT)


def update_eigenpairs(
    L: sp.spmatrix,
    m: np.ndarray,
    k: int,
    previous: np.ndarray,
    *,
    what: str = "the mesh",
    guard: int | None = None,
    max_iterations: int = UPDATE_MAX_ITERATIONS,
) -> tuple[np.ndarray, np.ndarray, int]:
    """The ``k`` smallest eigenpairs of ``L phi = lambda diag(m) phi``, started from nearby eigenvectors.

    For an operator close to one whose eigenvectors are known (the shape a few steps
    earlier): ``L - SHIFT M`` is factorised once, then block shift-invert subspace iterations
    on ``k + p`` vectors (the ``previous`` ones and ``p`` fixed pseudo-random guard vectors)
    each take ``X <- (L - SHIFT M)^(-1) M X``, ``M``-orthonormalise it and make the Rayleigh–Ritz
    step of the generalised problem. The pairs are accepted when every residual of the first
    ``k`` Ritz pairs is at most the full solve's tolerance on the block's scale,
    ``||L phi_i - lambda_i M phi_i||_{M^-1} <= TOLERANCE (lambda_k - SHIFT)``. The
    iterations run only if, from the residuals of the start vectors on the new operator and
    the rate ``(lambda_k - SHIFT) / (lambda_{k+p+1} - SHIFT)`` (Weyl's law for
    ``lambda_{k+p+1}``), they are expected to meet it within ``max_iterations``; otherwise,
    or if they do not, the full shift-invert Lanczos solve (:func:`eigenpairs`) runs on the
    same factorisation.

    With ``eta_i`` the residual of a Ritz pair and ``delta_i`` the distance of its Ritz
    value to the rest of the spectrum, an eigenvalue lies within ``eta_i^2 / delta_i`` of
    it and the angle to its eigenvector (to its eigenspace, for a cluster) is at most
    ``eta_i / delta_i`` (the generalised Rayleigh–Ritz bounds in the ``M`` inner product).

    Parameters
    ----------
    L : (V, V) symmetric positive semi-definite sparse matrix.
    m : (V,) positive masses.
    k : number of pairs, ``1 <= k < V``.
    previous : (V, j) start vectors, ``j >= k`` (extra ones count as guard vectors).
    what : the mesh, for messages.
    guard : the guard vectors ``p`` (default ``max(8, k // 4)``, at most ``V - k``).
    max_iterations : the most subspace iterations tried before the full solve.

    Returns
    -------
    lam : (k,) increasing eigenvalues, clipped at 0.
    phi : (V, k) eigenvectors with ``phi^T diag(m) phi = I``, signs as :func:`eigenpairs` fixes them.
    iterations : the subspace iterations made, or ``-1`` where the full solve gave the pairs.

    Raises
    ------
    NumericalError
        As :func:`eigenpairs`, if the fallback fails.
    """
    from threadpoolctl import threadpool_limits

    V = len(m)
    p = max(8, k // 4) if guard is None else guard
    width = min(k + p, V - 1)
    sqrt_m = np.sqrt(m)
    start = np.asarray(previous, dtype=np.float64)[:, :width]
    if start.shape[1] < width:
        extra = np.random.default_rng(SIGN_SEED + 1).standard_normal((V, width - start.shape[1]))
        start = np.hstack([start, extra])
    with threadpool_limits(1):  # results independent of thread counts; threads only contend here
        factor = ShiftedFactor(L, m, what)
        X, lam, residual, target = _rayleigh_ritz(L, m, _m_orthonormal(start, sqrt_m), k)
        # Subspace iteration reduces the residuals by about (lambda_k - SHIFT) / (lambda_{k+p+1} - SHIFT)
        # per iteration; Weyl's law (lambda_j grows like j on a surface) estimates the denominator.
        rate = (max(lam[-1], 0.0) - SHIFT) / (max(lam[-1], 0.0) * (width + 1) / k - SHIFT)
        needed = 0.0 if residual <= target else math.log(target / residual) / math.log(rate)
        if needed <= max_iterations:
            for iteration in range(1, max_iterations + 1):
                Q = _m_orthonormal(factor.solve(m[:, None] * X), sqrt_m)
                X, lam, residual, target = _rayleigh_ritz(L, m, Q, k)
                if residual <= target:
                    return np.maximum(lam, 0.0), _fix_signs(X[:, :k], m), iteration
    lam, phi = eigenpairs(L, m, k, v0=X[:, 0], what=what, factor=factor)
    return lam, phi, -1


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
        #: How the eigenpairs were found: 0 a first solve, ``n > 0`` an update in ``n`` subspace
        #: iterations from the previous eigenvectors, -1 an update by the full solve.
        self.update_iterations = 0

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

    def bind(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> ManifoldHarmonics:
        """This basis on a mesh (a :class:`~stochshape.mesh.Mesh`, or its two arrays): the eigenpairs of its operator.

        See the module docstring. The mesh's cached centroid and RMS radius give the operator's unit.

        Returns a bound copy (or ``self`` if already bound to this mesh); the last binding
        is kept, so binding the same mesh again costs nothing. A bound basis bound to another
        shape of the same connectivity (an update of the operator) starts from its own
        eigenvectors (:func:`update_eigenpairs`); its ``update_iterations`` says how
        (subspace iterations made, ``-1`` where the full solve ran, ``0`` for a first solve).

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
        out._attach(mesh, previous=self._phi if warm else None)
        if self._mesh is None:  # a template keeps its last binding; a bound basis keeps none (no chain of them)
            self._bound_cache = out
        return out

    def _attach(self, mesh: Mesh, previous: np.ndarray | None = None) -> None:
        v, f = mesh.vertices, mesh.faces
        report = check_mesh(mesh)
        V = len(v)
        if report.non_manifold_edges or report.non_manifold_vertices:
            raise MeshError(
                f"manifold-harmonics needs a manifold mesh; this one has {report.non_manifold_edges} edges shared by "
                f"more than two faces and {report.non_manifold_vertices} bow-tie vertices: split them "
                "(e.g. libigl's split_nonmanifold) or remesh"
            )
        if report.unreferenced_vertices or report.degenerate_faces:
            raise MeshError(
                f"manifold-harmonics needs every vertex in a triangle of positive area; the mesh has "
                f"{report.unreferenced_vertices} unreferenced vertices and {report.degenerate_faces} zero-area faces: "
                "repair it (stochshape simulate --repair, or stochshape.meshio.load_mesh(..., repair=True))"
            )
        if self.n_modes >= V:
            raise MeshError(
                f"manifold-harmonics asks for {self.n_modes} modes of a mesh of {V} vertices; a mesh has at most as "
                f"many modes as vertices, and the solver needs fewer: set basis.n_modes below {V} or refine the mesh"
            )
        centre, R = mesh.centroid, mesh.rms_radius
        L, m = mesh_operator((v - centre) / R, f, self.mass)
        what = f"the {V}-vertex mesh"
        if previous is None:
            lam, phi = eigenpairs(L, m, self.n_modes, v0=np.sqrt(m) / np.sqrt(m.sum()), what=what)
        else:  # the same connectivity, another shape: start from the eigenvectors of the last one
            lam, phi, self.update_iterations = update_eigenpairs(L, m, self.n_modes, previous, what=what)
        self._mesh = (v, f, _fingerprint(v, f))
        self._R = R
        self._centre = centre
        self._mass = m
        self._eigenvalues = lam
        self._phi = np.ascontiguousarray(phi)
        self.n_components = report.components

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
