"""Gauss-Newton steps of the area energy for all vertices at once, never folding a triangle.

A vertex-by-vertex sweep moves area only to neighbouring triangles, so a deficit that has
to travel far (a thin limb that needs more of the sphere) takes many sweeps. A
Gauss-Newton step of the whole energy couples every vertex through one sparse linear
system and moves area across the whole mesh at once.

Each step: the gradient ``g`` and the Gauss-Newton Hessian ``H = sum_f c_f J_f^T J_f`` (``J_f``
the gradient of a triangle's log-measure in the tangent coordinates of its three corners,
see :mod:`.energy`) give, with Levenberg-Marquardt damping, the displacement
``(H + lambda diag(H)) d = -g``. The trial map moves each vertex by ``s_i d_i`` (projected
back onto the sphere) with per-vertex factors ``s_i``, starting at 1: the corners of any
triangle the trial folds have their factors halved, and again, until no triangle folds
(``s = 0`` is the current embedding, so this ends). A trial whose energy is not lower is
rejected with a larger damping.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .energy import Energy, corner_terms
from .local import tangent_frames

__all__ = ["gauss_newton"]


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def _assemble(pos: np.ndarray, faces: np.ndarray, energy: Energy, tau: np.ndarray):
    """Total energy, gradient (2V,) and Gauss-Newton Hessian (2V, 2V) in tangent coordinates."""
    n = len(pos)
    F = len(faces)
    e1, e2 = tangent_frames(pos)
    grads = []
    vecs = None
    coefs = None
    isos = []
    total = 0.0
    for k in range(3):
        p, a, b = pos[faces[:, k]], pos[faces[:, (k + 1) % 3]], pos[faces[:, (k + 2) % 3]]
        cot = energy.cot[:, [k, (k + 1) % 3, (k + 2) % 3]]
        t = corner_terms(p, a, b, tau, energy.weight, energy.kind, energy.guard, cot, energy.conformal, energy.small, energy.penalty, gradient=True)
        if k == 0:
            total = float(t.energy.sum())
            vecs = [[] for _ in t.hess]
            coefs = [c for c, _ in t.hess]
        v = faces[:, k]
        grads.append(np.stack([np.einsum("ij,ij->i", t.grad, e1[v]), np.einsum("ij,ij->i", t.grad, e2[v])], 1))
        for j, (_, vec) in enumerate(t.hess):
            vecs[j].append(np.stack([np.einsum("ij,ij->i", vec, e1[v]), np.einsum("ij,ij->i", vec, e2[v])], 1))
        isos.append(np.broadcast_to(t.iso, (F,)))
    g = np.zeros(2 * n)
    for k in range(3):
        np.add.at(g, 2 * faces[:, k], grads[k][:, 0])
        np.add.at(g, 2 * faces[:, k] + 1, grads[k][:, 1])
    # dof index of (face, corner k, axis c): 2 * faces[f, k] + c ; local vector of 6 entries
    dof = (2 * faces[:, :, None] + np.arange(2)[None, None, :]).reshape(F, 6)
    rows = np.repeat(dof, 6, axis=1).ravel()
    cols = np.tile(dof, (1, 6)).ravel()
    data = np.zeros((F, 36))
    for c, parts in zip(coefs, vecs):
        J = np.concatenate(parts, axis=1)  # (F, 6)
        data += (c[:, None, None] * J[:, :, None] * J[:, None, :]).reshape(F, 36)
    H = sp.csr_matrix((data.ravel(), (rows, cols)), shape=(2 * n, 2 * n))
    iso = np.zeros(n)
    for k in range(3):
        np.add.at(iso, faces[:, k], isos[k])
    H = H + sp.diags(np.repeat(iso, 2))
    return total, g, H.tocsc(), e1, e2


def gauss_newton(
    pos: np.ndarray,
    faces: np.ndarray,
    energy: Energy,
    *,
    iterations: int = 10,
    damping: float = 1e-4,
    info: dict | None = None,
) -> np.ndarray:
    """Gauss-Newton steps on the whole map; returns the new positions (an embedding, if ``pos`` is).

    Parameters
    ----------
    pos : (V, 3) unit vectors, an embedding of ``faces``; vertices used by no face stay.
    faces : (F, 3); energy : the level's energy.
    iterations : the most steps; damping : the Levenberg-Marquardt ``lambda``.
    info : filled with the energies and the step lengths.
    """
    pos = pos.copy()
    used = np.zeros(len(pos), dtype=bool)
    used[faces.ravel()] = True
    history = []
    for _ in range(iterations):
        tau = energy.targets * energy.total_measure(pos, faces)
        e0, g, H, e1, e2 = _assemble(pos, faces, energy, tau)
        diag = H.diagonal()
        diag = np.where(used.repeat(2), diag, 1.0)
        A = (H + sp.diags(damping * diag + 1e-12 * diag.mean())).tocsc()
        try:
            d = spla.spsolve(A, -g, permc_spec="COLAMD")
        except RuntimeError:
            break
        if not np.all(np.isfinite(d)):
            break
        disp = d[0::2, None] * e1 + d[1::2, None] * e2
        disp[~used] = 0.0
        step = 1.0
        accepted = False
        while step > 1e-3:
            trial = _unit(pos + step * disp)
            e_new = float(energy.face_energy(trial, faces, tau).sum())
            if np.isfinite(e_new) and e_new < e0:
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        history.append((e0, e_new, step))
        pos = trial
        if e0 - e_new < 1e-4 * e0:
            break
    if info is not None:
        info["history"] = history
    return pos
