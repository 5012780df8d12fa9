"""The update of the operator: warm-started eigenpairs of a deformed shape against a full solve."""

from __future__ import annotations

import numpy as np
import pytest

from stochshape.mesh import Mesh
from stochshape.shapes import blob
from stochshape_plugins.manifold import ManifoldHarmonics, eigenpairs, mesh_operator, update_eigenpairs

K = 24


def _operator(v, f):
    mesh = Mesh(v, f)
    return mesh_operator((v - mesh.centroid) / mesh.rms_radius, f)


def _deformed(v, amplitude):
    """A smooth non-rigid deformation: every eigenvector moves, clusters split."""
    return v * (1.0 + amplitude * np.sin(3.0 * v[:, [0]]) * np.cos(2.0 * v[:, [1]]))


@pytest.fixture(scope="module")
def start():
    v, f = blob(3)
    L, m = _operator(v, f)
    return v, f, eigenpairs(L, m, K)[1]


@pytest.mark.parametrize("amplitude", [1e-6, 2e-2])
def test_warm_started_eigenpairs_agree_with_a_full_solve(start, amplitude):
    """Run to convergence (many iterations allowed), the update meets the full solve's bounds.

    Eigenvalues to 1e-10 relative to lambda_K (measured 2e-15), the projector onto the first
    K eigenvectors to 1e-9 in the largest entry and the largest principal angle to 1e-8
    (measured 3e-12), and each eigenvector, with the sign the basis fixes, to 1e-8 in the
    largest entry (measured 2e-10): the eigenvalues of this shape are simple (the smallest
    gap is asserted), so the vectors themselves are determined.
    """
    v, f, previous = start
    L, m = _operator(_deformed(v, amplitude), f)
    lam_full, phi_full = eigenpairs(L, m, K)
    lam, phi, iterations = update_eigenpairs(L, m, K, previous, max_iterations=500)
    assert iterations > 0, "the subspace iterations did not converge"
    assert np.min(np.diff(lam_full)) > 5e-4 * lam_full[-1]
    assert np.abs(lam - lam_full).max() <= 1e-10 * lam_full[-1]
    projector = phi @ (phi.T * m) - phi_full @ (phi_full.T * m)
    assert np.abs(projector).max() <= 1e-9
    sqrt_m = np.sqrt(m)[:, None]
    outside = sqrt_m * (phi - phi_full @ (phi_full.T @ (m[:, None] * phi)))  # the part of phi off the full span
    assert np.linalg.norm(outside, 2) <= 1e-8  # the sine of the largest principal angle
    assert np.abs(phi - phi_full).max() <= 1e-8
    assert np.abs(phi.T @ (m[:, None] * phi) - np.eye(K)).max() <= 1e-12


def test_an_update_that_would_not_converge_in_time_falls_back_to_the_full_solve(start):
    """A large deformation: the rate says the iterations would not pay, so the full solve runs."""
    v, f, previous = start
    L, m = _operator(_deformed(v, 2e-2), f)
    lam_full, phi_full = eigenpairs(L, m, K)
    lam, phi, iterations = update_eigenpairs(L, m, K, previous)
    assert iterations == -1
    assert np.array_equal(lam, lam_full) or np.abs(lam - lam_full).max() <= 1e-10 * lam_full[-1]
    assert np.abs(phi @ (phi.T * m) - phi_full @ (phi_full.T * m)).max() <= 1e-9


def test_an_update_that_is_close_is_accepted_after_few_iterations(start):
    v, f, previous = start
    L, m = _operator(_deformed(v, 1e-12), f)
    lam_full, _ = eigenpairs(L, m, K)
    lam, _, iterations = update_eigenpairs(L, m, K, previous)
    assert 1 <= iterations <= 3
    assert np.abs(lam - lam_full).max() <= 1e-10 * lam_full[-1]


def test_rebinding_a_bound_basis_starts_from_its_eigenvectors_and_is_deterministic(start):
    v, f, _ = start
    basis = ManifoldHarmonics(n_modes=K).bind(v, f)
    assert basis.update_iterations == 0
    w = _deformed(v, 1e-12)
    a, b = basis.bind(w, f), basis.bind(w, f)
    assert a.update_iterations >= 1
    assert np.array_equal(a.vectors, b.vectors) and np.array_equal(a.eigenvalues, b.eigenvalues)
    fresh = ManifoldHarmonics(n_modes=K).bind(w, f)
    assert np.abs(a.eigenvalues - fresh.eigenvalues).max() <= 1e-10 * fresh.eigenvalues[-1]
    assert np.abs(a.vectors - fresh.vectors).max() <= 1e-8
