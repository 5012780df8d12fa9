"""Vertex-by-vertex minimisation of the area energy, many independent vertices at a time.

Moving one vertex changes only the triangles around it. Vertices that share no triangle (an
independent set: one colour class of a proper colouring of the edge graph) can therefore move
simultaneously, each solving its own small problem, as one set of array operations; a sweep of
nonlinear Gauss-Seidel visits the colour classes in turn.

Each visit is a damped Newton step on the sphere: the gradient and the Gauss-Newton Hessian of
the vertex's energy (:mod:`.energy`) in an orthonormal frame of its tangent plane give a step,
capped at half the distance to the farthest neighbour, that is halved until the vertex's
energy decreases (Armijo's condition); an accepted full step that gained nearly as much as its
slope predicts is doubled while the energy keeps falling (far from its minimum, Newton's step
on a barrier only doubles the smallest area). The
energy is infinite unless every triangle around the vertex is positively oriented, so every
accepted move keeps the map an embedding; a vertex that finds no such step stays where it is.
The moves are compiled where numba is installed (:mod:`.compiled`), with the same numbers.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from stochshape.speed import side_by_side

from .energy import EdgeTerms, Energy, corner_terms, cross
from .topology import adjacency, greedy_colouring, scrambled_order

__all__ = ["Stars", "Rings", "tangent_frames", "unit", "newton_moves", "relax"]

#: Largest step, as a fraction of the distance from the vertex to its farthest neighbour.
STEP_CAP = 0.5
#: Halvings tried before a vertex gives up for this visit.
MAX_HALVINGS = 30
#: Doublings of an accepted full step tried while the energy keeps falling.
MAX_EXTENSIONS = 6
#: An accepted full step is doubled only when it gained at least this fraction of ``-slope``.
GROW_RATIO = 0.6
#: Armijo's sufficient-decrease constant.
ARMIJO = 1e-4
#: Independent vertices, at least, that the compiled moves share between two threads.
THREADED_MOVES = 2000


def unit(x: np.ndarray) -> np.ndarray:
    """Rows of ``x`` scaled to unit length."""
    return x / np.sqrt(np.einsum("ij,ij->i", x, x))[:, None]


def tangent_frames(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangent vectors ``(e1, e2)``, each ``(n, 3)``, with ``e1 x e2 = p`` for unit ``p``."""
    rows = np.arange(len(p))
    k = np.argmin(np.abs(p), axis=1)  # the axis least aligned with p, made orthogonal to it
    e1 = -p[rows, k][:, None] * p
    e1[rows, k] += 1.0
    e1 = unit(e1)
    return e1, cross(p, e1)


@dataclass
class Stars:
    """The triangles around each vertex, as corner arrays grouped by vertex.

    Attributes
    ----------
    faces : (F, 3) triangles (counter-clockwise seen from outside).
    indptr : (V + 1,) the corners of vertex ``i`` are ``order[indptr[i]:indptr[i + 1]]``.
    order : (3F,) corner ids ``3 f + k`` sorted by vertex.
    classes : independent sets of vertices covering every vertex used by a face (empty unless
        built with ``colour=True``).
    """

    faces: np.ndarray
    indptr: np.ndarray
    order: np.ndarray
    classes: list[np.ndarray]

    @classmethod
    def of(cls, faces: np.ndarray, n_vertices: int, *, colour: bool = True, ids: np.ndarray | None = None) -> Stars:
        """Corner arrays and, with ``colour``, a colouring (:func:`.topology.greedy_colouring`) of a mesh.

        ``ids`` (V,) numbers the vertices in a larger mesh of which this is a part (by default
        ``0, ..., V - 1``): a vertex's priority in the colouring follows it, so a part is coloured
        as it would be within the whole.
        """
        cv = faces.ravel()
        order = np.argsort(cv, kind="stable")
        counts = np.bincount(cv, minlength=n_vertices)
        indptr = np.r_[0, np.cumsum(counts)]
        classes: list[np.ndarray] = []
        if colour:
            used = counts > 0
            priority = scrambled_order(np.arange(n_vertices) if ids is None else ids)
            col = greedy_colouring(adjacency(faces, n_vertices), priority)
            classes = [np.flatnonzero(used & (col == c)) for c in range(int(col[used].max()) + 1)]
        return cls(faces=faces, indptr=indptr, order=order, classes=[c for c in classes if len(c)])

    def corners(self, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Corner ids around ``verts`` and the position in ``verts`` each belongs to."""
        start = self.indptr[verts]
        count = self.indptr[verts + 1] - start
        owner = np.repeat(np.arange(len(verts)), count)
        offset = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count)
        return self.order[np.repeat(start, count) + offset], owner


@dataclass(frozen=True)
class Rings:
    """The triangles around independent vertices, as :func:`newton_moves` reads them (all but positions).

    Attributes
    ----------
    f : (m,) the triangles, grouped by vertex; owner : (m,) the position in ``verts`` of each.
    ia, ib : (m,) the triangle's other two corners, counter-clockwise after the vertex.
    starts : where each vertex's triangles start.
    weight : (m,) the energy's triangle weights; cot : (m, 3) its reference cotangents at the
        vertex and at ``ia``, ``ib``.
    """

    f: np.ndarray
    owner: np.ndarray
    ia: np.ndarray
    ib: np.ndarray
    starts: np.ndarray
    weight: np.ndarray
    cot: np.ndarray

    @classmethod
    def of(cls, stars: Stars, verts: np.ndarray, energy: Energy) -> Rings:
        """The rings of ``verts`` (non-empty, independent) in ``stars``, with ``energy``'s per-triangle data."""
        corner, owner = stars.corners(verts)
        f = corner // 3
        k = corner % 3
        faces = stars.faces
        cot = np.stack([energy.cot[f, k], energy.cot[f, (k + 1) % 3], energy.cot[f, (k + 2) % 3]], axis=1)
        return cls(f=f, owner=owner, ia=faces[f, (k + 1) % 3], ib=faces[f, (k + 2) % 3],
                   starts=np.r_[0, np.flatnonzero(np.diff(owner)) + 1], weight=energy.weight[f], cot=cot)


def newton_moves(
    pos: np.ndarray,
    stars: Stars,
    verts: np.ndarray,
    energy: Energy,
    tau: np.ndarray,
    *,
    iterations: int = 1,
    rings: Rings | None = None,
) -> int:
    """Move the independent vertices ``verts`` by damped Newton steps on their energies, in place.

    Below is the numpy path, which states the steps. Where numba is installed (the ``fast``
    extra) the same steps run in one compiled loop (:mod:`.compiled`), the halves of a set of
    at least :data:`THREADED_MOVES` vertices on two threads, with the same numbers.

    Parameters
    ----------
    pos : (V, 3) unit vectors, updated in place; the map must be an embedding around ``verts``.
    stars : the mesh's corner arrays.
    verts : (n,) vertices no two of which share a triangle.
    energy : the level's energy (:class:`.energy.Energy`); tau : (F,) target measures.
    iterations : Newton steps per vertex.
    rings : ``Rings.of(stars, verts, energy)``, if the caller keeps it for repeated calls.

    Returns
    -------
    The number of vertex moves accepted.
    """
    if len(verts) == 0:
        return 0
    ring = rings if rings is not None else Rings.of(stars, verts, energy)
    from .compiled import newton_kernel  # here: it reads this module's constants

    kernel = newton_kernel()
    if kernel is not None:  # the same moves, bit for bit, vertex by vertex in one compiled loop
        bounds = np.r_[ring.starts, len(ring.f)]
        args = (ring.ia, ring.ib, tau[ring.f], ring.weight, ring.cot, energy.kind == "solid",
                float(energy.guard), float(energy.conformal), iterations)
        # the vertices are independent: halves of a large set move on two threads (one after the
        # other on one CPU), with the same numbers
        cuts = [0, len(verts) // 2, len(verts)] if len(verts) >= THREADED_MOVES else [0, len(verts)]
        return sum(side_by_side(*(functools.partial(kernel, pos, verts[i:j], bounds[i:j + 1], *args)
                                  for i, j in zip(cuts[:-1], cuts[1:]))))
    f, owner, starts, w, cot = ring.f, ring.owner, ring.starts, ring.weight, ring.cot
    a = pos[ring.ia]
    b = pos[ring.ib]
    t = tau[f]
    n = len(verts)
    edges = EdgeTerms.of(a, b, cot)  # the neighbours stay while these vertices move

    def trial_energy(p0: np.ndarray, d: np.ndarray, step: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """Energies at ``p0 + step d`` (projected onto the sphere) of the vertices ``sel``."""
        if sel.all():
            trial = unit(p0 + step[:, None] * d)
            e = corner_terms(trial[owner], a, b, t, w, energy, cot, edges=edges).energy
            return np.bincount(owner, weights=e, minlength=n)
        out = np.full(n, np.inf)
        rows = sel[owner]
        trial = unit(p0[sel] + step[sel, None] * d[sel])
        where = np.full(n, -1)
        where[np.flatnonzero(sel)] = np.arange(int(sel.sum()))
        e = corner_terms(trial[where[owner[rows]]], a[rows], b[rows], t[rows], w[rows], energy, cot[rows],
                         edges=edges.take(rows)).energy
        out[sel] = np.bincount(where[owner[rows]], weights=e, minlength=int(sel.sum()))
        return out

    accepted = 0
    for _ in range(iterations):
        p0 = pos[verts]
        P = p0[owner]
        ring = np.sqrt(np.maximum(np.einsum("ij,ij->i", a - P, a - P), np.einsum("ij,ij->i", b - P, b - P)))
        terms = corner_terms(P, a, b, t, w, energy, cot, gradient=True, edges=edges)
        e0 = np.bincount(owner, weights=terms.energy, minlength=n)
        e1, e2 = tangent_frames(p0)
        E1, E2 = e1[owner], e2[owner]
        Gx = np.bincount(owner, weights=np.einsum("ij,ij->i", terms.grad, E1), minlength=n)
        Gy = np.bincount(owner, weights=np.einsum("ij,ij->i", terms.grad, E2), minlength=n)
        iso = np.bincount(owner, weights=np.broadcast_to(terms.iso, owner.shape), minlength=n)
        Hxx = iso.copy()
        Hxy = np.zeros(n)
        Hyy = iso
        for c, v in terms.hess:
            vx = np.einsum("ij,ij->i", v, E1)
            vy = np.einsum("ij,ij->i", v, E2)
            Hxx += np.bincount(owner, weights=c * vx * vx, minlength=n)
            Hxy += np.bincount(owner, weights=c * vx * vy, minlength=n)
            Hyy += np.bincount(owner, weights=c * vy * vy, minlength=n)
        damp = 1e-9 * (Hxx + Hyy) + 1e-300
        Hxx += damp
        Hyy += damp
        dethess = Hxx * Hyy - Hxy * Hxy
        dx = -(Hyy * Gx - Hxy * Gy) / dethess
        dy = -(Hxx * Gy - Hxy * Gx) / dethess
        slope = Gx * dx + Gy * dy  # negative for a descent step
        d = dx[:, None] * e1 + dy[:, None] * e2
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        cap = STEP_CAP * np.maximum.reduceat(ring, starts)
        scale = np.minimum(1.0, cap / np.maximum(length, 1e-300))
        d *= scale[:, None]
        slope *= scale
        dlen = length * scale
        step = np.ones(n)
        # a vertex whose energy is already infinite may take any step to a valid point
        active = (np.isfinite(slope) & (slope < 0)) | ~np.isfinite(e0)
        done = np.zeros(n, dtype=bool)
        best = e0.copy()
        for _h in range(MAX_HALVINGS):
            if not active.any():
                break
            e_new = trial_energy(p0, d, step, active)
            good = active & np.isfinite(e_new) & ((e_new <= e0 + ARMIJO * step * slope) | ~np.isfinite(e0))
            best[good] = e_new[good]
            done |= good
            active &= ~good
            step[active] *= 0.5
        # along a quadratic, doubling the step lowers the energy only when the full step gained
        # more than 2/3 of the linear prediction; below GROW_RATIO of it, it is not tried
        with np.errstate(invalid="ignore"):  # inf - inf for a folded vertex that found no step: not grown
            grow = done & (step >= 1.0) & (e0 - best > -GROW_RATIO * slope)
        for _g in range(MAX_EXTENSIONS):
            grow &= 2.0 * step * dlen <= cap
            if not grow.any():
                break
            step2 = np.where(grow, 2.0 * step, step)
            e_new = trial_energy(p0, d, step2, grow)
            better = grow & np.isfinite(e_new) & (e_new < best)
            step[better] = step2[better]
            best[better] = e_new[better]
            grow = better
        if done.any():
            pos[verts[done]] = unit(p0[done] + step[done, None] * d[done])
        accepted += int(done.sum())
    return accepted


def relax(pos: np.ndarray, stars: Stars, energy: Energy, sweeps: int) -> None:
    """Nonlinear Gauss-Seidel sweeps over the colour classes of ``stars``, in place."""
    rings = [Rings.of(stars, cls, energy) for cls in stars.classes]
    for _ in range(sweeps):
        tau = energy.targets * energy.total_measure(pos, stars.faces)
        for cls, ring in zip(stars.classes, rings):
            newton_moves(pos, stars, cls, energy, tau, rings=ring)
