"""The :class:`Simulator`: a basis, a parameterisation, a covariance and a process composed.

A run goes through five named steps (:meth:`Simulator.prepare` does the first four,
:meth:`PreparedRun.paths` the fifth, and :class:`Trajectory` synthesises frames):

1. **measure** the mesh: its area-weighted centroid and RMS radius (:class:`ShapeFrame`);
2. **map** it to the sphere (the parameterisation) and evaluate the basis at the mapped
   vertices, stored as ``basis_rows (K, V)``;
3. **check** the map: a map that folds triangles is reported, and refused where the run
   must invert it (encoding the start shape), unless folds are allowed;
4. **bind** the process to the run's shapes (the start's and the sphere's coefficients);
5. **simulate** each path from its own generator, in blocks of paths.

**Units.** The process runs on the shape measured in units of its own size: the
coefficients describe ``u = (v - centre) / scale``, with ``centre`` the mesh's
area-weighted centroid and ``scale`` its area-weighted RMS radius about it
(:attr:`~stochshape.mesh.Mesh.rms_radius`), so one config moves a 1-unit cow and a
658-unit scan by the same fraction, and scaling a mesh by ``c`` scales its trajectory by
``c``. ``[run] scale`` may instead give a fixed length in the mesh's units. With the
radial update rule the shape function is the unit sphere and each vertex moves by its
own distance to the centre, so the rule is unit-free already and ``scale`` does not enter.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from .basis import Basis
from .component import KINDS, Component
from .config import load_config, record_paths, shape_record
from .covariance import Covariance
from .errors import (
    FoldedMapError,
    FoldWarning,
    IncompatibleComponentsError,
    InputError,
    InvalidParameterError,
    StochShapeError,
    TruncationWarning,
)
from .leastsquares import RIDGE, normal_equations, solve_normal_equations
from .mesh import Mesh
from .meshio import load_shape
from .parameterisation import Parameterisation, SphericalMap
from .process import Process, Reference
from .random import path_generators
from .registry import INTERFACES, Registry, default_registry
from .resources import require_memory
from .speed import prefetch
from .synthesis import PRECISIONS, BasisRows, BlockLayout, Synthesis, choose_method
from .validation import allow_code as code_policy
from .validation import as_times, bool_parameter, int_parameter, real_parameter

__all__ = [
    "Simulator", "PreparedRun", "Trajectory", "ShapeFrame", "run_config", "fold_remedy", "PATH_BLOCK", "NOISE_BLOCK"
]

#: Paths are simulated in blocks of at most this many, and of at most
#: :data:`NOISE_BLOCK` normal draws, to bound the memory of the noise.
PATH_BLOCK = 256
NOISE_BLOCK = 2**25

#: The ways of choosing the length unit of a run (besides a number).
SCALE_RULES: tuple[str, ...] = ("rms-radius",)


@dataclass(frozen=True)
class ShapeFrame:
    """Where a shape sits and how large it is: the frame in which its coefficients are taken.

    Attributes
    ----------
    centre : (3,) the origin of the shape function (the mesh's area-weighted centroid).
    scale : the unit of length (the mesh's RMS radius, or a length given in ``[run] scale``).
    """

    centre: np.ndarray
    scale: float

    def to_shape(self, vertices: np.ndarray) -> np.ndarray:
        """Positions ``(V, 3)`` in the frame's units: ``(vertices - centre) / scale``."""
        return (vertices - self.centre) / self.scale


class Trajectory:
    """Coefficient paths and the mesh they move.

    Attributes
    ----------
    times : (T+1,) time grid.
    paths : (T+1, K, 3) the process' coefficient path (or (P, T+1, K, 3) for ``P`` paths),
        started from :attr:`origin`, in units of :attr:`frame`'s scale. It is the one
        record of the randomness; the other arrays derive from it.
    origin : (K, 3) the coefficients the process started from: the start shape's, or zeros
        for a :attr:`~stochshape.Process.state_independent` process under the additive
        rule, which moves the mesh by its increments alone.
    increments : ``paths - origin``, what moves the vertices. A process with a random
        start, such as a stationary Ornstein–Uhlenbeck process, moves the mesh at
        ``times[0]`` already.
    start_coefficients : (K, 3) coefficients of the start shape in the frame's units (for a
        state-independent process the mesh's encoding is computed on first access; the
        vertices do not need it). Reading it through a map that folds raises
        :class:`~stochshape.errors.FoldedMapError` unless folds were allowed.
    coefficients : the coefficient paths of the shape, ``paths`` when the process started
        from the start shape, else ``start_coefficients + paths``.
    mesh : the start :class:`~stochshape.mesh.Mesh`; :attr:`start` and :attr:`faces` are
        its vertices ``(V, 3)`` and triangles ``(F, 3)``, the same at every frame.
    map : the :class:`~stochshape.parameterisation.SphericalMap` of the mesh.
    basis_rows : (K, V) basis values at the mapped vertices (row ``k`` is ``e_k``); a
        :class:`~stochshape.synthesis.BasisRows` evaluating blocks on demand when a fast
        transform synthesises the frames.
    frame : the :class:`ShapeFrame` of the coefficients.
    synthesis : the :class:`~stochshape.synthesis.Synthesis` that makes the frames.
    first_path : the index of the first path (its seed's child), 0 unless a run was split.
    config : the full configuration of the run.
    prepared : the :class:`PreparedRun` the paths came from, which writes the run folder
        (:meth:`save`) as it does for ``stochshape simulate``.

    :attr:`vertices` is ``(T+1, V, 3)`` (or ``(P, T+1, V, 3)``), computed on first access;
    :meth:`frames` computes a range of frames alone, with bit-identical values
    (:mod:`stochshape.synthesis`).
    """

    def __init__(
        self,
        *,
        times: np.ndarray,
        paths: np.ndarray,
        origin: np.ndarray,
        start_coefficients: Callable[[], np.ndarray],
        mesh: Mesh,
        map: SphericalMap,
        basis_rows: np.ndarray,
        frame: ShapeFrame,
        synthesis: Synthesis,
        config: dict[str, Any],
        first_path: int = 0,
        prepared: PreparedRun,
    ) -> None:
        self.prepared = prepared
        self.times = times
        self.paths = paths
        self.origin = origin
        self._start_coefficients = start_coefficients
        self.mesh = mesh
        self.map = map
        self.basis_rows = basis_rows
        self.frame = frame
        self.synthesis = synthesis
        self.config = config
        self.first_path = first_path

    @property
    def start(self) -> np.ndarray:
        """(V, 3) the vertices at the start."""
        return self.mesh.vertices

    @property
    def faces(self) -> np.ndarray:
        """(F, 3) the triangles."""
        return self.mesh.faces

    @cached_property
    def start_coefficients(self) -> np.ndarray:
        return self._start_coefficients()

    @cached_property
    def increments(self) -> np.ndarray:
        return self.paths - self.origin

    @cached_property
    def coefficients(self) -> np.ndarray:
        return self.paths + (self.start_coefficients - self.origin)  # exactly ``paths`` when they start there

    @property
    def n_paths(self) -> int | None:
        """Number of paths, or ``None`` for a single-path trajectory."""
        return None if self.paths.ndim == 3 else self.paths.shape[0]

    @cached_property
    def vertices(self) -> np.ndarray:
        """Vertex positions at every time, ``(T+1, V, 3)`` or ``(P, T+1, V, 3)``."""
        return self.frames(0, len(self.times))

    def frames(self, start: int, stop: int) -> np.ndarray:
        """Vertices of frames ``start <= i < stop``: ``(n, V, 3)`` (or ``(P, n, V, 3)``).

        The values do not depend on the range asked for, nor on the number of paths.
        """
        n_frames = len(self.times)
        if not (0 <= start <= stop <= n_frames):
            raise InputError(f"frame range [{start}, {stop}) is outside [0, {n_frames})")
        paths = self.paths if self.paths.ndim == 4 else self.paths[None]
        V = self.mesh.n_vertices
        require_memory(
            paths.shape[0] * (stop - start) * V * 3 * self.synthesis.dtype.itemsize,
            f"the vertices of {paths.shape[0]} path(s) x {stop - start} frames x {V} vertices",
            "ask for fewer frames at a time (Trajectory.frames), or stream the run to disk (stochshape simulate)",
        )
        out = self.synthesis.frames(paths, self.origin, (start, stop)).transpose(0, 1, 3, 2)
        return out if self.paths.ndim == 4 else out[0]

    def save(self, folder: str | os.PathLike, *, overwrite: bool = False) -> os.PathLike:
        """Write the run into a folder as ``stochshape simulate`` does, without pictures.

        The folder gets ``config.toml`` (with the run record), ``quality.json`` and the
        arrays (:mod:`stochshape.store`); :func:`stochshape.load` opens it. The folder is
        written whole or not at all (:class:`~stochshape.runfolder.RunFolder`); ``overwrite``
        replaces only an earlier run written there, never a folder holding anything else.

        Returns
        -------
        pathlib.Path
            The folder written, to pass to :func:`stochshape.load`.
        """
        from pathlib import Path

        from .runfolder import RunFolder

        with RunFolder(folder, overwrite=overwrite) as out:
            self.write(out.path)
        return Path(folder)

    def write(self, path: str | os.PathLike) -> None:
        """Write the run's ``config.toml``, ``quality.json`` and arrays into the folder ``path``.

        :meth:`save` calls it inside a :class:`~stochshape.runfolder.RunFolder`; a command
        that writes more files beside the run (pictures, a conditioned summary) calls it on
        its own run folder's temporary path, so that the whole folder is committed at once.
        """
        try:
            coefficients = self.coefficients
        except FoldedMapError:
            coefficients = None
        group = self.prepared.create_store(
            path, n_paths=self.n_paths, first_path=self.first_path, coefficients=coefficients is not None
        )
        group["vertices"][...] = self.vertices
        group["paths"][...] = self.paths
        if coefficients is not None:
            group["coefficients"][...] = coefficients
        self.prepared.describe(path, self.config)


class PreparedRun:
    """A run with its mesh mapped, its basis evaluated and its process bound: ready for paths.

    Made by :meth:`Simulator.prepare`. :meth:`paths` simulates any range of paths
    (path ``i`` from its own generator, so ranges computed apart, on other workers or in
    other jobs, equal the same paths of one run), and :meth:`trajectory` wraps them.

    Attributes
    ----------
    simulator, mesh, times, map, frame, process (bound), x0 (the start coefficients the
    process starts from: zeros for a state-independent process under the additive rule,
    which moves the mesh by its increments alone), seed, layout, synthesis, config.
    encodes_start : whether the run encoded its start shape (``x0`` is its coefficients);
        a run streamed to disk stores the shape's coefficients only then.
    basis_rows : the basis at the mapped vertices, ``(K, V)``, or a
    :class:`~stochshape.synthesis.BasisRows` evaluating blocks of it on demand.
    """

    def __init__(
        self,
        *,
        simulator: Simulator,
        mesh: Mesh,
        times: np.ndarray,
        smap: SphericalMap,
        basis_rows: np.ndarray,
        frame: ShapeFrame,
        process: Process,
        x0: np.ndarray,
        start_coefficients: Callable[[], np.ndarray],
        encodes_start: bool,
        seed: int,
        config: dict[str, Any],
        precision: str = "float64",
        method: str = "matrix",
    ) -> None:
        self.simulator = simulator
        self.mesh = mesh
        self.times = times
        self.map = smap
        self.basis_rows = basis_rows
        self.frame = frame
        self.process = process
        self.x0 = x0
        self.start_coefficients = start_coefficients
        self.encodes_start = encodes_start
        self.seed = seed
        self.config = config
        self.layout = BlockLayout.for_run(len(times), mesh.n_vertices, simulator.basis.size, method)
        gains = smap.gains(mesh.vertices)
        self.synthesis = Synthesis(
            basis_rows, mesh.vertices, frame.scale if gains is None else gains, self.layout, precision=precision,
            method=method,
        )
        if getattr(simulator.basis, "update_every", 0):  # the operator of the current shape (stochshape.evolving)
            from .evolving import EvolvingSynthesis

            self.synthesis = EvolvingSynthesis(self.synthesis, simulator, mesh.faces, config["run"]["scale"])

    def __getstate__(self) -> dict[str, Any]:
        """Pickled (for the workers of a cluster) with the start's coefficients computed, or the refusal to."""
        state = dict(self.__dict__)
        try:
            state["start_coefficients"] = _Known(self.start_coefficients())
        except FoldedMapError as exc:
            state["start_coefficients"] = _Refused(str(exc))
        return state

    def paths(self, first: int, count: int) -> np.ndarray:
        """Coefficient paths ``(count, T+1, K, 3)`` number ``first, ..., first + count - 1``, from :attr:`x0`."""
        sim = self.simulator
        K = sim.basis.size
        out = np.empty((count, len(self.times), K, 3))
        per_path = int(np.prod(self.process.noise_shape(self.times, K)))
        block = max(1, min(PATH_BLOCK, NOISE_BLOCK // max(per_path, 1)))
        for a in range(0, count, block):
            b = min(a + block, count)
            rngs = path_generators(self.seed, b - a, start=first + a)
            out[a:b] = self.process.simulate_paths(self.x0, self.times, sim.eigenvalues, rngs)
        return out

    def trajectory(self, paths: np.ndarray, *, first_path: int = 0) -> Trajectory:
        """The :class:`Trajectory` of coefficient paths ``(T+1, K, 3)`` or ``(P, T+1, K, 3)`` of this run."""
        return Trajectory(
            times=self.times,
            paths=paths,
            origin=self.x0,
            start_coefficients=self.start_coefficients,
            mesh=self.mesh,
            map=self.map,
            basis_rows=self.basis_rows,
            frame=self.frame,
            synthesis=self.synthesis,
            config=self.config,
            first_path=first_path,
            prepared=self,
        )

    def create_store(
        self,
        folder: str | os.PathLike,
        *,
        n_paths: int | None,
        first_path: int = 0,
        coefficients: bool | None = None,
        times: np.ndarray | None = None,
        layout: BlockLayout | None = None,
        attributes: Mapping[str, Any] | None = None,
    ) -> Any:
        """The Zarr group of this run's arrays in ``folder``, still empty: the one place a run's store is laid out.

        ``stochshape simulate`` streams paths into it (:func:`stochshape.ensemble.run_paths`);
        :meth:`Trajectory.save` and a tree run fill it from memory. ``coefficients``: whether
        to store the shape's coefficients (by default when the run encoded its start,
        :attr:`encodes_start`); ``times`` and ``layout`` (the chunks) are the run's unless
        given (a tree run stores its nodes as frames, at their depths); ``attributes`` are
        added to the group's.
        """
        from .store import create_store

        layout = self.layout if layout is None else layout
        return create_store(
            folder, n_paths=n_paths, times=self.times if times is None else times, faces=self.mesh.faces,
            start=self.mesh.vertices, points=self.map.points, origin=self.x0, frame_block=layout.frame_block,
            vertex_block=layout.vertex_block, dtype=self.synthesis.precision,
            coefficients=self.encodes_start if coefficients is None else coefficients,
            attributes={"first_path": first_path, "frame_centre": self.frame.centre.tolist(),
                        "frame_scale": self.frame.scale, **(attributes or {})},
        )

    def describe(self, folder: str | os.PathLike, config: Mapping[str, Any], registry: Registry | None = None) -> list[str]:
        """Write ``config.toml`` (its paths recorded, with the run record) and ``quality.json``; return their names.

        The one place a run folder's description is written, by ``stochshape simulate``
        and :meth:`Trajectory.save` alike (:func:`stochshape.record.make_record`).
        """
        from .record import make_record
        from .store import write_description

        recorded = record_paths(config)
        recorded["record"] = make_record(recorded, self.mesh, registry)
        return write_description(folder, recorded, self.map.quality.as_dict())


def fold_remedy(vertices: Mesh | np.ndarray, faces: np.ndarray | None = None) -> str:
    """What to do about a map of this mesh (a :class:`Mesh`, or its arrays) that folds, as a clause of a message.

    A closed genus-0 mesh has bijective maps (``auto`` picks one); a mesh with a handle or a
    hole has none, and the remedy is the basis of the mesh itself, which needs no map. The
    topology of a :class:`Mesh` is measured once (:func:`~stochshape.meshcheck.check_mesh`).
    """
    from .meshcheck import GenusError, OpenMeshError, check_mesh

    problems = check_mesh(vertices, faces).problems("a bijective map to the sphere")
    if not problems:
        return (
            "map the mesh with --parameterisation auto (the first bijective map of radial, conformal and "
            "area-preserving; area-preserving is bijective on every closed genus-0 mesh)"
        )
    cls, message = problems[0]
    if cls in (GenusError, OpenMeshError):
        return (
            f"no map to the sphere is bijective here ({_the(message.split(';')[0])}): use --basis manifold-harmonics, "
            "the basis of the mesh itself, which needs no map"
        )
    problem, _, fix = message.partition(";")
    return f"the bijective maps refuse this mesh ({_the(problem)}){';' if fix else ''}{fix}"


def _the(problem: str) -> str:
    """``"mesh has ..."`` as ``"the mesh has ..."``, for a clause inside a sentence."""
    return "the " + problem if problem.startswith("mesh ") else problem


class _Known:
    """A value computed before pickling: ``_Known(v)() is v``."""

    def __init__(self, value: np.ndarray) -> None:
        self.value = value

    def __call__(self) -> np.ndarray:
        return self.value


class _Refused:
    """A value that could not be computed: calling it raises the refusal again."""

    def __init__(self, message: str) -> None:
        self.message = message

    def __call__(self) -> np.ndarray:
        raise FoldedMapError(self.message)


class Simulator:
    """Composes a basis, a parameterisation, a covariance and a process.

    Construction checks that the four fit together: each is a component of its kind,
    the covariance accepts the basis and gives it ``K`` finite non-negative eigenvalues.
    A mismatch raises :class:`~stochshape.errors.IncompatibleComponentsError` naming both
    components. A covariance whose untruncated series is not trace class (regularity at
    most 0) gives a :class:`~stochshape.errors.TruncationWarning`: the noise then depends
    on the truncation.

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
        if basis.domain != parameterisation.domain:
            raise IncompatibleComponentsError(
                f"{basis.describe()} lives on the {basis.domain} but {parameterisation.describe()} maps to the "
                f"{parameterisation.domain}: use a parameterisation of domain {basis.domain!r}"
                + (" (intrinsic)" if basis.domain == "mesh" else " (e.g. radial, conformal, area-preserving)")
            )
        if getattr(basis, "update_every", 0) and not (process.state_independent and parameterisation.domain == "mesh"):
            raise IncompatibleComponentsError(
                f"{basis.describe()} recomputes its operator on the current shape, which needs a process whose "
                f"increments do not depend on its state (brownian, fbm), not {process.describe()}; set "
                "basis.update_every=0 to keep the start's operator"
            )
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
        nu = covariance.regularity(basis)
        if nu <= 0:
            warnings.warn(
                f"{covariance.describe()} is not trace class untruncated (regularity {nu:g} <= 0): the noise is "
                f"finite only because {basis.describe()} stops at {basis.size} elements, and grows with more; "
                "use a faster decay (e.g. bessel with s > 1) for shapes that stay smooth as K grows",
                TruncationWarning,
                stacklevel=2,
            )

    @classmethod
    def from_config(
        cls,
        config: Mapping[str, Any] | str | os.PathLike,
        registry: Registry | None = None,
        *,
        allow_code: bool | Sequence[str] | None = None,
    ) -> Simulator:
        """Build from a config mapping or TOML file (see :mod:`stochshape.config`).

        Components come from ``registry``, by default the installed plugins
        (:func:`~stochshape.registry.default_registry`, built once per process). A
        ``"module:function"`` reference in the config (an ``ito`` drift, a ``localised``
        weight) is code: it is refused unless ``allow_code`` is ``True`` or lists its
        module (:func:`stochshape.validation.allow_code`; ``None`` keeps the policy in force).
        """
        conf = load_config(config)
        reg = registry if registry is not None else default_registry()
        with contextlib.nullcontext() if allow_code is None else code_policy(allow_code):
            parts = [reg.from_config(kind, conf[kind]) for kind in KINDS]
        return cls(*parts)  # type: ignore[arg-type]

    def on_mesh(self, mesh: Mesh) -> Simulator:
        """This simulator with its basis bound to ``mesh`` (:meth:`Basis.bind <stochshape.basis.Basis.bind>`).

        ``self`` for a basis on the sphere; for a basis on the mesh, a simulator whose
        basis and eigenvalues are those of this mesh.
        """
        if self.basis.bound_to(mesh.vertices, mesh.faces):
            return self
        return Simulator(self.basis.bind(mesh), self.parameterisation, self.covariance, self.process)

    def components(self) -> dict[str, Component]:
        """The four components by kind."""
        return dict(zip(KINDS, (self.basis, self.parameterisation, self.covariance, self.process)))

    def to_config(self) -> dict[str, dict[str, Any]]:
        """The four component tables of a config that rebuilds this simulator."""
        return {kind: comp.to_config() for kind, comp in self.components().items()}

    # -- the steps of a run -------------------------------------------------------------------

    @staticmethod
    def measure(mesh: Mesh, scale: str | float = "rms-radius") -> ShapeFrame:
        """Step 1: the :class:`ShapeFrame` of a mesh (see the module docstring)."""
        if isinstance(scale, str):
            if scale not in SCALE_RULES:
                raise InvalidParameterError(
                    f"scale must be {' or '.join(map(repr, SCALE_RULES))} or a positive length, got {scale!r}"
                )
            length = mesh.rms_radius
        else:
            length = real_parameter(scale, "scale", low=0.0, low_open=True)
        return ShapeFrame(mesh.centroid, length)

    def map(self, mesh: Mesh, *, hold_basis: bool = True) -> tuple[SphericalMap, np.ndarray | BasisRows]:
        """Step 2: the mesh's spherical map and the basis at its points.

        With ``hold_basis`` the basis values are evaluated at once, ``(K, V)``; otherwise
        they come a block of vertices at a time (:class:`~stochshape.synthesis.BasisRows`),
        for runs streamed to disk whose ``(K, V)`` matrix would not fit in memory.
        """
        if hold_basis:
            require_memory(
                8.0 * self.basis.size * mesh.n_vertices,
                f"the {self.basis.size} elements of {self.basis.describe()} at {mesh.n_vertices} vertices",
                "use fewer coefficients or a coarser mesh, or write the run with stochshape simulate, which "
                "evaluates the basis a block of vertices at a time",
            )
        smap = self.parameterisation.fit(mesh)  # the checked Mesh: nothing is checked or measured again
        rows = BasisRows(self.basis, smap.points)
        return smap, (rows(0, mesh.n_vertices) if hold_basis else rows)

    def check_map(self, smap: SphericalMap, *, inverted: bool, allow_folds: bool) -> None:
        """Step 3: report a map that folds; refuse it where the run inverts it (``inverted``).

        A map folds as :attr:`SphericalMap.folding` says. Raises
        :class:`~stochshape.errors.FoldedMapError` when the run inverts the map and folds
        are not allowed; otherwise warns with a :class:`~stochshape.errors.FoldWarning`.
        Both name the count and the remedy.
        """
        if smap.folding is None:
            return
        what = smap.folding.replace("the map", f"the {self.parameterisation.name!r} map", 1)
        what += ", so it is not a bijection of the mesh onto the sphere"
        remedy = fold_remedy(smap.mesh) if smap.mesh is not None else fold_remedy(smap.vertices, smap.faces)
        if inverted and not allow_folds:
            raise FoldedMapError(
                f"{what}, and this run encodes the mesh's shape through it; {remedy}, or accept the folds with "
                "--allow-folds (allow_folds=True)"
            )
        if inverted:
            effect = "the shape is encoded through it as allowed"
        else:
            effect = "folded parts move with the noise of other parts"
        warnings.warn(f"{what}: {effect}; {remedy}", FoldWarning, stacklevel=3)

    def encode(
        self, vertices: Any, faces: Any = None, *, frame: ShapeFrame | None = None, allow_folds: bool = False
    ) -> tuple[np.ndarray, SphericalMap, np.ndarray]:
        """Map a mesh to the sphere and encode the shape function a process starts from.

        For the additive rule the shape function is the mesh in the units of ``frame``
        (by default its own, :meth:`measure`), encoded by least squares weighted with the
        spherical area around each mapped vertex
        (:func:`~stochshape.leastsquares.fit_coefficients`, with the ridge
        :data:`~stochshape.leastsquares.RIDGE`); for the radial rule it is the unit
        sphere, by quadrature. A map that folds is refused unless ``allow_folds``.

        Returns
        -------
        coefficients : (K, 3).
        map : the :class:`~stochshape.parameterisation.SphericalMap`.
        basis_rows : (K, V) values of the basis at the mapped vertices.
        """
        mesh = Mesh.of(vertices, faces)
        if not self.basis.bound_to(mesh.vertices, mesh.faces):
            if self.basis.bound:  # a basis of another mesh: the shape is read vertex by vertex
                return self._encode_by_vertex(mesh, frame)
            return self.on_mesh(mesh).encode(mesh, frame=frame, allow_folds=allow_folds)
        smap, rows = self.map(mesh)
        self.check_map(smap, inverted=smap.update == "additive", allow_folds=allow_folds)
        frame = self.measure(mesh) if frame is None else frame
        return self._shape_coefficients(mesh, frame, smap, rows), smap, rows

    def _encode_by_vertex(self, mesh: Mesh, frame: ShapeFrame | None) -> tuple[np.ndarray, SphericalMap, np.ndarray]:
        """A mesh of the same connectivity as the one a basis on the mesh is bound to, vertex ``i`` at vertex ``i``."""
        own = self.basis.quadrature()[0]
        if own.shape != mesh.vertices.shape or not self.basis.bound_to(own, mesh.faces):
            raise IncompatibleComponentsError(
                f"{self.basis.describe()} is bound to a mesh of {len(own)} vertices and encodes another shape only "
                f"through the same connectivity (vertex i at vertex i); this one has {mesh.n_vertices} vertices or "
                "other faces: remesh it onto the start's connectivity"
            )
        smap, rows = self.map(Mesh(own, mesh.faces))
        frame = self.measure(mesh) if frame is None else frame
        return self._shape_coefficients(mesh, frame, smap, rows), smap, rows

    def _shape_coefficients(
        self, mesh: Mesh, frame: ShapeFrame, smap: SphericalMap, rows: np.ndarray | BasisRows
    ) -> np.ndarray:
        """Coefficients ``(K, 3)`` of a mesh mapped by ``smap``, in the units of ``frame``."""
        if smap.update == "radial":
            return self.sphere_coefficients()
        values = frame.to_shape(mesh.vertices)
        K = self.basis.size
        require_memory(
            8.0 * 2 * K * K, f"the least-squares encoding of the start shape in {K} coefficients",
            "use fewer coefficients, or a state-independent process (brownian, fbm), which needs no encoding",
        )
        return self.least_squares(smap, rows, values)

    def encoding_weights(self, smap: SphericalMap) -> np.ndarray:
        """``(V,)`` the weights of the least squares at the mapped vertices.

        The map's spherical areas for a map to the sphere; the basis' own quadrature weights
        (the mesh's masses) for a basis on the mesh itself.
        """
        return smap.weights if smap.domain == "sphere" else self.basis.quadrature()[1]

    def least_squares(self, smap: SphericalMap, rows: np.ndarray | BasisRows, values: np.ndarray) -> np.ndarray:
        """Coefficients ``(K, m)`` of ``values (V, m)`` at the mapped vertices, by weighted least squares.

        The normal equations are summed over the synthesis' blocks of vertices, so that a run
        holding the basis and one evaluating it block by block give the same bits; the ridge
        is :data:`~stochshape.leastsquares.RIDGE`.
        """
        K, V = self.basis.size, len(values)
        weights = self.encoding_weights(smap)
        gram, rhs = np.zeros((K, K)), np.zeros((K, values.shape[1]))
        for a, b in BlockLayout.for_run(1, V, K).vertex_ranges():
            block = rows(a, b) if callable(rows) else rows[:, a:b]
            g, r = normal_equations(block.T, weights[a:b], values[a:b])
            gram += g
            rhs += r
        gram[np.diag_indices_from(gram)] += RIDGE
        return solve_normal_equations(
            gram, rhs, what=f"{V} points do not determine the {K} coefficients of {self.basis.describe()}"
        )

    def sphere_coefficients(self) -> np.ndarray:
        """Coefficients ``(K, 3)`` of the unit sphere, the identity map ``omega -> omega``."""
        if self.basis.domain != "sphere":
            raise IncompatibleComponentsError(
                f"{self.basis.describe()} lives on the mesh, where the unit sphere is no shape (no map pairs its points "
                "with the vertices): relax to mean='start' or to a mesh of the start's connectivity"
            )
        if not hasattr(self, "_sphere"):
            self._sphere = self.basis.project(lambda p: p)
        return self._sphere

    def prepare(
        self,
        vertices: Any,
        faces: Any = None,
        *,
        steps: int | None = None,
        t_end: float = 1.0,
        times: np.ndarray | None = None,
        seed: int = 0,
        scale: str | float = "rms-radius",
        allow_folds: bool = False,
        precision: str = "float64",
        synthesis: str = "auto",
        n_paths: int | None = None,
        hold_basis: bool = True,
    ) -> PreparedRun:
        """Steps 1 to 4 of a run (see the module docstring); the arguments are those of :meth:`run`.

        ``hold_basis=False`` evaluates the basis a block of vertices at a time when it is
        needed (:meth:`map`), for runs streamed to disk; the results are the same bits.
        """
        mesh = Mesh.of(vertices, faces)
        if not self.basis.bound_to(mesh.vertices, mesh.faces):  # a basis of the mesh itself: its eigenvalues now
            return self.on_mesh(mesh).prepare(
                mesh, steps=steps, t_end=t_end, times=times, seed=seed, scale=scale, allow_folds=allow_folds,
                precision=precision, synthesis=synthesis, n_paths=n_paths, hold_basis=hold_basis,
            )
        t = self._grid(steps, t_end, times)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            path_generators(seed, 0)  # raises the seed's error
        allow = bool_parameter(allow_folds, "allow_folds")
        method = choose_method(synthesis, self.basis)
        smap, rows = self.map(mesh, hold_basis=hold_basis and method == "matrix")
        additive = smap.update == "additive"  # the radial rule's shape function is the sphere: no inversion
        # the radial rule deforms the unit sphere around its centre, with each vertex's own gain
        frame = self.measure(mesh, scale) if additive else ShapeFrame(smap.centre, 1.0)
        lazy = self.process.state_independent and additive
        self.check_map(smap, inverted=additive and not lazy, allow_folds=allow)

        @functools.cache
        def start() -> np.ndarray:
            if additive:  # the radial rule's start is the sphere: nothing is inverted, nothing to say again
                self.check_map(smap, inverted=True, allow_folds=allow)
            return self._shape_coefficients(mesh, frame, smap, rows)

        def encode_other(vv: np.ndarray, ff: np.ndarray) -> np.ndarray:  # in the start's frame
            return self.encode(vv, ff, frame=frame, allow_folds=allow)[0]

        reference = Reference(start=start, sphere=self.sphere_coefficients, encode=encode_other)
        process = self.process.bind(reference)
        x0 = np.zeros((self.basis.size, 3)) if lazy else start()
        grid = {"steps": len(t) - 1, "t_end": float(t[-1])} if times is None else {"times": t.tolist()}
        run = grid | {"seed": seed, "scale": scale, "precision": precision, "synthesis": method}
        if n_paths is not None:
            run["n_paths"] = n_paths
        if allow:
            run["allow_folds"] = True
        return PreparedRun(
            simulator=self,
            mesh=mesh,
            times=t,
            smap=smap,
            basis_rows=rows,
            frame=frame,
            process=process,
            x0=x0,
            start_coefficients=start,
            encodes_start=not lazy,
            seed=seed,
            config={**self.to_config(), "run": run},
            precision=precision,
            method=method,
        )

    def run(
        self,
        vertices: Any,
        faces: Any = None,
        *,
        steps: int | None = None,
        t_end: float = 1.0,
        times: np.ndarray | None = None,
        seed: int = 0,
        n_paths: int | None = None,
        first_path: int = 0,
        scale: str | float = "rms-radius",
        allow_folds: bool = False,
        precision: str = "float64",
        synthesis: str = "auto",
    ) -> Trajectory:
        """Simulate the mesh's stochastic evolution.

        Parameters
        ----------
        vertices : (V, 3) mesh vertices, or a :class:`~stochshape.mesh.Mesh`.
        faces : (F, 3) triangles (not with a :class:`~stochshape.mesh.Mesh`).
        steps : number of time steps on the even grid ``[0, t_end]`` (default 100).
        t_end : end time of the even grid.
        times : an explicit increasing grid ``(T+1,)`` instead of ``steps`` and ``t_end``.
        seed : non-negative integer; path ``i`` uses its own child seed, so it is the same
            in any batch (see :mod:`stochshape.random`).
        n_paths : number of independent paths; ``None`` for one path without the leading axis.
        first_path : index of the first path (to split one ensemble across jobs).
        scale : the unit of length: ``"rms-radius"`` (the mesh's own, the default) or a
            length in the mesh's units (see the module docstring).
        allow_folds : accept a map that folds triangles even where the run inverts it.
        precision : ``"float64"`` or ``"float32"`` synthesis (:mod:`stochshape.synthesis`).
        synthesis : ``"auto"``, ``"matrix"`` or ``"transform"`` (:mod:`stochshape.synthesis`);
            the config records the method used.
        """
        P = 1 if n_paths is None else int_parameter(n_paths, "n_paths", low=1)
        first = int_parameter(first_path, "first_path", low=0)
        n_frames = len(times) if times is not None else self._steps(steps) + 1
        self._require_paths(P, n_frames)
        mesh = Mesh.of(vertices, faces)
        if precision in PRECISIONS:  # the vertices' memory is made ready while the mesh is mapped
            prefetch((P, n_frames, 3, mesh.n_vertices), precision)
        prepared = self.prepare(
            mesh, steps=steps, t_end=t_end, times=times, seed=seed, scale=scale,
            allow_folds=allow_folds, precision=precision, synthesis=synthesis, n_paths=n_paths,
        )
        if first:
            prepared.config["run"]["first_path"] = first
        paths = prepared.paths(first, P)
        return prepared.trajectory(paths if n_paths is not None else paths[0], first_path=first)

    def _require_paths(self, n_paths: int, n_frames: int) -> None:
        """Refuse, before any work, coefficient paths that do not fit in memory."""
        require_memory(
            8.0 * n_paths * n_frames * self.basis.size * 3,
            f"the coefficients of {n_paths} path(s) of {n_frames} frames in {self.basis.size} coefficients",
            "take fewer steps, paths or coefficients",
        )

    @staticmethod
    def _steps(steps: int | None) -> int:
        return int_parameter(100 if steps is None else steps, "steps", low=1)

    def _grid(self, steps: int | None, t_end: float, times: np.ndarray | None) -> np.ndarray:
        if times is not None:
            if steps is not None:
                raise InvalidParameterError("give either times or steps (with t_end), not both")
            return as_times(times)
        n = self._steps(steps)
        self._require_paths(1, n + 1)
        end = real_parameter(t_end, "t_end", low=0.0, low_open=True)
        if not math.isfinite(end / n):
            raise InvalidParameterError(f"t_end / steps must be a finite step, got {end!r} / {n}")
        return np.linspace(0.0, end, n + 1)


def run_config(
    config: Mapping[str, Any] | str | os.PathLike,
    registry: Registry | None = None,
    *,
    allow_code: bool | Sequence[str] | None = None,
) -> Trajectory:
    """Build a simulator from a config and run it on the config's ``[run]`` shape.

    A config written with a run (its ``[record]``) warns when the mesh file or the
    versions changed since (:func:`stochshape.record.check_record`). ``allow_code`` as in
    :meth:`Simulator.from_config`: a received run's config runs no code unless allowed.
    """
    conf = load_config(config)
    sim = Simulator.from_config(conf, registry, allow_code=allow_code)
    run = conf["run"]
    mesh = load_shape(run["shape"], repair=run.get("repair", False))
    if "record" in conf:
        from .record import check_record

        check_record(conf["record"], mesh)
    traj = sim.run(mesh, **run_arguments(run))
    traj.config["run"] = {"shape": shape_record(run["shape"]), **traj.config["run"]}
    return traj


def run_arguments(run: Mapping[str, Any]) -> dict[str, Any]:
    """The keyword arguments of :meth:`Simulator.run` from a config's ``[run]`` table."""
    grid = {"times": run["times"]} if "times" in run else {"steps": run.get("steps"), "t_end": run.get("t_end", 1.0)}
    keys = ("seed", "n_paths", "first_path", "scale", "allow_folds", "precision", "synthesis")
    return grid | {k: run[k] for k in keys if k in run}
