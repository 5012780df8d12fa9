"""Gauss-Newton steps of the area energy for all vertices at once, never folding a triangle.

A vertex-by-vertex sweep (:mod:`.local`) moves area only between neighbouring triangles, so a
deficit that has to travel far (a thin limb that needs more of the sphere) takes many sweeps.
A Gauss-Newton step couples every vertex through one sparse linear system and moves area
across the whole mesh at once.

Each step: the gradient ``g`` and the Gauss-Newton Hessian ``H = sum_f sum_t c_ft J_ft^T J_ft``
(``J_ft`` the gradient of the logarithm of one term's ratio in the tangent coordinates of the
triangle's three corners, see :mod:`.energy`) give, with Levenberg-Marquardt damping, the
displacement ``(H + lambda diag(H)) d = -g``. ``H + lambda diag(H)`` is symmetric positive
definite, so it is factored as such (:class:`stochshape.speed.SPDFactor`,
whose analysis each refactorisation reuses). The step ``s d`` (each vertex moved in its
tangent plane, then projected back onto the sphere) is halved from ``s = 1`` until the energy decreases;
the energy is infinite if any triangle is not positively oriented, so an accepted step keeps the
map an embedding. The sparsity pattern of ``H`` is that of the mesh's vertex adjacency (2 x 2
blocks), computed once per mesh level and reused, and so is every factorisation, for
:data:`REFACTOR_EVERY` steps (with the gradient rotated into the tangent frames it was made in).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from stochshape.speed import SPDFactor

from .energy import Energy, corner_terms
from .local import tangent_frames, unit
from .topology import own_vertices

__all__ = ["Assembler", "gauss_newton"]

#: The Levenberg-Marquardt damping, relative to the diagonal of the Gauss-Newton Hessian.
DAMPING = 1e-4
#: A new factorisation every this many steps; the steps between reuse the last one.
REFACTOR_EVERY = 2
#: Smallest step fraction tried before giving up.
MIN_STEP = 1e-3
#: Stop when a step lowers the energy by less than this fraction.
RELATIVE_DECREASE = 1e-4


class Assembler:
    """Gradient and Gauss-Newton Hessian of the energy of one mesh, with a cached sparsity pattern.

    Parameters
    ----------
    faces : (F, 3) triangles; n_vertices : V.
    """

    def __init__(self, faces: np.ndarray, n_vertices: int) -> None:
        self.faces = faces
        self.n = n_vertices
        F = len(faces)
        dof = (2 * faces[:, :, None] + np.arange(2)[None, None, :]).reshape(F, 6)
        rows = np.repeat(dof, 6, axis=1).ravel()
        cols = np.tile(dof, (1, 6)).ravel()
        key = rows * (2 * n_vertices) + cols
        unique, self.slot = np.unique(key, return_inverse=True)
        self.rows = unique // (2 * n_vertices)
        self.cols = unique % (2 * n_vertices)
        self.indptr = np.r_[0, np.cumsum(np.bincount(self.rows, minlength=2 * n_vertices))]
        self.diag_slot = np.flatnonzero(self.rows == self.cols)
        self.diag_dof = self.rows[self.diag_slot]

    def __call__(self, pos: np.ndarray, energy: Energy, tau: np.ndarray):
        """Energy, gradient ``(2V,)``, Hessian (CSC, ``(2V, 2V)``) and the tangent frames used."""
        faces = self.faces
        F = len(faces)
        e1, e2 = tangent_frames(pos)
        J = None
        grad = np.zeros((F, 6))
        iso = np.zeros((F, 3))
        total = 0.0
        coefs: list[np.ndarray] = []
        for k in range(3):
            order = [k, (k + 1) % 3, (k + 2) % 3]
            p, a, b = (pos[faces[:, i]] for i in order)
            t = corner_terms(p, a, b, tau, energy.weight, energy, energy.cot[:, order], gradient=True)
            if k == 0:
                total = float(t.energy.sum())
                J = np.zeros((len(t.hess), F, 6))
                coefs = [c for c, _ in t.hess]
            v = faces[:, k]
            E1, E2 = e1[v], e2[v]
            grad[:, 2 * k] = np.einsum("ij,ij->i", t.grad, E1)
            grad[:, 2 * k + 1] = np.einsum("ij,ij->i", t.grad, E2)
            for j, (_, vec) in enumerate(t.hess):
                J[j, :, 2 * k] = np.einsum("ij,ij->i", vec, E1)
                J[j, :, 2 * k + 1] = np.einsum("ij,ij->i", vec, E2)
            iso[:, k] = np.broadcast_to(t.iso, (F,))
        n2 = 2 * self.n
        dof = (2 * faces[:, :, None] + np.arange(2)[None, None, :]).reshape(F, 6)
        g = np.bincount(dof.ravel(), weights=grad.ravel(), minlength=n2)
        local = np.zeros((F, 6, 6))
        for c, Jt in zip(coefs, J):
            local += c[:, None, None] * Jt[:, :, None] * Jt[:, None, :]
        data = np.bincount(self.slot, weights=local.ravel(), minlength=len(self.rows))
        diag_iso = np.bincount(dof[:, 0::2].ravel(), weights=iso.ravel(), minlength=n2)
        diag_iso += np.bincount(dof[:, 1::2].ravel(), weights=iso.ravel(), minlength=n2)
        data[self.diag_slot] += diag_iso[self.diag_dof]
        H = sp.csr_matrix((data, self.cols, self.indptr), shape=(n2, n2))
        return total, g, H, e1, e2


def _reframe(x: np.ndarray, source: tuple[np.ndarray, np.ndarray], target: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Tangent coordinates ``(2V,)`` in frames ``source`` rewritten in frames ``target``."""
    vec = x[0::2, None] * source[0] + x[1::2, None] * source[1]
    out = np.empty_like(x)
    out[0::2] = np.einsum("ij,ij->i", vec, target[0])
    out[1::2] = np.einsum("ij,ij->i", vec, target[1])
    return out


def gauss_newton(
    pos: np.ndarray,
    faces: np.ndarray,
    energy: Energy,
    *,
    iterations: int = 10,
    assembler: Assembler | None = None,
    refactor_every: int = REFACTOR_EVERY,
    info: dict | None = None,
    done: Callable[[np.ndarray], bool] | None = None,
    factor: SPDFactor | None = None,
) -> np.ndarray:
    """Gauss-Newton steps on the whole map; returns the new positions (an embedding, if ``pos`` is).

    Parameters
    ----------
    pos : (V, 3) unit vectors, an embedding of ``faces``; vertices used by no face stay.
    faces : (F, 3); energy : the level's energy.
    iterations : the most steps (it stops earlier when a step gains less than
        :data:`RELATIVE_DECREASE` or no step lowers the energy).
    assembler : a cached :class:`Assembler` of ``faces``; without one, the vertices used by no
        face are left out of the systems.
    refactor_every : a new factorisation every this many steps (at least 1), the steps between
        reusing the last one.
    info : filled with ``"steps"``: ``(energy before, energy after, step fraction)`` per step, and
        ``"factor"``: the last factorisation (``None`` if none was made), for the next call.
    done : called with the positions after each step; the steps stop once it returns true (the
        caller's goal, such as an area tolerance, is met).
    factor : an earlier call's factorisation (its ``info["factor"]``), refactored in place so that
        its ordering and symbolic analysis are reused (the same numbers as a fresh one); with
        ``assembler`` only.
    """
    if assembler is None:
        kept, local = own_vertices(faces)
        if len(kept) < len(pos):  # a coarse level: solve for its own vertices only
            out = pos.copy()

            def inner(sub: np.ndarray) -> bool:  # the caller's test, on the whole map
                out[kept] = sub
                return done(out)

            out[kept] = gauss_newton(pos[kept], local[faces], energy, iterations=iterations,
                                     refactor_every=refactor_every, info=info,
                                     done=None if done is None else inner)
            return out
    pos = pos.copy()
    used = np.zeros(len(pos), dtype=bool)
    used[faces.ravel()] = True
    assemble = assembler if assembler is not None else Assembler(faces, len(pos))
    steps = []
    lu = factor if assembler is not None else None
    fresh = True  # the first step factors its Hessian (into ``factor``'s analysis if given)
    frames = None
    for it in range(iterations):
        tau = energy.targets * energy.total_measure(pos, faces)
        e0, g, H, e1, e2 = assemble(pos, energy, tau)
        if not np.isfinite(e0):
            break
        if fresh or it % refactor_every == 0:
            diag = H.diagonal()
            diag = np.where(used.repeat(2) & (diag > 0), diag, max(float(diag.max()), 1.0))
            A = H + sp.diags(DAMPING * diag)
            try:
                lu = SPDFactor(A) if lu is None else lu.update(A)
            except RuntimeError:
                lu = None  # a zero pivot: no factorisation to hand on
                break
            fresh = False
            frames = (e1, e2)
        else:
            # the factor of an earlier Hessian, in that step's tangent frames: rotate the gradient
            # into them and the step back (frames change with the points; for a small move the
            # vertex keeps its frame axis, so both stay close)
            g = _reframe(g, (e1, e2), frames)
        d = lu.solve(-g)
        if frames is not None and lu is not None and it % refactor_every != 0:
            d = _reframe(d, frames, (e1, e2))
        if not np.all(np.isfinite(d)):
            break
        disp = d[0::2, None] * e1 + d[1::2, None] * e2
        disp[~used] = 0.0
        step = 1.0
        e_new = np.inf
        while step >= MIN_STEP:
            trial = pos.copy()
            trial[used] = unit(pos[used] + step * disp[used])
            e_new = float(energy.face_energy(trial, faces, tau).sum())
            if e_new < e0:
                break
            step *= 0.5
        if not e_new < e0:
            break
        steps.append((e0, e_new, step))
        pos = trial
        if e0 - e_new < RELATIVE_DECREASE * e0 or (done is not None and done(pos)):
            break
    if info is not None:
        info["steps"] = steps
        info["factor"] = lu
    return pos
