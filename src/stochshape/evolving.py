"""Frames of a run whose basis is recomputed on the current shape (``update_every > 0``).

A basis on the domain ``"mesh"`` with ``update_every = n > 0`` (``manifold-harmonics``)
makes the noise at time ``t`` that of the operator of the shape ``S_t`` as it is then: the
run is cut into epochs of ``n`` steps, and at the start of each epoch the basis is bound
again (:meth:`Basis.bind <stochshape.basis.Basis.bind>`) to the current vertices, which
gives new elements ``Phi_e``, new covariance eigenvalues ``lambda_e`` and the shape's
current size ``R_e``. The rebinding starts from the eigenvectors of the epoch before
(``manifold-harmonics`` makes block shift-invert subspace iterations from them and accepts
them when a bound on the error of the step covariance, weighted by the run's covariance,
which this class passes as ``variances``, is at most
:data:`~stochshape_plugins.manifold.UPDATE_TOLERANCE`; otherwise it makes the full solve;
see :func:`stochshape_plugins.manifold.update_eigenpairs`): either way the eigenpairs
depend only on the path so far.

**How the coefficients carry over: in vertex space.** The process' coefficient path
``c(t)`` (simulated once, with the start's eigenvalues ``lambda_0``, from each path's own
seed) is the one record of the randomness. Within epoch ``e``, starting at frame ``j_e``
from the vertices ``A_e`` reached there,

``v(t) = A_e + g_e Phi_e (r_e * (c(t) - c(t_{j_e})))``,  ``r_e = sqrt(lambda_e / lambda_0)``

(``g_e`` is ``R_e`` under the run's ``"rms-radius"`` scale, else the fixed length). Nothing
is projected from one basis onto the next: each step's increment is synthesised in the
basis of its epoch, so, given the shape at the start of the epoch, every increment is a
Gaussian increment with covariance ``g_e^2 Phi_e diag(lambda_e) Phi_e^T dt`` for a
Brownian process, where ``(lambda_e, Phi_e)`` are the eigenpairs of the epoch's operator
to the update's accepted error (see ``docs/model.md``). This needs a process whose
increments do not depend on its state and scale with ``sqrt(lambda)`` (``brownian``,
``fbm``): the simulator refuses others.

**Reproducibility.** A path's frames depend only on its coefficient path, so the same seed
gives the same path in any chunking and on any number of workers. When a rebinding gives
back the basis itself (the operator held fixed), the epoch goes on: then the frames are
made by the same :class:`~stochshape.synthesis.Synthesis` as a run with
``update_every = 0``, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .errors import MeshError
from .mesh import Mesh
from .synthesis import BlockLayout, Synthesis

__all__ = ["EvolvingSynthesis"]


class EvolvingSynthesis:
    """The frames of coefficient paths under a basis recomputed every ``update_every`` steps.

    It has the interface of :class:`~stochshape.synthesis.Synthesis` that trajectories and
    streamed runs use (:meth:`frames`, :meth:`stream`, ``layout``, ``precision``,
    ``dtype``, ``threads``, ``method``); see the module docstring for the model.

    Parameters
    ----------
    fixed : the run's fixed-operator :class:`~stochshape.synthesis.Synthesis` (the first epoch).
    simulator : the simulator, its basis bound to the start mesh.
    faces : (F, 3) the mesh's triangles.
    scale : the run's length rule: ``"rms-radius"`` (the current shape's size) or a length.
    """

    method = "matrix"

    def __init__(self, fixed: Synthesis, simulator: Any, faces: np.ndarray, scale: str | float) -> None:
        self.fixed = fixed
        self.simulator = simulator
        self.faces = faces
        self.scale = scale
        self.every = int(simulator.basis.update_every)
        self.layout = fixed.layout
        self.precision = fixed.precision
        self.dtype = fixed.dtype
        self.start = fixed.start

    @property
    def threads(self) -> int:
        return self.fixed.threads

    @threads.setter
    def threads(self, value: int) -> None:
        self.fixed.threads = value

    def path_frames(self, path: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """All frames ``(T+1, 3, V)`` (in the synthesis' precision) of one coefficient path ``(T+1, K, 3)``."""
        n_frames, V = self.layout.n_frames, self.layout.n_vertices
        out = np.empty((n_frames, 3, V), dtype=self.dtype)
        sim = self.simulator
        basis, lam0 = sim.basis, sim.eigenvalues
        first, synth, paths, org = 0, self.fixed, path[None], origin
        boundary = self.every
        while True:
            end = min(boundary, n_frames - 1)  # the epoch's frames [first, end]
            out[first : end + 1] = synth.frames(paths, org, (first, end + 1))[0]
            if end == n_frames - 1:
                return out
            shape = out[end].T.astype(np.float64)
            try:
                current = Mesh(shape, self.faces)  # the shape reached: the defects of any mesh refused here
            except MeshError as exc:
                raise MeshError(
                    f"the shape reached at frame {end} is not a valid mesh ({str(exc).split(';')[0]}): "
                    "lower the noise (covariance.scale) or recompute the operator more often (update_every)"
                ) from None
            new = basis.bind(current, variances=sim.covariance.eigenvalues)
            boundary += self.every
            if new is basis:  # the operator held fixed: the epoch goes on
                continue
            basis = new
            lam = np.asarray(sim.covariance.eigenvalues(basis), dtype=np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(lam0 > 0, np.sqrt(lam / lam0), 0.0)
            radius = getattr(basis, "radius", None)  # the size of the shape it was bound to, if it says
            if radius is None:
                radius = current.rms_radius
            gain = radius if isinstance(self.scale, str) else float(self.scale)
            rows = np.ascontiguousarray(basis.evaluate(shape).T)
            layout = BlockLayout.for_run(n_frames, V, basis.size)
            synth = Synthesis(rows, shape, gain, layout, precision=self.precision, threads=self.fixed.threads)
            paths = path[None] * ratio[:, None]
            org, first = paths[0, end], end

    def frames(
        self,
        paths: np.ndarray,
        origin: np.ndarray,
        frames: tuple[int, int] | None = None,
        vertices: tuple[int, int] | None = None,
    ) -> np.ndarray:
        """As :meth:`Synthesis.frames <stochshape.synthesis.Synthesis.frames>`: ``(P, frames, 3, vertices)``."""
        f0, f1 = (0, self.layout.n_frames) if frames is None else frames
        v0, v1 = (0, self.layout.n_vertices) if vertices is None else vertices
        return np.stack([self.path_frames(p, origin)[f0:f1, :, v0:v1] for p in paths])

    def stream(
        self,
        paths: np.ndarray,
        origin: np.ndarray,
        sink: Callable[[int, int, int, int, int, np.ndarray], None],
        *,
        frames: tuple[int, int] | None = None,
        vertices: tuple[int, int] | None = None,
        place: Callable[[int, int, int, int, int], np.ndarray | None] | None = None,
    ) -> None:
        """As :meth:`Synthesis.stream <stochshape.synthesis.Synthesis.stream>`, one path at a time."""
        f0, f1 = (0, self.layout.n_frames) if frames is None else frames
        v0, v1 = (0, self.layout.n_vertices) if vertices is None else vertices
        for p in range(paths.shape[0]):
            whole = self.path_frames(paths[p], origin)
            for fa, fb in self.layout.frame_ranges(f0, f1):
                for a, b in self.layout.vertex_ranges(v0, v1):
                    block = whole[fa:fb, :, a:b]
                    direct = None if place is None else place(p, fa, fb, a, b)
                    if direct is not None:
                        direct[...] = block.reshape(direct.shape)
                    else:
                        sink(p, fa, fb, a, b, np.ascontiguousarray(block))
