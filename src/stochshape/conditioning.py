"""Exact conditioning of a Gaussian run on shapes observed at given times.

Everything here is written against :meth:`Process.law <stochshape.Process.law>` alone: the
mean ``(T+1, K, 3)`` and the covariance in time ``(K, T+1, T+1)`` of each coefficient,
coefficients and coordinates independent. No process is named and no process formula is
repeated, so every process that declares its law (Brownian motion, Ornstein–Uhlenbeck,
fractional Brownian motion, bridges, and third-party ones) is conditioned the same way.

For coefficient ``k`` write ``C = covariance[k]``, ``I`` the grid indices of the
observations, ``y`` the observed coefficients and ``tau`` their noise standard deviations.
With ``S = C[I, I] + diag(tau^2)`` and the gain ``G = C[:, I] S^-1``:

* conditioned mean ``mean + G (y - mean[I])``;
* conditioned covariance ``C - G C[I, :]``;
* conditioned paths by Matheron's rule, ``X + G (y - X[I] - tau eps)`` for an
  unconditioned path ``X`` and standard normal ``eps``: exact samples of the conditioned
  law, at the cost of one unconditioned path and one small product per path.

Directions in which ``S`` vanishes (an exact observation where the process has no
variance: its start, a bridge's end, a coefficient with a zero eigenvalue) are kept only
if the observation agrees with the law there; otherwise the observation is refused as
conflicting (:class:`~stochshape.errors.InputError`).

Layers: :class:`Observation` (coefficients at a time), :class:`Conditioning` (a law and
observations: the conditioned law and the path update), :func:`simulate_conditioned`
(paths of a process), and :func:`run_conditioned` (a :class:`~stochshape.Simulator` run on a
mesh, conditioned on observed meshes, :class:`Condition`). See ``docs/conditioning.md``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError, InvalidParameterError
from .process import GaussianLaw, Process
from .random import path_generators
from .resources import require_memory

if TYPE_CHECKING:
    from .simulator import PreparedRun, Simulator, Trajectory

__all__ = [
    "Observation",
    "Condition",
    "ConditionedLaw",
    "Conditioning",
    "condition",
    "simulate_conditioned",
    "run_conditioned",
    "save_conditioned",
    "write_conditioned",
    "CONDITIONED",
]

#: The file beside a run's arrays holding its conditioned mean and pointwise variance.
CONDITIONED = "conditioned.npz"

#: Relative size below which an eigenvalue of ``S`` counts as zero (a direction the
#: observations pin exactly), and the relative mismatch at which such a pin conflicts.
_NULL_RTOL = 1e-10
_CONFLICT_RTOL = 1e-8


@dataclass(frozen=True)
class Observation:
    """Coefficients observed at one time of a run.

    Attributes
    ----------
    time : float
        A time of the run's grid.
    coefficients : (K, 3) array
        The observed coefficients, in the units of the process's paths.
    noise : float
        Standard deviation of the observation error of every coefficient and coordinate,
        in the same units; ``0`` for an exact observation.
    """

    time: float
    coefficients: np.ndarray
    noise: float = 0.0


@dataclass(frozen=True)
class ConditionedLaw:
    """The law of a run given its observations, on the run's grid.

    Attributes
    ----------
    times : (T+1,) the grid.
    mean : (T+1, K, 3) conditioned mean.
    covariance : (K, T+1, T+1) conditioned covariance in time of each coordinate of each
        coefficient (the same for the three coordinates).
    """

    times: np.ndarray
    mean: np.ndarray
    covariance: np.ndarray

    @property
    def variance(self) -> np.ndarray:
        """(T+1, K) the pointwise conditioned variance of each coordinate of each coefficient."""
        return np.ascontiguousarray(np.diagonal(self.covariance, axis1=1, axis2=2).T)


def _grid_index(times: np.ndarray, t: float) -> int:
    """Index of ``t`` in the grid ``times``, or a one-line refusal."""
    t0, t1 = float(times[0]), float(times[-1])
    span = t1 - t0
    atol = 1e-9 * max(span, abs(t1), 1e-300)
    if not math.isfinite(t) or t < t0 - atol or t > t1 + atol:
        raise InputError(
            f"observation time {t!r} is outside the run's times [{t0:g}, {t1:g}]; observe within the run or "
            "extend t_end"
        )
    i = int(np.argmin(np.abs(times - t)))
    if abs(float(times[i]) - t) > atol:
        raise InputError(
            f"observation time {t!r} is not a time of the run's grid (nearest {float(times[i])!r}); choose steps "
            "so that it is one, or give times= containing it"
        )
    return i


class Conditioning:
    """A Gaussian law on a grid and observations of it: the conditioned law and paths.

    Parameters
    ----------
    law : GaussianLaw
        The unconditioned law on ``times`` (:meth:`Process.law`).
    times : (T+1,) array
        The grid of the law.
    observations : sequence of Observation
        At distinct times of the grid; each ``(K, 3)``.

    Raises
    ------
    InputError
        A time outside the run or off its grid, two observations at one time, coefficients
        of the wrong shape or not finite, a negative noise, or exact observations that the
        law cannot meet (they conflict with it or with each other).
    """

    def __init__(self, law: GaussianLaw, times: Any, observations: Sequence[Observation]) -> None:
        t = np.asarray(times, dtype=np.float64)
        mean = np.asarray(law.mean, dtype=np.float64)
        cov = np.asarray(law.covariance, dtype=np.float64)
        T1, K = mean.shape[0], mean.shape[1]
        if t.shape != (T1,) or cov.shape != (K, T1, T1):
            raise InputError(
                f"the law has mean {mean.shape} and covariance {cov.shape} for {t.shape[0]} times; "
                "need (T+1, K, 3) and (K, T+1, T+1)"
            )
        obs = list(observations)
        if not obs:
            raise InputError("no observations to condition on; give at least one (shape, time)")
        index, values, noise = [], [], []
        for o in obs:
            if not isinstance(o, Observation):
                raise InputError(f"observations must be Observation objects, got {type(o).__name__}")
            i = _grid_index(t, float(o.time))
            if i in index:
                raise InputError(
                    f"two observations at t={float(t[i]):g}; keep one (or average them into one with noise)"
                )
            y = np.asarray(o.coefficients, dtype=np.float64)
            if y.shape != (K, 3) or not np.all(np.isfinite(y)):
                raise InputError(
                    f"the observation at t={float(t[i]):g} has coefficients of shape {y.shape}"
                    + ("" if y.shape != (K, 3) else " with non-finite values")
                    + f"; need finite ({K}, 3), encoded in the run's basis"
                )
            tau = float(o.noise)
            if not math.isfinite(tau) or tau < 0:
                raise InputError(f"the observation noise at t={float(t[i]):g} is {o.noise!r}; give a size >= 0")
            index.append(i)
            values.append(y)
            noise.append(tau)
        order = np.argsort(index)
        self.times = t
        self.prior = GaussianLaw(mean=mean, covariance=cov)
        self.index = np.asarray(index, dtype=np.intp)[order]
        self.values = np.stack([values[j] for j in order])  # (n, K, 3)
        self.noise = np.asarray(noise)[order]  # (n,)
        self._solve()

    # -- the gain --------------------------------------------------------------------------------

    def _solve(self) -> None:
        cov, idx = self.prior.covariance, self.index
        cross = cov[:, :, idx]  # (K, T+1, n)
        S = cross[:, idx, :].copy()  # (K, n, n)
        S[:, np.arange(idx.size), np.arange(idx.size)] += self.noise**2
        w, U = np.linalg.eigh(S)  # batched over K
        scale = max(float(np.max(np.diagonal(cov, axis1=1, axis2=2))), float(np.max(self.noise**2)), 1e-300)
        keep = w > _NULL_RTOL * scale
        residual = self.values - self.prior.mean[idx]  # (n, K, 3)
        r = residual.transpose(1, 0, 2)  # (K, n, 3)
        z = np.einsum("kij,kic->kjc", U, r)  # residual in the eigenbasis
        bad = (~keep)[:, :, None] & (np.abs(z) > _CONFLICT_RTOL * (1.0 + np.max(np.abs(self.values))))
        if np.any(bad):
            k, j, _ = (int(a[0]) for a in np.nonzero(bad))
            pinned = [float(self.times[i]) for i, u in zip(idx, U[k][:, j]) if abs(u) > 1e-6]
            when = ", ".join(f"{s:g}" for s in pinned)
            raise InputError(
                f"the exact observation(s) at t={when} conflict with the process, which has no freedom there in "
                f"coefficient {k} (the run's start, a bridge's end, a zero eigenvalue, or another exact "
                "observation); give them noise (MESH@TIME~NOISE) or observe the shape the process has there"
            )
        inv_w = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
        S_plus = np.einsum("kij,kj,klj->kil", U, inv_w, U)  # (K, n, n)
        self.gain = np.einsum("ktj,kjl->ktl", cross, S_plus)  # (K, T+1, n)
        self.exact = self.noise == 0.0

    # -- the conditioned law ---------------------------------------------------------------------

    @cached_property
    def law(self) -> ConditionedLaw:
        """The :class:`ConditionedLaw` on the grid."""
        prior, idx = self.prior, self.index
        resid = (self.values - prior.mean[idx]).transpose(1, 0, 2)  # (K, n, 3)
        mean = prior.mean + np.einsum("ktj,kjc->tkc", self.gain, resid)
        cov = prior.covariance - np.einsum("ktj,kjs->kts", self.gain, prior.covariance[:, idx, :])
        cov = 0.5 * (cov + cov.transpose(0, 2, 1))
        ex = idx[self.exact]
        mean[ex] = self.values[self.exact]  # exact observations are met exactly
        cov[:, ex, :] = 0.0
        cov[:, :, ex] = 0.0
        return ConditionedLaw(times=self.times, mean=mean, covariance=cov)

    # -- conditioned paths -----------------------------------------------------------------------

    @property
    def noise_count(self) -> int:
        """How many observations carry noise (each needs ``(K, 3)`` standard normal draws per path)."""
        return int(np.count_nonzero(~self.exact))

    def update(self, paths: np.ndarray, draws: np.ndarray | None = None) -> np.ndarray:
        """Matheron's rule: conditioned paths from unconditioned ones, in place.

        Parameters
        ----------
        paths : (P, T+1, K, 3) array
            Unconditioned paths of the law; overwritten with the conditioned paths.
        draws : (P, m, K, 3) array, optional
            Standard normal draws for the ``m`` = :attr:`noise_count` noisy observations
            (in time order); required when ``m > 0``.

        Returns
        -------
        The conditioned paths (the same array). Exact observations are met bit for bit.
        """
        P = paths.shape[0]
        target = np.broadcast_to(self.values, (P, *self.values.shape)).copy()  # (P, n, K, 3)
        if self.noise_count:
            if draws is None or draws.shape != (P, self.noise_count, *self.values.shape[1:]):
                raise InputError(
                    f"noisy observations need draws of shape {(P, self.noise_count, *self.values.shape[1:])}"
                )
            target[:, ~self.exact] -= self.noise[~self.exact][None, :, None, None] * draws
        target -= paths[:, self.index]
        paths += np.einsum("ktj,pjkc->ptkc", self.gain, target)
        paths[:, self.index[self.exact]] = self.values[self.exact]
        return paths


def _law(process: Process, x0: np.ndarray, times: np.ndarray, eigenvalues: np.ndarray) -> GaussianLaw:
    law = process.law(x0, times, eigenvalues)
    if law is None:
        raise InputError(
            f"{process.describe()} declares no Gaussian law, so it cannot be conditioned exactly; use a Gaussian "
            "process (brownian, ou, fbm, bridge) or run without conditions"
        )
    return law


def condition(
    process: Process, x0: Any, times: Any, eigenvalues: Any, observations: Sequence[Observation]
) -> Conditioning:
    """The :class:`Conditioning` of ``process`` started at ``x0`` on ``times`` by ``observations``.

    Parameters
    ----------
    process : Process
        A (bound) process whose :meth:`~stochshape.Process.law` is not ``None``.
    x0 : (K, 3) array
        Start coefficients.
    times : (T+1,) array
        Increasing grid.
    eigenvalues : (K,) array
        The covariance's eigenvalues.
    observations : sequence of Observation

    Raises
    ------
    InputError
        The process has no Gaussian law, or the observations are refused (:class:`Conditioning`).
    """
    lam, x, t = process.validate(x0, times, eigenvalues)
    require_memory(
        8.0 * 3 * lam.size * len(t) ** 2,
        f"the law in time of {lam.size} coefficients on {len(t)} times",
        "take fewer steps or coefficients",
    )
    return Conditioning(_law(process, x, t, lam), t, observations)


def simulate_conditioned(
    process: Process,
    x0: Any,
    times: Any,
    eigenvalues: Any,
    observations: Sequence[Observation] | Conditioning,
    rngs: Sequence[np.random.Generator],
) -> np.ndarray:
    """Exact conditioned paths ``(P, T+1, K, 3)``, path ``p`` drawn from ``rngs[p]`` alone.

    Each path is the process's unconditioned path from its generator, then the draws of the
    observation noise from the same generator, updated by Matheron's rule
    (:meth:`Conditioning.update`).
    """
    lam, x, t = process.validate(x0, times, eigenvalues)
    cond = observations if isinstance(observations, Conditioning) else condition(process, x, t, lam, observations)
    shape = process.noise_shape(t, lam.size)
    P = len(rngs)
    noise = np.empty((P, *shape))
    draws = np.empty((P, cond.noise_count, lam.size, 3))
    for p, rng in enumerate(rngs):
        noise[p] = rng.standard_normal(shape)
        if cond.noise_count:
            draws[p] = rng.standard_normal(draws.shape[1:])
    paths = process.drive(x, t, lam, noise)
    return cond.update(paths, draws if cond.noise_count else None)


# -- runs of a simulator on meshes ----------------------------------------------------------------


_SPEC = re.compile(r"^(?P<shape>.+)@(?P<time>[^@~]+?)(?:~(?P<noise>[^@~]+))?$")


@dataclass(frozen=True)
class Condition:
    """A shape observed at a time of a run: a mesh of the run's connectivity.

    Attributes
    ----------
    shape : str, Mesh or (V, 3) array
        A mesh file path or ``"builtin:NAME"``, a :class:`~stochshape.mesh.Mesh`, or the
        vertices ``(V, 3)`` of the run's mesh moved (same vertex order and faces).
    time : float
        A time of the run's grid.
    noise : float
        Standard deviation of the observation error of each coefficient and coordinate, in
        the mesh's length units (divided by the run's scale to act on the coefficients);
        ``0`` for an exact observation.
    """

    shape: Any
    time: float
    noise: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Condition:
        """From ``"MESH@TIME"`` or ``"MESH@TIME~NOISE"`` (the command line's ``--condition``)."""
        m = _SPEC.match(str(text).strip())
        try:
            if m is None:
                raise ValueError
            time = float(m["time"])
            noise = float(m["noise"]) if m["noise"] is not None else 0.0
        except ValueError:
            raise InvalidParameterError(
                f"--condition {text!r} is not MESH@TIME or MESH@TIME~NOISE; e.g. meshes/late.obj@0.5~0.01"
            ) from None
        return cls(m["shape"], time, noise)

    @classmethod
    def from_config(cls, table: Mapping[str, Any]) -> Condition:
        """From a config's ``[[condition]]`` table: ``shape``, ``time`` and optional ``noise``."""
        if not isinstance(table, Mapping) or "shape" not in table or "time" not in table:
            raise InvalidParameterError(
                f"a [[condition]] table needs shape and time (and optionally noise), got {table!r}"
            )
        extra = set(table) - {"shape", "time", "noise"}
        if extra:
            raise InvalidParameterError(
                f"a [[condition]] table takes shape, time and noise; unknown: {', '.join(sorted(extra))}"
            )
        try:
            return cls(table["shape"], float(table["time"]), float(table.get("noise", 0.0)))
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"a [[condition]] table's time and noise must be numbers, got {table!r}"
            ) from None

    def to_config(self) -> dict[str, Any]:
        """The ``[[condition]]`` table of this condition (a shape given as a path or name)."""
        shape = self.shape if isinstance(self.shape, str) else getattr(self.shape, "source", None) or "<array>"
        return {"shape": shape, "time": float(self.time), "noise": float(self.noise)}


def observations_of(prepared: PreparedRun, conditions: Sequence[Condition]) -> list[Observation]:
    """The :class:`Observation` of each condition in the coefficients of ``prepared``'s paths.

    An observed mesh must have the run's connectivity: it is encoded through the run's own
    map (the same vertex on the same point of the sphere), with the run's fold policy.
    """
    from .mesh import Mesh
    from .meshio import load_shape

    smap, mesh = prepared.map, prepared.mesh
    if smap.update != "additive":
        raise InputError(
            "the radial update rule encodes every mesh as the unit sphere, so observed shapes cannot condition it; "
            "use a parameterisation with the additive rule"
        )
    sim = prepared.simulator
    allow = bool(prepared.config["run"].get("allow_folds", False))
    sim.check_map(smap, inverted=True, allow_folds=allow)
    meshes, noises = [], []
    for c in conditions:
        if not isinstance(c, Condition):
            raise InputError(f"conditions must be Condition objects (or MESH@TIME strings), got {type(c).__name__}")
        if isinstance(c.shape, str):
            other = load_shape(c.shape)
        elif isinstance(c.shape, Mesh):
            other = c.shape
        else:
            arr = np.asarray(c.shape, dtype=np.float64)
            other = Mesh(arr, mesh.faces) if arr.shape == mesh.vertices.shape else None
        if other is None or other.n_vertices != mesh.n_vertices or not np.array_equal(other.faces, mesh.faces):
            what = f"vertices of shape {arr.shape}" if other is None else (
                f"{other.n_vertices} vertices and {len(other.faces)} faces")
            raise InputError(
                f"the observed shape at t={c.time:g} has {what}, not the run's connectivity ({mesh.n_vertices} "
                f"vertices, {len(mesh.faces)} faces); give the run's mesh with its vertices moved"
            )
        noise = float(c.noise)
        if not math.isfinite(noise) or noise < 0:
            raise InputError(f"the observation noise at t={c.time:g} is {c.noise!r}; give a size >= 0")
        meshes.append(other.vertices)
        noises.append(noise)
    # paths start at x0, the shape at its coefficients: observations move by the difference; a
    # run that did not encode its start (a state-independent process) encodes it with the others
    lazy = not prepared.encodes_start
    coefs = _encode_many(prepared, meshes + ([mesh.vertices] if lazy else []))
    shift = prepared.x0 - (coefs.pop() if lazy else prepared.start_coefficients())
    return [Observation(float(c.time), coef + shift, noise / prepared.frame.scale)
            for c, coef, noise in zip(conditions, coefs, noises)]


def _encode_many(prepared: PreparedRun, shapes: list[np.ndarray]) -> list[np.ndarray]:
    """Coefficients ``(K, 3)`` of several vertex sets through the run's map, with one Gram matrix.

    The least squares of :meth:`Simulator.encode` (:meth:`Simulator.least_squares
    <stochshape.simulator.Simulator.least_squares>`), in the run's frame; the meshes share
    the run's map and faces, so they share the normal equations' matrix.
    """
    from threadpoolctl import threadpool_limits

    if not shapes:
        return []
    values = np.concatenate([prepared.frame.to_shape(v) for v in shapes], axis=1)  # (V, 3 m)
    with threadpool_limits(1, user_api="blas"):  # small products: threads only wait for each other
        coef = prepared.simulator.least_squares(prepared.map, prepared.basis_rows, values)
    return [coef[:, 3 * i : 3 * i + 3] for i in range(len(shapes))]


def _as_conditions(conditions: Sequence[Condition | str | Mapping[str, Any]]) -> list[Condition]:
    out = []
    for c in conditions:
        if isinstance(c, str):
            out.append(Condition.parse(c))
        elif isinstance(c, Mapping):
            out.append(Condition.from_config(c))
        else:
            out.append(c)
    return out


def run_conditioned(
    simulator: Simulator,
    vertices: Any,
    faces: Any = None,
    *,
    conditions: Sequence[Condition | str | Mapping[str, Any]],
    n_paths: int | None = None,
    first_path: int = 0,
    **run: Any,
) -> Trajectory:
    """A run of ``simulator`` on a mesh, conditioned on shapes observed at times of the run.

    Parameters
    ----------
    simulator : Simulator
        Its process must declare a Gaussian law.
    vertices, faces : the start mesh, as for :meth:`Simulator.run`.
    conditions : sequence of Condition, ``"MESH@TIME[~NOISE]"`` strings or ``[[condition]]`` tables
    n_paths, first_path : as for :meth:`Simulator.run`.
    **run : the other keywords of :meth:`Simulator.run` (``steps``, ``t_end``, ``times``,
        ``seed``, ``scale``, ``allow_folds``, ``precision``, ``synthesis``).

    Returns
    -------
    Trajectory
        With the conditioned paths, and an attribute ``conditioned``: the
        :class:`ConditionedLaw` of the coefficient paths (in the paths' units, from the
        trajectory's ``origin``). Its config lists the conditions (``[[condition]]``).
        :func:`save_conditioned` writes it with the conditioned mean and pointwise variance.
    """
    from .simulator import NOISE_BLOCK, PATH_BLOCK
    from .validation import int_parameter

    conds = _as_conditions(conditions)
    P = 1 if n_paths is None else int_parameter(n_paths, "n_paths", low=1)
    first = int_parameter(first_path, "first_path", low=0)
    prepared = simulator.prepare(vertices, faces, n_paths=n_paths, **run)
    if first:
        prepared.config["run"]["first_path"] = first
    cond = condition(
        prepared.process, prepared.x0, prepared.times, simulator.eigenvalues, observations_of(prepared, conds)
    )
    K, T1 = simulator.basis.size, len(prepared.times)
    per_path = int(np.prod(prepared.process.noise_shape(prepared.times, K)))
    block = max(1, min(PATH_BLOCK, NOISE_BLOCK // max(per_path, 1)))
    paths = np.empty((P, T1, K, 3))
    for a in range(0, P, block):
        b = min(a + block, P)
        rngs = path_generators(prepared.seed, b - a, start=first + a)
        paths[a:b] = simulate_conditioned(
            prepared.process, prepared.x0, prepared.times, simulator.eigenvalues, cond, rngs
        )
    traj = prepared.trajectory(paths if n_paths is not None else paths[0], first_path=first)
    traj.config["condition"] = [c.to_config() for c in conds]
    traj.conditioned = cond.law  # type: ignore[attr-defined]
    return traj


def conditioned_summary(traj: Trajectory) -> dict[str, np.ndarray]:
    """The conditioned mean and pointwise spread of a :func:`run_conditioned` trajectory, at the vertices.

    Returns
    -------
    dict with ``times (T+1,)``, ``mean_coefficients (T+1, K, 3)`` (the paths' units),
    ``variance (T+1, K)``, ``mean_vertices (T+1, V, 3)`` (the mesh's units) and
    ``sd_vertices (T+1, V)``: the standard deviation of each coordinate of each vertex,
    ``scale * sqrt(sum_k e_k(omega_i)^2 var_k(t))``.
    """
    law: ConditionedLaw = traj.conditioned  # type: ignore[attr-defined]
    rows = traj.basis_rows if isinstance(traj.basis_rows, np.ndarray) else traj.basis_rows(0, traj.mesh.n_vertices)
    mean_v = traj.synthesis.frames(law.mean[None], traj.origin).transpose(0, 1, 3, 2)[0]
    gains = traj.map.gains(traj.mesh.vertices)
    unit = traj.frame.scale if gains is None else gains[None, :]
    sd = np.sqrt(np.maximum(law.variance @ (rows * rows), 0.0)) * unit
    return {
        "times": law.times,
        "mean_coefficients": law.mean,
        "variance": law.variance,
        "mean_vertices": np.asarray(mean_v, dtype=np.float64),
        "sd_vertices": sd,
    }


def save_conditioned(traj: Trajectory, folder: Any, *, overwrite: bool = False) -> None:
    """Write a :func:`run_conditioned` trajectory into a run folder, with ``conditioned.npz``.

    The folder is :meth:`Trajectory.save`'s, plus :data:`CONDITIONED` holding
    :func:`conditioned_summary`, committed together; ``stochshape.load(folder).conditioned``
    reads it back.
    """
    from .runfolder import RunFolder

    with RunFolder(folder, overwrite=overwrite) as out:
        write_conditioned(traj, out.path)


def write_conditioned(traj: Trajectory, path: Any) -> None:
    """Write the run and its ``conditioned.npz`` into the folder ``path`` (see :func:`save_conditioned`)."""
    from pathlib import Path

    from .atomic import save_npz

    traj.write(path)
    save_npz(Path(path) / CONDITIONED, **conditioned_summary(traj))

