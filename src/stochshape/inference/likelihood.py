"""Exact Gaussian log-likelihoods of coefficient paths, through each process's own law.

The model (:mod:`stochshape.law`): every coordinate of every coefficient ``k`` of every
path is an independent real Gaussian series whose covariance in time is
``a^2 lambda_k S_k(psi)``: the covariance's eigenvalue, the square of the process's
amplitude parameter (:attr:`Process.amplitude <stochshape.Process.amplitude>`, ``1``
without one) and a unit covariance in time that depends on the other process parameters
``psi`` only. The process computes the sufficient statistics of the paths for given
``psi`` (:meth:`Process.path_statistics <stochshape.Process.path_statistics>`: its own
fast form where it has one, else a dense Gaussian density from its
:meth:`~stochshape.Process.law`); this module only builds the process at ``psi`` and
combines the statistics with the eigenvalues. It never names a process: any registered
process with a law is fitted the same way.

What the likelihood conditions on: the time points the law fixes (a path's given start,
a pinned end point) are known, so the density is that of the other
observations; a process whose start is random (a stationary start) includes it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..basis import Basis
from ..covariance import Covariance
from ..errors import InputError, InvalidParameterError
from ..law import Estimable, PathStatistics
from ..process import Process, Reference
from ..registry import Registry
from ..validation import as_array, real_parameter
from .observations import Observations, as_observations

__all__ = [
    "ProcessModel",
    "component_config",
    "fittable_processes",
    "log_likelihood",
    "resolve_basis",
]


def component_config(value: Any, kind: str) -> dict[str, Any]:
    """A config table ``{"name": ..., **params}`` from a name, a mapping or a component instance."""
    if isinstance(value, str):
        return {"name": value}
    if isinstance(value, (Process, Covariance, Basis)):
        if value.kind != kind:
            raise InvalidParameterError(f"expected a {kind}, got {value.describe()}")
        return {"name": value.name, **value.get_params()}
    if isinstance(value, Mapping) and isinstance(value.get("name"), str):
        return dict(value)
    raise InvalidParameterError(
        f"the {kind} must be a name, a config table {{'name': ..., **params}} or a {kind} instance; got {value!r}"
    )


def resolve_basis(basis: Any, registry: Registry | None) -> Basis | None:
    """A :class:`~stochshape.Basis` from an instance, a config table, or ``None``."""
    if basis is None or isinstance(basis, Basis):
        return basis
    conf = component_config(basis, "basis")
    reg = registry if registry is not None else Registry()
    return reg.from_config("basis", conf)  # type: ignore[return-value]


def fittable_processes(registry: Registry) -> tuple[str, ...]:
    """The registered processes a fit can use with their defaults: a declared law, no required parameter."""
    names = []
    for name in registry.names("process"):
        cls = registry.get("process", name)
        if cls.has_law() and not cls.required_parameters():
            names.append(name)
    return tuple(names)


def _fit_encode(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    raise InputError(
        "a shape named by a mesh cannot be used by a fit, which sees coefficients only: give 'start', 'free', "
        "'sphere' or (K, 3) coefficients (encode a mesh with Simulator.encode(vertices, faces)[0] first)"
    )


class ProcessModel:
    """A registered process as a family of laws over its estimable parameters, on given paths.

    Parameters
    ----------
    config : the process config ``{"name": ..., **params}``; given values of estimable
        parameters are starting values, the others are the process's settings.
    registry : where the process class is looked up.
    obs : the observations (all coefficients of the basis).
    basis : the basis of the coefficients (shapes such as the unit sphere are encoded in it).
    select : indices of the coefficients in the likelihood (default all).
    cls : the process class, instead of looking ``config["name"]`` up (for an instance).

    Raises
    ------
    InvalidParameterError
        For a process that declares no law, or invalid parameters.
    """

    def __init__(
        self,
        config: Mapping[str, Any],
        registry: Registry,
        obs: Observations,
        basis: Basis | None,
        select: np.ndarray | None = None,
        *,
        cls: type[Process] | None = None,
    ) -> None:
        self.name = str(config["name"])
        self.cls = cls if cls is not None else registry.get("process", self.name)
        if not self.cls.has_law():
            fits = ", ".join(map(repr, fittable_processes(registry))) or "none"
            raise InvalidParameterError(
                f"process {self.name!r} has no likelihood here: it declares no Gaussian law (Process.law); "
                f"the registered processes with one are {fits}"
            )
        self.obs = obs
        self.select = np.arange(obs.size) if select is None else np.asarray(select)
        self._all = bool(self.select.size == obs.size and np.array_equal(self.select, np.arange(obs.size)))
        self.config = dict(config)
        if cls is None:
            self.base: Process = registry.from_config("process", self.config)
        else:
            self.base = cls(**{k: v for k, v in self.config.items() if k != "name"})
        self.params = self.base.get_params()
        identity = (lambda p: p)  # noqa: E731 - the identity map omega -> omega is the unit sphere
        self.reference = Reference(
            start=obs.paths[0, 0],
            sphere=(lambda: np.asarray(basis.project(identity), dtype=np.float64))
            if basis is not None
            else _no_sphere,
            encode=_fit_encode,
        )
        self.bound = self.base.bind(self.reference)
        self.parameters: tuple[Estimable, ...] = tuple(self.base.estimable(obs.times))
        self.amplitude: str | None = self.cls.amplitude
        declared = [p.name for p in self.parameters] + ([self.amplitude] if self.amplitude else [])
        unknown = [n for n in declared if n not in self.params]
        if unknown:
            raise InvalidParameterError(
                f"process {self.name!r} declares {unknown} estimable or as its amplitude, but its constructor has no "
                f"such parameter (it has {', '.join(self.params) or 'none'}): fix estimable() or amplitude"
            )
        self._full: dict[tuple, PathStatistics | None] = {}

    def process(self, values: Mapping[str, float]) -> Process | None:
        """The process with ``values`` of its estimable parameters and unit amplitude, bound; ``None`` if rejected."""
        params = {**self.params, **values}
        if self.amplitude is not None:
            params[self.amplitude] = 1.0
        try:
            return self.cls(**params).bind(self.reference)
        except InvalidParameterError:
            return None

    def full_statistics(self, values: Mapping[str, float]) -> PathStatistics | None:
        """Path statistics of every coefficient at ``values`` (cached for the last few values)."""
        key = tuple(sorted(values.items()))
        if key not in self._full:
            if len(self._full) > 256:
                self._full.clear()
            proc = self.process(values)
            stats = None
            if proc is not None:
                stats = proc.path_statistics(self.obs.paths, self.obs.times)
                if stats is None:
                    raise InvalidParameterError(f"{proc.describe()} returned no law: it has no likelihood here")
            self._full[key] = stats
        return self._full[key]

    def statistics(self, values: Mapping[str, float]) -> PathStatistics | None:
        """Path statistics of the selected coefficients at ``values``; ``None`` where the process rejects them."""
        stats = self.full_statistics(values)
        if stats is None or self._all:
            return stats
        return stats.select(self.select)

    def start_statistics(self) -> PathStatistics:
        """The statistics at the given or default values (how the likelihood is computed, what it counts)."""
        stats = self.statistics(self.start_values())
        if stats is None:
            raise InvalidParameterError(f"{self.base.describe()} rejects its own parameters")
        return stats

    def start_values(self) -> dict[str, float]:
        """The estimable parameters at their given or default values."""
        return {p.name: float(self.params[p.name]) for p in self.parameters}

    def increment_moments(self, values: Mapping[str, float], statistics: PathStatistics):
        """Unit second moments of the increments and their means under the fitted law.

        Returns
        -------
        variance : (T,) ``Var d_i`` per unit ``a^2 lambda_k``.
        lag_covariance : (T-1,) ``Cov(d_i, d_{i+1})`` per unit ``a^2 lambda_k``.
        mean : (P, T, K', 3) ``E d_i`` of the selected coefficients where it is not zero, else ``None``.
        """
        from ..law import increment_moments

        proc = self.process(values)
        S = proc.time_covariance(self.obs.times)
        var, lag = increment_moments(S)
        full = self.full_statistics(values)
        fitted = proc.profiled(full) if full is not None else proc
        K = self.obs.size
        means = np.stack([fitted.law(x[0], self.obs.times, np.zeros(K)).mean for x in self.obs.paths])
        d_mean = np.diff(means, axis=1)[:, :, self.select]
        scale = float(np.max(np.abs(self.obs.increments))) or 1.0
        return var, lag, (d_mean if np.max(np.abs(d_mean), initial=0.0) > 1e-14 * scale else None)


def _no_sphere() -> np.ndarray:
    raise InputError("the unit sphere's coefficients need the basis of the run: pass basis=...")


def log_likelihood(
    coefficients: np.ndarray,
    times: np.ndarray,
    *,
    process: str | Mapping[str, Any] | Process,
    covariance: str | Mapping[str, Any] | Covariance | None = None,
    basis: Basis | Mapping[str, Any] | None = None,
    eigenvalues: np.ndarray | None = None,
    registry: Registry | None = None,
) -> float:
    """The exact log-likelihood of coefficient paths at given parameters.

    Parameters
    ----------
    coefficients : (T+1, K, 3) or (P, T+1, K, 3) coefficient paths.
    times : (T+1,) strictly increasing observation times.
    process : any registered process with a Gaussian law, as a name, a config table
        (``{"name": ..., **params}``) or a process instance. Parameters left out take the
        process's defaults.
    covariance : the covariance (name, config table or instance), evaluated on ``basis``;
        or give ``eigenvalues`` instead.
    basis : the basis of the coefficients (instance or config table).
    eigenvalues : (K,) the covariance's eigenvalues, instead of ``covariance`` and ``basis``.
    registry : where components are looked up (a fresh :class:`~stochshape.Registry` by default).

    Returns
    -------
    float
        The log-density (natural log) of the observations the law does not fix (for a
        path with a given start: of ``x(t_1), ..., x(t_T)`` given ``x(t_0)``), for every
        path, coefficient and coordinate; ``-inf`` if a coefficient moves although its
        eigenvalue is zero. Coefficients that do not move and have eigenvalue zero are
        left out.

    Raises
    ------
    InputError
        For arrays that cannot be fitted (see :func:`~stochshape.inference.as_observations`).
    InvalidParameterError
        For a process without a law, or invalid parameters.
    """
    obs = as_observations(coefficients, times)
    reg = registry if registry is not None else Registry()
    conf = component_config(process, "process")
    b = resolve_basis(basis, reg)
    if eigenvalues is None:
        if covariance is None or b is None:
            raise InputError("give the covariance and the basis, or the eigenvalues")
        if isinstance(covariance, Covariance):
            cov_obj = covariance
        else:
            cov_obj = reg.from_config("covariance", component_config(covariance, "covariance"))
        lam = np.asarray(cov_obj.eigenvalues(b), dtype=np.float64)
    else:
        lam = as_array(eigenvalues, "eigenvalues", ndim=1)
    if lam.shape != (obs.size,):
        raise InputError(
            f"the covariance gives {lam.size} eigenvalues but the coefficients have K = {obs.size} rows; "
            "use the basis the coefficients were computed in"
        )
    model = ProcessModel(conf, reg, obs, b, cls=type(process) if isinstance(process, Process) else None)
    stats = model.statistics(model.start_values())
    if stats is None:
        raise InvalidParameterError(f"{model.base.describe()} rejects its own parameters")
    if stats.mean_parameters:
        raise InputError(
            f"{model.base.describe()} estimates {stats.mean_parameters} mean parameters per coefficient in closed "
            "form, which only fit() does; give the mean's coefficients to log_likelihood"
        )
    amp = 1.0
    if model.amplitude is not None:
        amp = real_parameter(model.params[model.amplitude], f"process.{model.amplitude}") ** 2
    scaled = amp * lam
    active = scaled > 0
    if np.any(obs.moving & ~active):
        return -math.inf
    return stats.log_likelihood(scaled, active)
