"""The :class:`Simulator`: a basis, a parameterisation, a covariance and a process composed."""

from __future__ import annotations

import functools
import os
from pathlib import Path
from collections.abc import Callable, Mapping
from functools import cached_property
from typing import Any

import numpy as np

from .basis import Basis
from .component import KINDS, Component
from .config import load_config
from .covariance import Covariance
from .encoding import encode_mesh
from .errors import IncompatibleComponentsError, InputError, InvalidParameterError, StochShapeError
from .meshio import BUILTIN_PREFIX, load_shape, save_npz
from .parameterisation import Parameterisation, SphericalMap
from .process import Process, Reference
from .random import path_generators
from .registry import INTERFACES, Registry
from .validation import as_faces, as_times, as_vertices, int_parameter, real_parameter

__all__ = ["Simulator", "Trajectory", "FRAME_BLOCK", "run_config"]

#: Frames are synthesised in aligned, zero-padded blocks of this many, so that any
#: chunking of a trajectory gives bit-identical vertices (a BLAS product's rounding may
#: depend on the shape of the block it is computed in).
FRAME_BLOCK = 16

#: Paths are simulated in blocks of at most this many, and of at most
#: :data:`NOISE_BLOCK` normal draws, to bound the memory of the noise.
PATH_BLOCK = 256
NOISE_BLOCK = 2**25

#: Tikhonov weight of the least-squares encoding of a mesh, relative to a spherical
#: area of 4 pi (a Gram matrix with unit diagonal).
ENCODING_RIDGE = 1e-9


class Trajectory:
    """Coefficient paths and the mesh they move.

    Attributes
    ----------
    times : (T+1,) time grid.
    increments : (T+1, K, 3) coefficient path minus the start coefficients (or
        (P, T+1, K, 3) for ``P`` paths): what moves the vertices. A process with a random
        start, such as a stationary Ornstein–Uhlenbeck process, moves the mesh at
        ``times[0]`` already.
    coefficients : the coefficient paths themselves, ``start_coefficients + increments``.
    start_coefficients : (K, 3) coefficients of the start shape; for a
        :attr:`~stochshape.Process.state_independent` process the mesh's encoding is
        computed on first access (the vertices do not need it).
    faces : (F, 3) triangles, the same at every frame.
    start : (V, 3) the mesh's vertices at ``times[0]``.
    map : the :class:`~stochshape.parameterisation.SphericalMap` of the mesh.
    basis_values : (K, V) basis values at the mapped vertices (row ``k`` is ``e_k``).
    config : the full configuration of the run.

    :attr:`vertices` is ``(T+1, V, 3)`` (or ``(P, T+1, V, 3)``), computed on first access;
    :meth:`frames` computes a range of frames alone, with bit-identical values.
    """

    def __init__(
        self,
        *,
        times: np.ndarray,
        increments: np.ndarray,
        start_coefficients: np.ndarray | Callable[[], np.ndarray],
        faces: np.ndarray,
        start: np.ndarray,
        map: SphericalMap,
        basis_values: np.ndarray,
        config: dict[str, Any],
        coefficients: np.ndarray | None = None,
    ) -> None:
        self.times = times
        self.increments = increments
        self._start_coefficients = start_coefficients
        self.faces = faces
        self.start = start
        self.map = map
        self.basis_values = basis_values
        self.config = config
        if coefficients is not None:
            self.coefficients = coefficients

    @cached_property
    def start_coefficients(self) -> np.ndarray:
        s = self._start_coefficients
        return s() if callable(s) else s

    @cached_property
    def coefficients(self) -> np.ndarray:
        return self.start_coefficients + self.increments

    @property
    def n_paths(self) -> int | None:
        """Number of paths, or ``None`` for a single-path trajectory."""
        return None if self.increments.ndim == 3 else self.increments.shape[0]

    @cached_property
    def vertices(self) -> np.ndarray:
        """Vertex positions at every time, ``(T+1, V, 3)`` or ``(P, T+1, V, 3)``."""
        return self.frames(0, len(self.times))

    def frames(self, start: int, stop: int) -> np.ndarray:
        """Vertices of frames ``start <= i < stop``: ``(n, V, 3)`` (or ``(P, n, V, 3)``).

        The frames of all paths form one sequence (path by path), synthesised in blocks of
        :data:`FRAME_BLOCK` frames aligned to its start and zero-padded to that size, so
        every product has the same shape and a frame's values do not depend on the range
        asked for, nor on the number of paths.
        """
        n_frames = len(self.times)
        if not (0 <= start <= stop <= n_frames):
            raise InputError(f"frame range [{start}, {stop}) is outside [0, {n_frames})")
        coef = self.increments if self.increments.ndim == 4 else self.increments[None]
        P, _, K, _ = coef.shape
        V = self.start.shape[0]
        flat = coef.reshape(P * n_frames, K, 3)
        wanted = (np.arange(P)[:, None] * n_frames + np.arange(start, stop)[None]).ravel()  # increasing
        buf = np.empty((wanted.size, 3, self.start.shape[0]))  # (frame, coordinate, vertex): the GEMM's layout
        lhs = np.zeros((FRAME_BLOCK, 3, K))
        for block in np.unique(wanted // FRAME_BLOCK):
            first = block * FRAME_BLOCK
            ids = np.arange(first, min(first + FRAME_BLOCK, flat.shape[0]))
            lhs[: ids.size] = flat[ids].transpose(0, 2, 1)
            lhs[ids.size :] = 0.0
            lo, hi = np.searchsorted(wanted, [first, first + FRAME_BLOCK])
            if hi - lo == FRAME_BLOCK:  # the whole block is wanted: write it in place
                np.matmul(lhs.reshape(-1, K), self.basis_values, out=buf[lo:hi].reshape(-1, V))
            else:
                result = (lhs.reshape(-1, K) @ self.basis_values).reshape(FRAME_BLOCK, 3, V)
                buf[lo:hi] = result[wanted[lo:hi] - first]
        gains = self.map.gains(self.start)
        if gains is not None:
            buf *= gains
        buf += self.start.T
        result = buf.reshape(P, stop - start, 3, V).transpose(0, 1, 3, 2)
        return result if self.increments.ndim == 4 else result[0]

    def save(self, path: str | os.PathLike) -> None:
        """Write ``vertices``, ``faces``, ``times`` and ``coefficients`` to an ``.npz`` file atomically."""
        save_npz(path, vertices=self.vertices, faces=self.faces, times=self.times, coefficients=self.coefficients)


class Simulator:
    """Composes a basis, a parameterisation, a covariance and a process.

    Construction checks that the four fit together: each is a component of its kind,
    the covariance accepts the basis and gives it ``K`` finite non-negative eigenvalues.
    A mismatch raises :class:`~stochshape.errors.IncompatibleComponentsError` naming both
    components.

    Parameters
    ----------
    basis, parameterisation, covariance, process : the components.
    """

    def __init__(
        self,
        basis: Basis,
        parameterisation: Parameterisation,
        covariance: Covariance,
        process: Process,
    ) -> None:
        for kind, comp in zip(KINDS, (basis, parameterisation, covariance, process)):
            if not isinstance(comp, INTERFACES[kind]):
                raise IncompatibleComponentsError(
                    f"the {kind} of a Simulator must be a {INTERFACES[kind].__name__}, got {comp!r}"
                )
        self.basis = basis
        self.parameterisation = parameterisation
        self.covariance = covariance
        self.process = process
        try:
            covariance.check_compatible(basis)
            lam = np.asarray(covariance.eigenvalues(basis), dtype=np.float64)
        except IncompatibleComponentsError:
            raise
        except StochShapeError as exc:
            raise IncompatibleComponentsError(
                f"{covariance.describe()} cannot be used with {basis.describe()}: {exc}"
            ) from exc
        if lam.shape != (basis.size,) or not np.all(np.isfinite(lam)) or np.any(lam < 0):
            raise IncompatibleComponentsError(
                f"{covariance.describe()} gave {basis.describe()} eigenvalues of shape {lam.shape} "
                f"(need ({basis.size},), finite and non-negative)"
            )
        self.eigenvalues = lam

    @classmethod
    def from_config(
        cls, config: Mapping[str, Any] | str | os.PathLike, registry: Registry | None = None
    ) -> Simulator:
        """Build from a config mapping or TOML file (see :mod:`stochshape.config`)."""
        conf = load_config(config)
        reg = registry if registry is not None else Registry()
        parts = [reg.from_config(kind, conf[kind]) for kind in KINDS]
        return cls(*parts)  # type: ignore[arg-type]

    def components(self) -> dict[str, Component]:
        """The four components by kind."""
        return dict(zip(KINDS, (self.basis, self.parameterisation, self.covariance, self.process)))

    def to_config(self) -> dict[str, dict[str, Any]]:
        """The four component tables of a config that rebuilds this simulator."""
        return {kind: comp.to_config() for kind, comp in self.components().items()}

    # -- running ----------------------------------------------------------------------------

    def encode(self, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, SphericalMap, np.ndarray]:
        """Map a mesh to the sphere and encode the shape function the process starts from.

        For the additive rule the shape function is the mesh itself, encoded by least
        squares weighted with the spherical area around each mapped vertex
        (:func:`~stochshape.encoding.encode_mesh`, with a tiny ridge,
        :data:`ENCODING_RIDGE`, so that meshes with fewer vertices than coefficients still
        encode); for the radial rule it is the unit sphere, by quadrature.

        Returns
        -------
        coefficients : (K, 3).
        map : the :class:`~stochshape.parameterisation.SphericalMap`.
        basis_values : (K, V) values of the basis at the mapped vertices.
        """
        v = as_vertices(vertices)
        f = as_faces(faces, len(v))
        smap, Et = self._map(v, f)
        return self._start_coefficients(v, f, smap, Et), smap, Et

    def _map(self, v: np.ndarray, f: np.ndarray) -> tuple[SphericalMap, np.ndarray]:
        smap = self.parameterisation.fit(v, f)
        return smap, np.ascontiguousarray(self.basis.evaluate(smap.points).T)

    def _start_coefficients(self, v: np.ndarray, f: np.ndarray, smap: SphericalMap, Et: np.ndarray) -> np.ndarray:
        if smap.update == "radial":
            return self.sphere_coefficients()
        return encode_mesh(self.basis, v, f, smap.points, ridge=ENCODING_RIDGE, basis_values=Et.T)

    def sphere_coefficients(self) -> np.ndarray:
        """Coefficients ``(K, 3)`` of the unit sphere, the identity map ``omega -> omega``."""
        return self.basis.project(lambda p: p)

    def run(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        *,
        steps: int | None = None,
        t_end: float = 1.0,
        times: np.ndarray | None = None,
        seed: int = 0,
        n_paths: int | None = None,
    ) -> Trajectory:
        """Simulate the mesh's stochastic evolution.

        Parameters
        ----------
        vertices : (V, 3) mesh vertices; faces : (F, 3) triangles.
        steps : number of time steps on the even grid ``[0, t_end]`` (default 100).
        t_end : end time of the even grid.
        times : an explicit increasing grid ``(T+1,)`` instead of ``steps`` and ``t_end``.
        seed : non-negative integer; path ``i`` uses its own child seed, so it is the same
            in any batch (see :mod:`stochshape.random`).
        n_paths : number of independent paths; ``None`` for one path without the leading axis.
        """
        v = as_vertices(vertices)
        f = as_faces(faces, len(v))
        t = self._grid(steps, t_end, times)
        P = 1 if n_paths is None else int_parameter(n_paths, "n_paths", low=1)
        smap, Et = self._map(v, f)
        lazy = self.process.state_independent and smap.update == "additive"
        start = functools.cache(lambda: self._start_coefficients(v, f, smap, Et))
        reference = Reference(start=start, sphere=self.sphere_coefficients(), encode=lambda vv, ff: self.encode(vv, ff)[0])
        process = self.process.bind(reference)
        x0 = np.zeros((self.basis.size, 3)) if lazy else start()
        coef = np.empty((P, len(t), self.basis.size, 3))
        per_path = int(np.prod(process.noise_shape(t, self.basis.size)))
        block = max(1, min(PATH_BLOCK, NOISE_BLOCK // max(per_path, 1)))
        for a in range(0, P, block):
            b = min(a + block, P)
            coef[a:b] = process.simulate_paths(x0, t, self.eigenvalues, path_generators(seed, b - a, start=a))
        grid = {"steps": len(t) - 1, "t_end": float(t[-1])} if times is None else {"times": t.tolist()}
        config = {**self.to_config(), "run": grid | {"seed": seed} | ({} if n_paths is None else {"n_paths": P})}
        if n_paths is None:
            coef = coef[0]
        return Trajectory(
            times=t,
            increments=coef if lazy else coef - x0,
            start_coefficients=start,
            coefficients=None if lazy else coef,
            faces=f,
            start=v,
            map=smap,
            basis_values=Et,
            config=config,
        )

    @staticmethod
    def _grid(steps: int | None, t_end: float, times: np.ndarray | None) -> np.ndarray:
        if times is not None:
            if steps is not None:
                raise InvalidParameterError("give either times or steps (with t_end), not both")
            return as_times(times)
        n = int_parameter(100 if steps is None else steps, "steps", low=1)
        end = real_parameter(t_end, "t_end", low=0.0, low_open=True)
        return np.linspace(0.0, end, n + 1)


def run_config(config: Mapping[str, Any] | str | os.PathLike, registry: Registry | None = None) -> Trajectory:
    """Build a simulator from a config and run it on the config's ``[run]`` shape."""
    conf = load_config(config)
    sim = Simulator.from_config(conf, registry)
    run = conf["run"]
    spec = str(run["shape"])
    vertices, faces = load_shape(spec)
    grid = {"times": run["times"]} if "times" in run else {"steps": run.get("steps"), "t_end": run.get("t_end", 1.0)}
    traj = sim.run(vertices, faces, seed=run.get("seed", 0), n_paths=run.get("n_paths"), **grid)
    if not spec.startswith(BUILTIN_PREFIX):
        spec = str(Path(spec).resolve())  # the written config reruns from any folder
    traj.config["run"] = {"shape": spec, **traj.config["run"]}
    return traj
