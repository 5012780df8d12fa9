"""Exact Gaussian log-likelihoods of coefficient paths under ``brownian``, ``ou`` and ``fbm``.

The model (``docs/model.md``): every coordinate ``c`` of every coefficient ``k`` of every
path ``p`` is an independent real Gaussian process whose covariance is
``a * lambda_k * S(psi)``: the covariance's eigenvalue ``lambda_k``, an overall amplitude
``a`` (``1`` for Brownian motion and fBM, ``sigma^2`` for Ornstein–Uhlenbeck) and a
unit-variance time structure ``S`` that depends on the process parameters ``psi`` only
(``theta`` for OU, the Hurst index for fBM, nothing for Brownian motion). Every
likelihood here is therefore a sum over coefficients of

    -1/2 [ n log(2 pi a lambda_k) + log det S(psi) + q_k(psi) / (a lambda_k) ],

with ``n`` scalars per coefficient and ``q_k`` the quadratic form of its residuals in
``S^{-1}``, summed over paths and coordinates. A :class:`ProcessLikelihood` computes the
*unit statistics* ``(q_k, log det, n)`` for given ``psi``; the eigenvalues enter only
through the sum above, so the profile over a multiplicative scale is in closed form and
the time structure is computed once for every coefficient.

What the likelihood conditions on: the first value of each path, ``x(t_0)``, is taken as
known (every process here starts there exactly), so the density is that of
``x(t_1), ..., x(t_T)`` given ``x(t_0)``, ``n = 3 P T`` scalars per coefficient. The one
exception is the stationary Ornstein–Uhlenbeck process (``stationary=True``), whose start
is drawn from the stationary law: its density includes ``x(t_0)``, ``n = 3 P (T + 1)``.

* ``brownian``: independent increments ``N(0, lambda_k dt_i)`` on any grid.
* ``ou``: the exact Gaussian transition of ``dx = -theta (x - m) dt + sigma sqrt(lambda) dB``
  over each step of any grid (Uhlenbeck & Ornstein 1930; the form used for exact simulation
  by Gillespie 1996)::

      x_{i+1} - m = e^{-theta dt_i} (x_i - m) + eps_i,
      eps_i ~ N(0, sigma^2 lambda_k (1 - e^{-2 theta dt_i}) / (2 theta)),

  a Markov chain, so the likelihood is the product of the transition densities. The mean
  ``m`` is the path's start (``"start"``, the default), the unit sphere (``"sphere"``),
  given ``(K, 3)`` coefficients, or ``"free"``: one constant per coefficient and coordinate,
  shared by the paths and profiled out by generalised least squares (in closed form for
  each ``theta``).
* ``fbm``: increments on an even grid of step ``h`` are ``h^H sqrt(lambda_k)`` times
  fractional Gaussian noise, a stationary sequence with a Toeplitz covariance: its exact
  likelihood comes from one Durbin–Levinson recursion per ``H`` (:mod:`.toeplitz`),
  ``O(T^2)``, shared by every coefficient (they differ only by the factor ``lambda_k``),
  and one matrix product for the prediction errors of all series. On an uneven grid the
  dense covariance of the path, ``(tau_i^{2H} + tau_j^{2H} - |tau_i - tau_j|^{2H}) / 2``, is
  factored by Cholesky instead: ``O(T^3)`` per ``H``, refused above
  :data:`MAX_CHOLESKY_TIMES` time points.

References
----------
G. E. Uhlenbeck and L. S. Ornstein, "On the theory of the Brownian motion", Physical
Review 36, 823-841, 1930.
D. T. Gillespie, "Exact numerical simulation of the Ornstein-Uhlenbeck process and its
integral", Physical Review E 54(2), 2084-2091, 1996.
J. Beran, *Statistics for Long-Memory Processes*, Chapman & Hall, 1994 (exact Gaussian
likelihood of fractional Gaussian noise).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from ..basis import Basis
from ..covariance import Covariance
from ..errors import InputError, InvalidParameterError, NumericalError
from ..process import Process
from ..registry import Registry
from ..validation import as_array, bool_parameter, real_parameter
from .observations import Observations, as_observations
from .toeplitz import durbin_levinson

__all__ = [
    "ProcessParameter",
    "UnitStats",
    "ProcessLikelihood",
    "BrownianLikelihood",
    "OULikelihood",
    "FBMLikelihood",
    "LIKELIHOODS",
    "MAX_CHOLESKY_TIMES",
    "fgn_autocovariance",
    "log_likelihood",
    "component_config",
]

#: The largest number of time points for which the ``fbm`` likelihood on an uneven grid
#: (dense Cholesky, ``O(T^3)`` per evaluation) is computed.
MAX_CHOLESKY_TIMES = 2001


@dataclass(frozen=True)
class ProcessParameter:
    """A process parameter a fit can estimate.

    Attributes
    ----------
    name : the parameter's name in the process config (``"theta"``, ``"hurst"``).
    transform : ``"log"`` (positive) or ``"logit"`` (inside ``(lower, upper)``): the
        scale the optimiser and the finite-difference Hessian work on.
    lower, upper : the open search interval; an estimate at its edge is reported as on
        the boundary (no standard error).
    """

    name: str
    transform: str
    lower: float
    upper: float


@dataclass(frozen=True)
class UnitStats:
    """Sufficient statistics of the paths for unit eigenvalues and unit amplitude.

    Attributes
    ----------
    quad : (K,) ``q_k``: the residual quadratic forms ``r^T S^{-1} r`` of coefficient ``k``,
        summed over paths and coordinates.
    logdet : ``log det S`` summed over the ``3 P`` series of one coefficient (the same for
        every coefficient).
    count : scalar observations per coefficient (``3 P T``, or ``3 P (T + 1)`` with a
        stationary start).
    mean : (K, 3) generalised least-squares mean of the ``ou`` process with ``mean="free"``,
        else ``None``.
    mean_information : (K,) ``sum c_i^2 / w_i`` over the steps and paths of one series:
        ``Var(mean[k, c]) = a lambda_k / mean_information[k]`` given ``theta``; ``None``
        without a free mean.
    """

    quad: np.ndarray
    logdet: float
    count: int
    mean: np.ndarray | None = None
    mean_information: np.ndarray | None = None


def fgn_autocovariance(n: int, hurst: float) -> np.ndarray:
    """Autocovariance ``gamma(0), ..., gamma(n - 1)`` of unit-step fractional Gaussian noise, ``(n,)``.

    ``gamma(k) = (|k + 1|^{2H} - 2 |k|^{2H} + |k - 1|^{2H}) / 2``.
    """
    k = np.arange(n, dtype=np.float64)
    two_h = 2.0 * float(hurst)
    return 0.5 * ((k + 1.0) ** two_h - 2.0 * k**two_h + np.abs(k - 1.0) ** two_h)


class ProcessLikelihood(abc.ABC):
    """The exact likelihood of one process family on given observations.

    Parameters
    ----------
    obs : the observations.
    options : the process config's parameters other than the estimable ones (for ``ou``:
        ``mean`` and ``stationary``), as given.
    basis : the run's basis (``ou`` needs it for ``mean="sphere"``).
    """

    #: The process name in the registry.
    name: ClassVar[str] = ""
    #: Estimable parameters other than the amplitude.
    parameters: ClassVar[tuple[ProcessParameter, ...]] = ()
    #: The process parameter whose square multiplies every eigenvalue, if any.
    amplitude: ClassVar[str | None] = None
    #: Parameters of the process config that do not enter the likelihood.
    ignored: ClassVar[tuple[str, ...]] = ()

    def __init__(self, obs: Observations, options: Mapping[str, Any], basis: Basis | None) -> None:
        self.obs = obs

    @property
    def method(self) -> str:
        """How the likelihood is computed (for reports)."""
        return "exact"

    @property
    def mean_parameters(self) -> int:
        """Scalar mean parameters estimated per active coefficient (``3`` for a free OU mean)."""
        return 0

    @property
    def count(self) -> int:
        """Scalar observations per coefficient in the likelihood, ``3 P T``."""
        return 3 * self.obs.n_paths * self.obs.n_steps

    @abc.abstractmethod
    def stats(self, values: Mapping[str, float]) -> UnitStats:
        """Unit statistics for the process parameters ``values`` (one entry per :attr:`parameters`)."""

    @abc.abstractmethod
    def increment_moments(
        self, values: Mapping[str, float], stats: UnitStats
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Second moments of the increments ``d_i = x(t_{i+1}) - x(t_i)`` under the model.

        Returns
        -------
        variance : (T,) ``Var d_i`` per unit ``a lambda_k``.
        lag_covariance : (T-1,) ``Cov(d_i, d_{i+1})`` per unit ``a lambda_k``.
        mean : (P, T, K, 3) ``E d_i`` where it is not zero (an OU mean other than the start), else ``None``.
        """


class BrownianLikelihood(ProcessLikelihood):
    """Q-Wiener process: increments ``N(0, lambda_k dt_i)``, independent, on any grid."""

    name = "brownian"

    def __init__(self, obs, options, basis):
        super().__init__(obs, options, basis)
        d = obs.increments
        self._quad = np.einsum("ptkc,t->k", d * d, 1.0 / obs.steps)
        self._logdet = 3 * obs.n_paths * float(np.sum(np.log(obs.steps)))

    def stats(self, values):
        return UnitStats(quad=self._quad, logdet=self._logdet, count=3 * self.obs.n_paths * self.obs.n_steps)

    def increment_moments(self, values, stats):
        dt = self.obs.steps
        return dt.copy(), np.zeros(dt.size - 1), None


class OULikelihood(ProcessLikelihood):
    """Ornstein–Uhlenbeck process by its exact transition density, on any grid.

    Options: ``mean`` (``"start"``, ``"free"``, ``"sphere"`` or ``(K, 3)`` coefficients) and
    ``stationary`` (include the stationary density of ``x(t_0)``; needs a mean other than
    ``"start"``).
    """

    name = "ou"
    parameters = (ProcessParameter("theta", "log", 0.0, math.inf),)  # the search interval is set per data
    amplitude = "sigma"
    MEANS = ("start", "free", "sphere")

    def __init__(self, obs, options, basis):
        super().__init__(obs, options, basis)
        span = float(obs.times[-1] - obs.times[0])
        self.parameters = (ProcessParameter("theta", "log", 1e-6 / span, 1e4 / float(obs.steps.min())),)
        mean = options.get("mean", "start")
        self.stationary = bool_parameter(options.get("stationary", False), "process.stationary")
        K = obs.size
        if isinstance(mean, str):
            if mean not in self.MEANS:
                raise InputError(
                    f"process.mean={mean!r} cannot be used by a fit: give 'start', 'free', 'sphere' or (K, 3) "
                    "coefficients (encode a mesh with Simulator.encode(vertices, faces)[0] first)"
                )
            if mean == "sphere":
                if basis is None:
                    raise InputError("process.mean='sphere' needs the basis of the run: pass basis=...")
                self.mean_kind, self._mean = "given", np.asarray(basis.project(lambda p: p), dtype=np.float64)
            else:
                self.mean_kind, self._mean = mean, None
        else:
            self.mean_kind = "given"
            self._mean = as_array(mean, "process.mean", shape=(K, 3))
        if self.stationary and self.mean_kind == "start":
            raise InputError(
                "a stationary OU process does not start at its mean, so mean='start' is not observed in the "
                "paths: give mean='free' (estimated), 'sphere' or (K, 3) coefficients"
            )
        paths = obs.paths
        if self.mean_kind == "start":
            self._dev = paths - paths[:, :1]
        elif self.mean_kind == "given":
            self._dev = paths - self._mean

    @property
    def mean_parameters(self):
        return 3 if self.mean_kind == "free" else 0

    @property
    def count(self):
        return 3 * self.obs.n_paths * (self.obs.n_steps + (1 if self.stationary else 0))

    def _coefficients(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        dt = self.obs.steps
        a = np.exp(-theta * dt)
        w = -np.expm1(-2.0 * theta * dt) / (2.0 * theta)  # (1 - a^2) / (2 theta), accurate for small theta dt
        return a, w

    def stats(self, values):
        theta = float(values["theta"])
        a, w = self._coefficients(theta)
        P, T = self.obs.n_paths, self.obs.n_steps
        paths = self.obs.paths
        if self.mean_kind == "free":
            y = paths[:, 1:] - a[None, :, None, None] * paths[:, :-1]  # (P, T, K, 3)
            c = -np.expm1(-theta * self.obs.steps)  # 1 - a
            info = P * float(np.sum(c * c / w))
            num = np.einsum("ptkc,t->kc", y, c / w)
            if self.stationary:
                w0 = 0.5 / theta
                info += P / w0
                num += paths[:, 0].sum(axis=0) / w0
            m = num / info
            r = y - c[None, :, None, None] * m
            quad = np.einsum("ptkc,t->k", r * r, 1.0 / w)
            if self.stationary:
                r0 = paths[:, 0] - m
                quad += np.einsum("pkc->k", r0 * r0) / w0
            count = 3 * P * (T + (1 if self.stationary else 0))
            logdet = 3 * P * (float(np.sum(np.log(w))) + (math.log(0.5 / theta) if self.stationary else 0.0))
            return UnitStats(quad, logdet, count, mean=m, mean_information=np.full(self.obs.size, info))
        dev = self._dev
        r = dev[:, 1:] - a[None, :, None, None] * dev[:, :-1]
        quad = np.einsum("ptkc,t->k", r * r, 1.0 / w)
        logdet = 3 * P * float(np.sum(np.log(w)))
        count = 3 * P * T
        if self.stationary:
            w0 = 0.5 / theta
            quad = quad + np.einsum("pkc->k", dev[:, 0] ** 2) / w0
            logdet += 3 * P * math.log(w0)
            count += 3 * P
        return UnitStats(quad, logdet, count)

    def increment_moments(self, values, stats):
        theta = float(values["theta"])
        tau = self.obs.times - self.obs.times[0]
        if self.stationary:
            var = np.full(tau.size, 0.5 / theta)
        else:
            var = -np.expm1(-2.0 * theta * tau) / (2.0 * theta)  # Var x(t_i), per unit a lambda
        a, _ = self._coefficients(theta)  # Cov(x_i, x_j) = e^{-theta (t_j - t_i)} Var x_i for i <= j
        inc_var = var[1:] + var[:-1] - 2.0 * a * var[:-1]
        lag = a[1:] * var[1:-1] - var[1:-1] - a[:-1] * a[1:] * var[:-2] + a[:-1] * var[:-2]
        mean = None
        if self.mean_kind != "start" and not self.stationary:
            m = stats.mean if self.mean_kind == "free" else self._mean
            decay = np.exp(-theta * tau)
            mean = (self.obs.paths[:, :1] - m) * np.diff(decay)[None, :, None, None]  # (P, T, K, 3)
        return inc_var, lag, mean


class FBMLikelihood(ProcessLikelihood):
    """Fractional Brownian motion: Durbin–Levinson on an even grid, dense Cholesky otherwise."""

    name = "fbm"
    parameters = (ProcessParameter("hurst", "logit", 0.0, 1.0),)
    ignored = ("method",)
    #: The search interval of the Hurst index (an estimate at its edge is on the boundary).
    HURST_RANGE = (0.005, 0.995)

    def __init__(self, obs, options, basis):
        super().__init__(obs, options, basis)
        T = obs.n_steps
        if not obs.even and T + 1 > MAX_CHOLESKY_TIMES:
            raise InputError(
                f"the fbm likelihood on an uneven grid uses a dense Cholesky factor, O(T^3) per evaluation; "
                f"{T + 1} time points exceed the limit of {MAX_CHOLESKY_TIMES}: resample the frames to an even grid"
            )
        self.parameters = (ProcessParameter("hurst", "logit", *self.HURST_RANGE),)
        if obs.even:
            self._h = float((obs.times[-1] - obs.times[0]) / T)
            series = obs.increments  # (P, T, K, 3)
        else:
            series = obs.paths[:, 1:] - obs.paths[:, :1]  # values from the start
            self._tau = obs.times[1:] - obs.times[0]
        self._series = np.ascontiguousarray(series.transpose(1, 0, 2, 3).reshape(T, -1))  # (T, P K 3)

    @property
    def method(self):
        return "durbin-levinson" if self.obs.even else "cholesky"

    def stats(self, values):
        H = float(values["hurst"])
        P, T, K = self.obs.n_paths, self.obs.n_steps, self.obs.size
        if self.obs.even:
            factor = durbin_levinson(fgn_autocovariance(T, H))
            per_series = factor.quadratic_forms(self._series) / self._h ** (2.0 * H)
            logdet = factor.logdet + 2.0 * H * T * math.log(self._h)
        else:
            tau = self._tau
            two_h = 2.0 * H
            cov = 0.5 * (tau[:, None] ** two_h + tau[None, :] ** two_h - np.abs(tau[:, None] - tau[None, :]) ** two_h)
            try:
                chol = scipy.linalg.cholesky(cov, lower=True)
            except np.linalg.LinAlgError as exc:
                raise NumericalError(
                    f"the fBM covariance (H={H}) on this grid is not positive definite: {exc}"
                ) from None
            z = scipy.linalg.solve_triangular(chol, self._series, lower=True)
            per_series = np.einsum("ij,ij->j", z, z)
            logdet = 2.0 * float(np.sum(np.log(np.diag(chol))))
        quad = per_series.reshape(P, K, 3).sum(axis=(0, 2))
        return UnitStats(quad, 3 * P * logdet, 3 * P * T)

    def increment_moments(self, values, stats):
        two_h = 2.0 * float(values["hurst"])
        dt = self.obs.steps
        var = dt**two_h
        lag = 0.5 * ((dt[:-1] + dt[1:]) ** two_h - var[:-1] - var[1:])
        return var, lag, None


#: The processes with a likelihood here, by registry name.
LIKELIHOODS: dict[str, type[ProcessLikelihood]] = {
    cls.name: cls for cls in (BrownianLikelihood, OULikelihood, FBMLikelihood)
}


def likelihood_class(name: str) -> type[ProcessLikelihood]:
    """The likelihood of the process ``name``; raises :class:`InvalidParameterError` if there is none."""
    if name not in LIKELIHOODS:
        raise InvalidParameterError(
            f"process {name!r} has no likelihood here; the fits cover {', '.join(map(repr, LIKELIHOODS))}. "
            "An Ito diffusion or a bridge needs its own likelihood (not provided)"
        )
    return LIKELIHOODS[name]


def unit_loglik(stats: UnitStats, eigenvalues: np.ndarray, active: np.ndarray) -> float:
    """The log-likelihood from unit statistics and eigenvalues (amplitude included), over ``active`` coefficients.

    Returns ``-inf`` when an active coefficient has a non-positive eigenvalue.
    """
    lam = eigenvalues[active]
    if not np.all(lam > 0) or not np.all(np.isfinite(lam)):
        return -math.inf
    n = stats.count
    return -0.5 * float(
        n * lam.size * math.log(2.0 * math.pi)
        + n * np.sum(np.log(lam))
        + lam.size * stats.logdet
        + np.sum(stats.quad[active] / lam)
    )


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


def split_process_config(config: Mapping[str, Any], lik: type[ProcessLikelihood]) -> tuple[dict, dict]:
    """(numeric parameters, options) of a process config; unknown keys raise InvalidParameterError."""
    params = {k: v for k, v in config.items() if k != "name"}
    numeric = {p.name for p in lik.parameters} | ({lik.amplitude} if lik.amplitude else set())
    known = numeric | ({"mean", "stationary"} if lik is OULikelihood else set()) | set(lik.ignored)
    unknown = sorted(set(params) - known)
    if unknown:
        raise InvalidParameterError(
            f"process {lik.name!r} has no parameter {', '.join(map(repr, unknown))} a fit knows; "
            f"its parameters are: {', '.join(sorted(known)) or 'none'}"
        )
    return {k: params[k] for k in params if k in numeric}, {k: params[k] for k in params if k not in numeric}


def log_likelihood(
    coefficients: np.ndarray,
    times: np.ndarray,
    *,
    process: str | Mapping[str, Any] | Process = "brownian",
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
    process : ``"brownian"``, ``"ou"`` or ``"fbm"``, as a name, a config table
        (``{"name": "ou", "theta": 2.0, "sigma": 0.5, "mean": "start"}``; ``mean`` may also be
        ``"free"`` only in :func:`~stochshape.inference.fit`) or a process instance.
        Parameters left out take the process's defaults.
    covariance : the covariance (name, config table or instance), evaluated on ``basis``;
        or give ``eigenvalues`` instead.
    basis : the basis of the coefficients (instance or config table).
    eigenvalues : (K,) the covariance's eigenvalues, instead of ``covariance`` and ``basis``.
    registry : where components are looked up (a fresh :class:`~stochshape.Registry` by default).

    Returns
    -------
    float
        The log-density (natural log) of ``x(t_1), ..., x(t_T)`` given ``x(t_0)`` for every
        path, coefficient and coordinate (with ``stationary=True``: of ``x(t_0), ..., x(t_T)``);
        ``-inf`` if a coefficient moves although its eigenvalue is zero. Coefficients that do
        not move and have eigenvalue zero are left out.

    Raises
    ------
    InputError
        For arrays that cannot be fitted (see :func:`~stochshape.inference.as_observations`).
    InvalidParameterError
        For a process without a likelihood here, or invalid parameters.
    """
    obs = as_observations(coefficients, times)
    proc = component_config(process, "process")
    lik_cls = likelihood_class(proc["name"])
    reg = registry
    if isinstance(process, Process):
        proc_obj = process
    else:
        reg = reg if reg is not None else Registry()
        proc_obj = reg.from_config("process", proc)
        proc = {"name": proc_obj.name, **proc_obj.get_params()}
    numeric, options = split_process_config(proc, lik_cls)
    b = resolve_basis(basis, reg)
    if eigenvalues is None:
        if covariance is None or b is None:
            raise InputError("give the covariance and the basis, or the eigenvalues")
        if isinstance(covariance, Covariance):
            cov_obj = covariance
        else:
            reg = reg if reg is not None else Registry()
            cov_obj = reg.from_config("covariance", component_config(covariance, "covariance"))
        lam = np.asarray(cov_obj.eigenvalues(b), dtype=np.float64)
    else:
        lam = as_array(eigenvalues, "eigenvalues", ndim=1)
    if lam.shape != (obs.size,):
        raise InputError(
            f"the covariance gives {lam.size} eigenvalues but the coefficients have K = {obs.size} rows; "
            "use the basis the coefficients were computed in"
        )
    lik = lik_cls(obs, options, b)
    if lik.mean_parameters:
        raise InputError("process.mean='free' is estimated by fit(); give the mean's coefficients to log_likelihood")
    values = {p.name: float(numeric.get(p.name, getattr(proc_obj, p.name))) for p in lik.parameters}
    amp = 1.0
    if lik.amplitude is not None:
        amp = (
            real_parameter(numeric.get(lik.amplitude, getattr(proc_obj, lik.amplitude)), f"process.{lik.amplitude}")
            ** 2
        )
    scaled = amp * lam
    active = scaled > 0
    if np.any(obs.moving & ~active):
        return -math.inf
    return unit_loglik(lik.stats(values), scaled, active)
