"""The update of the operator: warm-started eigenpairs of a deformed shape against a full solve."""

from __future__ import annotations

import numpy as np
import pytest

from stochshape.mesh import Mesh
from stochshape.shapes import blob
from stochshape_plugins.manifold import (
    UPDATE_TOLERANCE,
    ManifoldHarmonics,
    eigenpairs,
    mesh_operator,
    update_eigenpairs,
)

K = 24


def _operator(v, f):
    mesh = Mesh(v, f)
    return mesh_operator((v - mesh.centroid) / mesh.rms_radius, f)


def _deformed(v, amplitude):
    """A smooth non-rigid deformation: every eigenvector moves, clusters split."""
    return v * (1.0 + amplitude * np.sin(3.0 * v[:, [0]]) * np.cos(2.0 * v[:, [1]]))


def _bessel(lam):
    """The variances of the Bessel covariance with ``s = 2`` (its ``scale`` cancels in relative errors)."""
    return (1.0 + np.asarray(lam)) ** -2.0


def _covariance_error(phi, lam, phi_full, lam_full, m, variances):
    """``||C' - C||_F / ||C||_F`` of the step covariances ``Phi w(Lambda) Phi^T`` in ``L^2(M)``."""
    a = np.sqrt(m)[:, None] * phi * np.sqrt(variances(lam))
    b = np.sqrt(m)[:, None] * phi_full * np.sqrt(variances(lam_full))
    aa, bb, ab = a.T @ a, b.T @ b, a.T @ b
    return np.sqrt(max((aa**2).sum() + (bb**2).sum() - 2.0 * (ab**2).sum(), 0.0) / (bb**2).sum())


@pytest.fixture(scope="module")
def start():
    v, f = blob(3)
    L, m = _operator(v, f)
    return v, f, eigenpairs(L, m, K)[1]


@pytest.fixture(scope="module")
def start_with_guards():
    """The start's first ``K + 16`` eigenvectors: the last 16 are guard vectors, as an update carries them on."""
    v, f = blob(3)
    L, m = _operator(v, f)
    return v, f, eigenpairs(L, m, K + 16)[1]


@pytest.mark.parametrize("amplitude", [1e-3, 1e-2, 2e-2])
def test_an_accepted_update_is_within_its_stated_bound_of_a_full_solve(start_with_guards, amplitude):
    """The update's step covariance against a full solve's on the same shape: within the bound it reports.

    Bessel-weighted (``s = 2``), the update is accepted, its bound meets the tolerance and
    the true error is below the bound (measured 20 to 40 times below on this mesh).
    """
    v, f, previous = start_with_guards
    L, m = _operator(_deformed(v, amplitude), f)
    lam_full, phi_full = eigenpairs(L, m, K)
    update = update_eigenpairs(L, m, K, previous, variances=_bessel, guard=16)
    assert update.iterations > 0, "the update was not accepted"
    assert update.bound <= UPDATE_TOLERANCE
    err = _covariance_error(update.vectors, update.eigenvalues, phi_full, lam_full, m, _bessel)
    assert err <= update.bound, f"covariance error {err:.3g} above the bound {update.bound:.3g}"
    assert np.all(update.eigenvalues >= lam_full - 1e-9 * lam_full[-1])  # Ritz values are upper bounds
    assert np.abs(update.vectors.T @ (m[:, None] * update.vectors) - np.eye(K)).max() <= 1e-10


def test_without_a_covariance_every_mode_weighs_the_same_and_the_update_makes_the_full_solve(start_with_guards):
    """Uniform weights: the cutoff modes, which converge slowest, weigh as much as any, so the bound is not met."""
    v, f, previous = start_with_guards
    L, m = _operator(_deformed(v, 1e-2), f)
    lam_full, phi_full = eigenpairs(L, m, K)
    update = update_eigenpairs(L, m, K, previous, guard=16)
    assert update.iterations == -1
    assert _covariance_error(update.vectors, update.eigenvalues, phi_full, lam_full, m, np.ones_like) <= 1e-6


def test_the_bound_holds_at_every_iteration_and_the_sines_bound_the_angles(start):
    """Each Ritz block's bound against the truth, and each sine against the true part outside the span."""
    from stochshape_plugins.manifold import ShiftedFactor, _rayleigh_ritz, law_error_bound

    v, f, previous = start
    L, m = _operator(_deformed(v, 2e-2), f)
    lam_full, phi_full = eigenpairs(L, m, K + 1)
    factor = ShiftedFactor(L, m)
    X = np.hstack([previous, np.random.default_rng(3).standard_normal((len(m), 8))])
    theta, X = _rayleigh_ritz(L, m, X)
    for _ in range(4):
        Y = factor.solve(m[:, None] * X)
        bound = law_error_bound(X, theta, Y, m, K, _bessel)
        err = _covariance_error(X[:, :K], theta[:K], phi_full[:, :K], lam_full[:K], m, _bessel)
        assert err <= bound.law
        outside = X[:, :K] - phi_full[:, :K] @ (phi_full[:, :K].T @ (m[:, None] * X[:, :K]))
        true_sines = np.sqrt(np.einsum("vk,v,vk->k", outside, m, outside))
        assert np.all(true_sines <= bound.sines + 1e-12)
        assert np.all(lam_full[:K] <= theta[:K] + 1e-9)  # Ritz values are upper bounds
        # The brackets hold below the cutoff; the last one pairs with a guard vector (its weight is w(lambda_K)).
        assert np.all(bound.lower[:-1] <= lam_full[: K - 1] + 1e-9)
        theta, X = _rayleigh_ritz(L, m, Y)


def test_a_bound_that_is_not_met_falls_back_to_the_full_solve(start):
    """A tolerance the iterations cannot meet: the full solve runs and gives its pairs."""
    v, f, previous = start
    L, m = _operator(_deformed(v, 2e-2), f)
    lam_full, phi_full = eigenpairs(L, m, K)
    update = update_eigenpairs(L, m, K, previous, tolerance=1e-12)
    assert update.iterations == -1 and update.bound == 0.0
    assert np.abs(update.eigenvalues - lam_full).max() <= 1e-10 * lam_full[-1]
    assert np.abs(update.vectors @ (update.vectors.T * m) - phi_full @ (phi_full.T * m)).max() <= 1e-9


def test_an_update_that_is_close_is_accepted_at_its_first_check(start):
    """From converged guard vectors (as an update carries them to the next), a tiny deformation: accepted at the
    first check, after the unchecked block solve of the start vectors and one of their Ritz vectors."""
    v, f, _ = start
    L0, m0 = _operator(v, f)
    previous = eigenpairs(L0, m0, K + 8)[1]
    L, m = _operator(_deformed(v, 1e-12), f)
    lam_full, phi_full = eigenpairs(L, m, K)
    update = update_eigenpairs(L, m, K, previous, variances=_bessel)
    assert update.iterations == 2
    assert np.abs(update.eigenvalues - lam_full).max() <= 1e-8 * lam_full[-1]
    err = _covariance_error(update.vectors, update.eigenvalues, phi_full, lam_full, m, np.ones_like)
    assert err <= 1e-6  # as between two full solves (measured 2e-8)


def test_rebinding_a_bound_basis_starts_from_its_eigenvectors_and_is_deterministic(start):
    """Updates of a bound basis: deterministic, within their bound, and carrying guard vectors on."""
    v, f, _ = start
    basis = ManifoldHarmonics(n_modes=K).bind(v, f)
    assert basis.update_iterations == 0
    variances = lambda b: 0.1 * _bessel(b.eigenvalues)  # noqa: E731  (a covariance's eigenvalues(basis))
    shape = v
    for amplitude in (1e-2, 1.5e-2, 2e-2):
        w = _deformed(v, amplitude)
        a, b = basis.bind(w, f, variances=variances), basis.bind(w, f, variances=variances)
        assert a.update_iterations != 0 and a._guards.shape[1] > 0
        assert np.array_equal(a.vectors, b.vectors) and np.array_equal(a.eigenvalues, b.eigenvalues)
        fresh = ManifoldHarmonics(n_modes=K).bind(w, f)
        err = _covariance_error(a.vectors, a.eigenvalues, fresh.vectors, fresh.eigenvalues, a.masses, _bessel)
        assert err <= (a.update_bound if a.update_iterations > 0 else 1e-6)
        basis, shape = a, w
    assert shape is not v


@pytest.mark.parametrize("compiled", [True, False])
def test_a_block_solve_gives_the_numbers_of_column_by_column_solves(monkeypatch, compiled):
    """SPDFactor's block solve (compiled where numba is) equals qdldl's own solves bit for bit, also refactored."""
    import scipy.sparse as sp

    from stochshape import speed

    if compiled:
        pytest.importorskip("numba")
    else:
        monkeypatch.setattr(speed, "_block_solve_kernel", lambda: None)
    v, f = blob(3)
    L, m = _operator(v, f)
    factor = speed.SPDFactor(sp.csc_matrix(L + 0.01 * sp.diags(m)))
    b = np.random.default_rng(5).standard_normal((len(m), 20))  # enough columns to split between two threads
    for A in (None, sp.csc_matrix(1.5 * L + 0.02 * sp.diags(m))):
        if A is not None:
            factor.update(A)  # the same pattern: analysis reused, the factor read afresh
        block = factor.solve(b)
        columns = np.column_stack([factor.solve(b[:, j].copy()) for j in range(b.shape[1])])
        np.testing.assert_array_equal(block, columns)
        # rows scaled inside the pass (a mass matrix): the numbers of scaling first; one thread or two
        scaled = np.column_stack([factor.solve(m * b[:, j]) for j in range(b.shape[1])])
        for threads in (1, 2):
            monkeypatch.setattr(speed, "default_threads", lambda threads=threads: threads)
            np.testing.assert_array_equal(factor.solve(b, m), scaled)
        M = sp.csc_matrix(L + 0.01 * sp.diags(m)) if A is None else A
        assert np.abs(M @ block - b).max() <= 1e-10 * np.abs(b).max()


def test_factorisations_side_by_side_are_those_made_one_after_the_other():
    """speed.factor_side_by_side (pool threads) gives the factors of SPDFactor and update, bit for bit."""
    import scipy.sparse as sp

    from stochshape import speed

    v, f = blob(3)
    L, m = _operator(v, f)
    A, B = (sp.csc_matrix(L + c * sp.diags(m)) for c in (0.01, 1.0))
    b = np.random.default_rng(6).standard_normal(len(m))
    made = speed.factor_side_by_side([A, B])
    assert [np.array_equal(F.solve(b), speed.SPDFactor(M).solve(b)) for F, M in zip(made, (A, B))] == [True, True]
    again = speed.factor_side_by_side([B, A], made)  # refactored in place, on the same analyses
    assert again[0] is made[0] and again[1] is made[1]
    assert [np.array_equal(F.solve(b), speed.SPDFactor(M).solve(b)) for F, M in zip(again, (B, A))] == [True, True]
