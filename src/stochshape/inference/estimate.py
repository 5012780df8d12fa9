"""Maximum-likelihood fits of any process with a Gaussian law to coefficient paths, and model choice.

How a fit works (``docs/fitting.md`` has the assumptions):

1. The covariance of every scalar series is ``a * g_k * S(psi)`` (:mod:`.likelihood`), with
   ``g_k`` the eigenvalues of the covariance family at its shape parameters (a decay
   exponent), ``S(psi)`` the process's unit covariance in time at its estimable
   parameters ``psi`` (:meth:`Process.estimable <stochshape.Process.estimable>`) and ``a``
   one multiplicative **amplitude**. Given everything else, the MLE of ``a`` is
   closed-form, ``a = sum_k q_k / g_k / n``, so the optimiser only sees the *profile*
   likelihood of the remaining parameters (the process's estimable parameters and the
   decay exponent). A mean that the process's statistics estimate in closed form is
   profiled too.
2. The profile is minimised by Nelder–Mead on transformed parameters (each estimable
   parameter on the scale it declares: ``log``, ``logit`` or as is), started from the
   best point of a coarse grid over each process parameter, then polished by Newton
   steps on the full likelihood.
3. Standard errors come from the **observed information** (Efron & Hinkley 1978): the
   Hessian of the negative log-likelihood at the optimum over all estimated parameters
   (the amplitude included), by central finite differences on the transformed scale with
   steps of a tenth of a standard error (a first pass at fixed steps sets them), then the
   delta method back to the reported parameters. A profiled mean enters through the
   profile: the curvature of a profile likelihood at its maximum equals the inverse of the
   corresponding block of the full inverse information, so these standard errors account
   for it.
4. ``aic = 2 k - 2 loglik`` (Akaike 1974) and ``bic = k log(n) - 2 loglik`` (Schwarz 1978),
   with ``k`` the number of estimated scalars and ``n`` the number of scalar observations
   in the likelihood (:attr:`FitResult.n_obs`).

Identifiability. The likelihood depends on the eigenvalues and the process's amplitude
parameter (:attr:`Process.amplitude <stochshape.Process.amplitude>`, a noise scale
``sigma``) only through their product: ``sigma^2 * lambda_k = sigma^2 * scale * g_k``. A
fit estimates **one** amplitude: ``"covariance.scale"`` when the covariance has a linear
``scale`` that is not fixed (the process's amplitude is then *held* at the value in the
process config, its default otherwise, and listed in :attr:`FitResult.fixed`; the product
is ``sigma_held^2 * covariance.scale``); otherwise ``"process.<amplitude>"`` (when
``covariance.scale`` is fixed or the family has none). Without a process amplitude,
``covariance.scale`` is in units of squared coefficient per unit of the process's time
structure ``S`` (per unit time when ``S`` grows like time, per unit time to the power
``2H`` when it grows like ``t^{2H}``), so rates refer to the units of ``times``.

References
----------
H. Akaike, "A new look at the statistical model identification", IEEE Trans. Automatic
Control 19(6), 716-723, 1974.
G. Schwarz, "Estimating the dimension of a model", Annals of Statistics 6(2), 461-464, 1978.
B. Efron and D. V. Hinkley, "Assessing the accuracy of the maximum likelihood estimator:
observed versus expected Fisher information", Biometrika 65(3), 457-483, 1978.
S. G. Self and K.-Y. Liang, "Asymptotic properties of maximum likelihood estimators and
likelihood ratio tests under nonstandard conditions", JASA 82(398), 605-610, 1987 (a
parameter on the boundary of its range).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..basis import Basis
from ..component import _plain
from ..errors import InputError, InvalidParameterError, NumericalError
from ..law import PathStatistics
from ..registry import Registry
from ..validation import real_parameter
from .likelihood import ProcessModel, component_config, fittable_processes, resolve_basis
from .observations import Observations, as_observations
from .parameters import CovarianceFamily, FreeParameter, from_natural, natural_slope, to_natural

__all__ = ["FitResult", "ModelComparison", "fit", "compare_models"]

#: Grid points of the first search over a process parameter.
GRID_POINTS = 11


@dataclass(frozen=True)
class FitResult:
    """A maximum-likelihood fit.

    Attributes
    ----------
    process, covariance : the fitted families' names.
    params : ``{key: estimate}`` of the estimated scalar parameters only, keyed like config
        entries (``"process.<estimable parameter>"``, ``"covariance.alpha"``,
        ``"covariance.scale"``, ...).
    stderr : ``{key: standard error}`` for the same keys, from the observed information
        (``nan`` for a parameter on the boundary of its search range, see :attr:`notes`).
    vcov : (p, p) asymptotic covariance of the estimates in ``params`` order.
    loglik : the maximised log-likelihood (natural log).
    aic, bic : ``2 k - 2 loglik`` and ``k log(n_obs) - 2 loglik``.
    n_obs : scalar observations in the likelihood: ``3 P T`` per coefficient (paths x
        steps x coordinates; ``3 P (T + 1)`` for a stationary start), over the
        coefficients with a non-zero eigenvalue.
    n_params : ``k``, estimated scalars: ``len(params)`` plus ``3`` per coefficient for a
        profiled mean (:attr:`PathStatistics.mean_parameters <stochshape.law.PathStatistics.mean_parameters>`).
    fixed : parameters held at a value: given in ``fixed``, held for identifiability
        (``"process.sigma"`` when ``covariance.scale`` is estimated), or not estimated.
    mean, mean_stderr : (K, 3) a mean the process's statistics profile (a free mean) and its
        standard errors given the other parameters, else ``None``.
    config : ``{"process": {...}, "covariance": {...}}`` tables that rebuild the fitted model.
    converged : whether the optimiser and the Newton polish met their tolerances.
    notes : what a reader of the numbers must know (identifiability, boundaries).
    diagnostics : per level: ``level``, ``frequency``, ``count`` (coefficients),
        ``empirical`` and ``fitted`` mean of ``(x(t_{i+1}) - x(t_i))^2 / dt_i``; and
        ``lag1_empirical``, ``lag1_fitted``: the lag-1 correlation of the increments, pooled
        over coefficients weighted by ``1 / (a lambda_k)`` (what separates the processes:
        0 for independent increments, negative for mean reversion, positive for persistence).
    method : how the likelihood was computed (``"exact"``, ``"durbin-levinson"``, ``"cholesky"``).
    """

    process: str
    covariance: str
    params: dict[str, float]
    stderr: dict[str, float]
    vcov: np.ndarray
    loglik: float
    aic: float
    bic: float
    n_obs: int
    n_params: int
    fixed: dict[str, Any] = field(default_factory=dict)
    mean: np.ndarray | None = None
    mean_stderr: np.ndarray | None = None
    config: dict[str, Any] = field(default_factory=dict)
    converged: bool = True
    notes: tuple[str, ...] = ()
    diagnostics: dict[str, list] = field(default_factory=dict)
    method: str = "exact"

    def confint(self, level: float = 0.95) -> dict[str, tuple[float, float]]:
        """Wald intervals ``estimate -/+ z * stderr`` on the reported scale, ``{key: (low, high)}``."""
        from scipy.stats import norm

        z = float(
            norm.ppf(0.5 + 0.5 * real_parameter(level, "level", low=0.0, high=1.0, low_open=True, high_open=True))
        )
        return {k: (v - z * self.stderr[k], v + z * self.stderr[k]) for k, v in self.params.items()}

    def as_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict: the attributes, arrays as nested lists, ``nan`` as ``None``."""
        out = {
            "process": self.process,
            "covariance": self.covariance,
            "params": self.params,
            "stderr": self.stderr,
            "vcov": self.vcov,
            "loglik": self.loglik,
            "aic": self.aic,
            "bic": self.bic,
            "n_obs": self.n_obs,
            "n_params": self.n_params,
            "fixed": self.fixed,
            "config": self.config,
            "converged": self.converged,
            "method": self.method,
            "notes": list(self.notes),
            "diagnostics": self.diagnostics,
        }
        if self.mean is not None:
            out["mean"] = self.mean
            out["mean_stderr"] = self.mean_stderr
        return _json_ready(out)

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`as_dict` as JSON text (strict JSON: ``nan`` becomes ``null``)."""
        return json.dumps(self.as_dict(), indent=indent, allow_nan=False)


@dataclass(frozen=True)
class ModelComparison:
    """Several models fitted to the same data, with AIC and BIC.

    Attributes
    ----------
    results : ``{label: FitResult}`` in the order fitted.
    best_aic, best_bic : the labels with the smallest AIC and BIC.
    """

    results: dict[str, FitResult]
    best_aic: str
    best_bic: str

    def table(self) -> list[dict[str, Any]]:
        """One row per model: label, process, k, loglik, aic, bic, delta_aic, delta_bic, aic_weight."""
        aic = np.array([r.aic for r in self.results.values()])
        bic = np.array([r.bic for r in self.results.values()])
        d_aic = aic - aic.min()
        weights = np.exp(-0.5 * d_aic)
        weights /= weights.sum()
        return [
            {
                "model": label,
                "process": r.process,
                "k": r.n_params,
                "n_obs": r.n_obs,
                "loglik": r.loglik,
                "aic": r.aic,
                "bic": r.bic,
                "delta_aic": float(d_aic[i]),
                "delta_bic": float(bic[i] - bic.min()),
                "aic_weight": float(weights[i]),
            }
            for i, (label, r) in enumerate(self.results.items())
        ]

    def to_markdown(self) -> str:
        """The table as Markdown, with the best model by each criterion marked."""
        lines = [
            "| model | k | log-likelihood | AIC | ΔAIC | BIC | ΔBIC | Akaike weight |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for row in self.table():
            mark = (" (best AIC)" if row["model"] == self.best_aic else "") + (
                " (best BIC)" if row["model"] == self.best_bic else ""
            )
            lines.append(
                f"| {row['model']}{mark} | {row['k']} | {row['loglik']:.2f} | {row['aic']:.2f} "
                f"| {row['delta_aic']:.2f} | {row['bic']:.2f} | {row['delta_bic']:.2f} | {row['aic_weight']:.3f} |"
            )
        n = next(iter(self.results.values())).n_obs
        lines.append("")
        lines.append(f"n = {n} scalar observations in each likelihood.")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        return _json_ready(
            {
                "best_aic": self.best_aic,
                "best_bic": self.best_bic,
                "table": self.table(),
                "results": {k: r.as_dict() for k, r in self.results.items()},
            }
        )

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.as_dict(), indent=indent, allow_nan=False)


# -- the objective ---------------------------------------------------------------------------


class _Objective:
    """Negative log-likelihoods of one model on one data set, profiled and full."""

    def __init__(
        self,
        model: ProcessModel,
        family: CovarianceFamily,
        free: list[FreeParameter],
        amp_key: str | None,
        held_factor: float,
        constant: Mapping[str, float],
    ) -> None:
        self.model, self.family, self.free = model, family, free
        self.constant = dict(constant)  # fixed process parameters, in every evaluation
        self.amp_key = amp_key
        self.held_factor = held_factor
        self._eig: dict[tuple, np.ndarray | None] = {}
        self.active = family.start_eigenvalues > 0

    def natural(self, v: np.ndarray) -> dict[str, float]:
        """Natural values of the free parameters at ``v``, with the fixed process parameters."""
        return {**self.constant, **{p.key: to_natural(p, float(x)) for p, x in zip(self.free, v)}}

    def parts(self, values: Mapping[str, float]) -> tuple[PathStatistics | None, np.ndarray | None]:
        """The path statistics and the (held-scaled) eigenvalues at ``values``; ``None`` where invalid."""
        pv = {k.split(".", 1)[1]: x for k, x in values.items() if k.startswith("process.")}
        cv = {k.split(".", 1)[1]: x for k, x in values.items() if k.startswith("covariance.")}
        ckey = tuple(sorted(cv.items()))
        if ckey not in self._eig:
            if len(self._eig) > 256:
                self._eig.clear()
            g = self.family.eigenvalues(cv, unit_scale=self.amp_key == "covariance.scale")
            if g is not None:
                g = g * self.held_factor
                if not np.array_equal(g > 0, self.active):
                    g = None  # the set of coefficients in the likelihood must not change
            self._eig[ckey] = g
        return self.model.statistics(pv), self._eig[ckey]

    def amplitude_hat(self, stats: PathStatistics, g: np.ndarray) -> float:
        a = self.active
        return float(np.sum(stats.quad[a] / g[a]) / (stats.count * np.count_nonzero(a)))

    def profile(self, v: np.ndarray) -> float:
        """Negative log-likelihood with the amplitude at its closed-form MLE."""
        try:
            values = self.natural(v)
        except (OverflowError, ValueError, ZeroDivisionError):
            return math.inf
        stats, g = self.parts(values)
        if g is None or stats is None:
            return math.inf
        if self.amp_key is None:
            return _finite(-stats.log_likelihood(g, self.active))
        amp = self.amplitude_hat(stats, g)
        if not (amp > 0 and math.isfinite(amp)):
            return math.inf
        return _finite(-stats.log_likelihood(amp * g, self.active))

    def full(self, u: np.ndarray) -> float:
        """Negative log-likelihood at ``u = (log amplitude, v)`` (or ``v`` without an amplitude)."""
        if self.amp_key is None:
            return self.profile(u)
        try:
            values = self.natural(u[1:])
            amp = math.exp(float(u[0]))
        except (OverflowError, ValueError, ZeroDivisionError):
            return math.inf
        stats, g = self.parts(values)
        if g is None or stats is None:
            return math.inf
        return _finite(-stats.log_likelihood(amp * g, self.active))


def _finite(value: float) -> float:
    """``value``, with NaN (a failed evaluation) as ``+inf`` so the optimiser moves away."""
    return value if not math.isnan(value) else math.inf


# -- numerical helpers -----------------------------------------------------------------------


def _hessian(f, u: np.ndarray, steps: np.ndarray, diagonal_only: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """Central finite-difference gradient and Hessian of ``f`` at ``u``; also ``f(u)``.

    ``diagonal_only`` leaves the off-diagonal entries zero (``2 p + 1`` evaluations instead of
    ``2 p^2 + 1``).
    """
    p = u.size
    f0 = f(u)
    grad = np.zeros(p)
    hess = np.zeros((p, p))
    for i in range(p):
        e = np.zeros(p)
        e[i] = steps[i]
        plus, minus = f(u + e), f(u - e)
        grad[i] = (plus - minus) / (2 * steps[i])
        hess[i, i] = (plus - 2 * f0 + minus) / steps[i] ** 2
    if not diagonal_only:
        for i in range(p):
            for j in range(i):
                ei = np.zeros(p)
                ej = np.zeros(p)
                ei[i], ej[j] = steps[i], steps[j]
                val = (f(u + ei + ej) - f(u + ei - ej) - f(u - ei + ej) + f(u - ei - ej)) / (4 * steps[i] * steps[j])
                hess[i, j] = hess[j, i] = val
    return grad, hess, f0


def _information(f, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Gradient and Hessian by central differences with steps of a tenth of a standard error.

    A first, diagonal pass with steps ``1e-4 (1 + |u|)`` estimates the curvature of each
    coordinate; the steps are then set to ``0.1 / sqrt(H_ii)`` (a tenth of the marginal
    standard error on the transformed scale), where the truncation error of the
    differences is about ``1e-3`` relative and rounding is negligible.
    """
    steps = 1e-4 * (1.0 + np.abs(u))
    _, hess, _ = _hessian(f, u, steps, diagonal_only=True)
    diag = np.diag(hess)
    if np.all(np.isfinite(diag)) and np.all(diag > 0):
        steps = np.clip(0.1 / np.sqrt(diag), 1e-7 * (1.0 + np.abs(u)), 0.1)
    return _hessian(f, u, steps)


def _polish(f, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton steps on ``f`` from ``w`` while they help; the point, its gradient and Hessian."""
    grad, hess, f0 = _information(f, w)
    for _ in range(3):
        if not np.all(np.isfinite(hess)):
            break
        try:
            step = -np.linalg.solve(hess, grad)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(step)) or not float(grad @ -step) > 1e-6:
            break  # within a thousandth of a standard error of the maximum
        trial = w + step
        if not f(trial) < f0:
            break
        w = trial
        grad, hess, f0 = _information(f, w)
    return w, grad, hess


def _optimise(
    obj: _Objective, v0: np.ndarray, bounds: list[tuple[float | None, float | None]]
) -> tuple[np.ndarray, bool]:
    from scipy.optimize import minimize

    p = v0.size
    simplex = np.vstack([v0] + [v0 + 0.5 * np.eye(p)[i] for i in range(p)])
    for i, (lo, hi) in enumerate(bounds):
        lo_ = -np.inf if lo is None else lo
        hi_ = np.inf if hi is None else hi
        simplex[:, i] = np.clip(simplex[:, i], lo_, hi_)
        if simplex[i + 1, i] == simplex[0, i]:
            simplex[i + 1, i] = simplex[0, i] - 0.5
    res = minimize(
        obj.profile,
        v0,
        method="Nelder-Mead",
        bounds=bounds if any(b != (None, None) for b in bounds) else None,
        options={"xatol": 1e-5, "fatol": 1e-7, "maxiter": 4000 * p, "maxfev": 8000 * p, "initial_simplex": simplex},
    )
    return np.asarray(res.x, dtype=np.float64), bool(res.success)


# -- fitting ---------------------------------------------------------------------------------


def fit(
    coefficients: np.ndarray,
    times: np.ndarray,
    *,
    process: str | Mapping[str, Any],
    covariance: str | Mapping[str, Any] = "power-law",
    basis: Basis | Mapping[str, Any],
    fixed: Mapping[str, Any] | None = None,
    estimate: Sequence[str] | None = None,
    select: np.ndarray | Sequence[int] | None = None,
    registry: Registry | None = None,
) -> FitResult:
    """Fit a process and a covariance family to coefficient paths by maximum likelihood.

    Parameters
    ----------
    coefficients : (T+1, K, 3) one path or (P, T+1, K, 3) independent paths on one grid
        (``Simulator.run(...).coefficients``, or :func:`~stochshape.inference.encode_sequence`).
    times : (T+1,) strictly increasing observation times; rates are per unit of these.
        The grids a process's likelihood accepts, and its cost, are the process's own
        (``docs/processes.md``).
    process : any registered process with a Gaussian law (:meth:`~stochshape.Process.law`),
        as a name or a config table ``{"name": ..., **params}``: given values of its
        estimable parameters (:meth:`~stochshape.Process.estimable`) start the search (or
        are the values of fixed ones); its other parameters are settings of the law
        (such as a mean the process relaxes to, ``"free"`` for one the fit estimates).
    covariance : a registered covariance family, as a name or a config table
        (``{"name": "power-law", "alpha": 3.0}``); its eigenvalues are computed on ``basis``
        for each candidate parameter value, so any registered family works. Estimated by
        default: a linear ``scale`` (closed form) and the family's shape parameters
        (:data:`~stochshape.inference.parameters.DEFAULT_FREE`).
    basis : the basis of the coefficients (instance, or config table built with ``registry``).
    fixed : ``{"process.<name>": value, "covariance.<name>": value}``: held at these values.
    estimate : covariance parameter names to estimate instead of the default set
        (e.g. ``["alpha"]``; a linear ``scale`` is estimated unless fixed).
    select : the basis elements to fit, a boolean mask ``(K,)`` or indices (default: all);
        e.g. ``basis.levels >= 1`` leaves out degree 0 (the translation of the shape),
        whose dynamics often differ. The coefficients keep all ``K`` rows.
    registry : where components are looked up (a fresh :class:`~stochshape.Registry` by default).

    Returns
    -------
    FitResult
        Estimates, standard errors, ``loglik``, ``aic``, ``bic``, ``n_obs``; see its docstring.

    Raises
    ------
    InputError
        Data that cannot be fitted: NaN or infinite values, shapes that do not match each
        other or the basis, fewer than three times, non-increasing times, constant paths,
        a coefficient that moves although the covariance gives it eigenvalue zero, fewer
        observations than parameters.
    InvalidParameterError
        A process that declares no Gaussian law, unknown or invalid parameters or
        ``fixed`` keys.
    NumericalError
        When the observed information is singular at an interior optimum (parameters not
        separately identifiable from these data; the message names them) or the optimiser
        does not reach a finite likelihood.
    """
    reg = registry if registry is not None else Registry()
    setup = _set_up(coefficients, times, process, covariance, basis, fixed, estimate, select, reg)
    obj = _Objective(setup.model, setup.family, setup.free, setup.amp_key, setup.held_factor, setup.constant)
    v_hat, converged = _search(obj, setup)
    u_hat, all_free = _with_amplitude(obj, setup, v_hat)
    on_boundary = _boundary_estimates(setup, v_hat)
    u_hat, cov_u, polished = _observed_information(obj, u_hat, all_free, on_boundary, setup.notes)
    return _result(obj, setup, u_hat, cov_u, all_free, converged and polished)


@dataclass
class _Setup:
    """What a fit estimates and holds, decided before the search.

    ``free`` lists the process's free parameters, then the covariance's (the amplitude,
    profiled, is not among them); ``constant`` holds the fixed process parameters as
    ``{"process.<name>": value}``; ``held`` every parameter reported as held.
    """

    obs: Observations
    basis: Basis
    index: np.ndarray
    model: ProcessModel
    family: CovarianceFamily
    free: list[FreeParameter]
    constant: dict[str, float]
    amp_key: str | None
    held_factor: float
    held: dict[str, Any]
    notes: list[str]
    n_active: int
    n_params: int
    n_obs: int


def _set_up(coefficients, times, process, covariance, basis, fixed, estimate, select, reg: Registry) -> _Setup:
    """Check the data, build the model and decide what is free, held and profiled."""
    obs, b, idx = _data(coefficients, times, basis, select, reg)
    proc_conf = component_config(process, "process")
    cls = reg.get("process", proc_conf["name"])  # an unknown name lists the registered ones
    fixed_proc, fixed_cov = _split_fixed(dict(fixed or {}), cls)
    model = ProcessModel({**proc_conf, **fixed_proc}, reg, obs, b, idx)
    family = CovarianceFamily(component_config(covariance, "covariance"), b, reg, fixed_cov, estimate, idx)
    active = _active_coefficients(obs, family, idx, b)
    notes: list[str] = []
    held: dict[str, Any] = {}
    free, constant = _process_parameters(model, fixed_proc, held)
    amp_key, held_factor = _amplitude(model, family, fixed_proc, fixed_cov, held, notes)
    free.extend(family.parameters())
    for name in family.cls.parameter_names():
        key = f"covariance.{name}"
        if key not in held and name not in family.free and key != amp_key:
            held[key] = _plain(family.values.get(name))
    stats = model.start_statistics()
    if not np.all(np.isfinite(stats.quad[active])):
        raise InputError(
            f"{model.base.describe()} fixes some observations (a given start, a pinned end) and the paths differ "
            "there: its likelihood is zero for these data; check the process's settings or fit another process"
        )
    n_active = int(np.count_nonzero(active))
    n_params = len(free) + (1 if amp_key else 0) + stats.mean_parameters * n_active
    n_obs = stats.count * n_active
    if n_obs <= n_params:
        raise InputError(
            f"{n_obs} scalar observations cannot determine {n_params} parameters; observe more times, paths or "
            "coefficients, or fix parameters"
        )
    return _Setup(
        obs, b, idx, model, family, free, constant, amp_key, held_factor, held, notes, n_active, n_params, n_obs
    )


def _data(coefficients, times, basis, select, reg: Registry) -> tuple[Observations, Basis, np.ndarray]:
    """The observations (every coefficient), the basis and the indices of the fitted coefficients."""
    obs = as_observations(coefficients, times)
    b = resolve_basis(basis, reg)
    if b is None:
        raise InputError("fit needs the basis of the coefficients (basis=...), for the covariance's eigenvalues")
    if b.size != obs.size:
        raise InputError(
            f"the coefficients have K = {obs.size} rows but {b.describe()} has {b.size} elements; "
            "give the basis the coefficients were computed in"
        )
    return obs, b, _selection(select, b.size)


def _active_coefficients(obs: Observations, family: CovarianceFamily, idx: np.ndarray, b: Basis) -> np.ndarray:
    """The selected coefficients in the likelihood (a positive eigenvalue); data that contradict them raise."""
    active = family.start_eigenvalues > 0
    moving = obs.moving[idx]
    if not active.any():
        raise InputError(f"{family.name!r} gives every coefficient eigenvalue 0 on {b.describe()}: nothing is random")
    if np.any(moving & ~active):
        ks = idx[np.flatnonzero(moving & ~active)]
        raise InputError(
            f"coefficient(s) {ks[:8].tolist()} move but covariance {family.name!r} gives them eigenvalue 0, so the "
            "likelihood is zero; use a covariance that gives them variance (e.g. min_level=0) or leave them out "
            "with select="
        )
    still = idx[np.flatnonzero(active & ~moving)]
    if still.size:
        raise InputError(
            f"coefficient(s) {still[:8].tolist()} are constant over every path although the covariance gives them a "
            "positive eigenvalue: a constant Gaussian series has no likelihood to fit. Leave them out with select= "
            "(a mask of the basis elements to fit) or check the encoding"
        )
    return active


def _process_parameters(
    model: ProcessModel, fixed_proc: Mapping[str, Any], held: dict[str, Any]
) -> tuple[list[FreeParameter], dict[str, float]]:
    """The process's free parameters (started inside their search intervals) and its fixed ones."""
    free: list[FreeParameter] = []
    constant: dict[str, float] = {}
    for p in model.parameters:
        key = f"process.{p.name}"
        value = real_parameter(model.params[p.name], key)  # the constructor has checked its range
        if p.name in fixed_proc:
            constant[key] = held[key] = value
            continue
        start = min(max(value, p.lower), p.upper)
        free.append(FreeParameter(key, p.transform, p.lower, p.upper, start, logit_range=p.domain))
    return free, constant


def _amplitude(
    model: ProcessModel,
    family: CovarianceFamily,
    fixed_proc: Mapping[str, Any],
    fixed_cov: Mapping[str, Any],
    held: dict[str, Any],
    notes: list[str],
) -> tuple[str | None, float]:
    """The one amplitude a fit estimates (``None`` if none) and the held factor of the eigenvalues."""
    name = model.amplitude
    if "scale" in fixed_cov:
        held["covariance.scale"] = fixed_cov["scale"]

    def held_value() -> float:
        value = real_parameter(model.params[name], f"process.{name}", low=0.0, low_open=True)
        held[f"process.{name}"] = value
        return value

    if family.scale_linear and "scale" not in fixed_cov:
        if name is None:
            return "covariance.scale", 1.0
        sigma = held_value()
        if name not in fixed_proc:
            notes.append(
                f"process.{name} and covariance.scale enter the likelihood only as {name}^2 * scale: "
                f"process.{name} is held at {sigma:g} and covariance.scale is estimated "
                f"({name}^2 * scale = {sigma:g}^2 * covariance.scale)"
            )
        return "covariance.scale", sigma**2
    if name is not None and name not in fixed_proc:
        return f"process.{name}", 1.0
    if name is not None:
        return None, held_value() ** 2
    return None, 1.0


def _search(obj: _Objective, setup: _Setup) -> tuple[np.ndarray, bool]:
    """The maximum of the profile likelihood on the transformed scale, and whether the optimiser converged."""
    free = setup.free
    v0 = np.array([from_natural(p, p.start) for p in free])
    if not free:
        return v0, True
    bounds = [p.bounds_u() for p in free]
    v0 = _grid_start(obj, free, v0, bounds)
    if not math.isfinite(obj.profile(v0)):
        raise NumericalError(
            f"the likelihood of {setup.model.name!r} with {setup.family.name!r} is zero at the starting values "
            f"{ {p.key: p.start for p in free} }; give other starting values in the process or covariance config"
        )
    return _optimise(obj, v0, bounds)


def _with_amplitude(obj: _Objective, setup: _Setup, v_hat: np.ndarray) -> tuple[np.ndarray, list[FreeParameter]]:
    """The estimate with the closed-form amplitude first, ``u = (log a, v)``, and its parameters."""
    stats, g = obj.parts(obj.natural(v_hat))
    if g is None or stats is None:
        raise NumericalError("the optimiser left the region where the model is valid; give other starting values")
    if not setup.amp_key:
        return v_hat.copy(), list(setup.free)
    amp_hat = obj.amplitude_hat(stats, g)
    return (
        np.concatenate([[math.log(amp_hat)], v_hat]),
        [FreeParameter(setup.amp_key, "log", 0.0, math.inf, amp_hat)] + list(setup.free),
    )


def _boundary_estimates(setup: _Setup, v_hat: np.ndarray) -> np.ndarray:
    """Which estimates sit at the edge of their search range (no standard error); notes say so."""
    offset = 1 if setup.amp_key else 0
    on_boundary = np.zeros(v_hat.size + offset, dtype=bool)
    meaning = {f"process.{e.name}": e.note for e in setup.model.parameters if e.note}
    for i, p in enumerate(setup.free):
        lo, hi = p.bounds_u()
        x = v_hat[i]
        at_low = lo is not None and x - lo < 1e-3
        if at_low or (hi is not None and hi - x < 1e-3):
            on_boundary[offset + i] = True
            setup.notes.append(
                f"{p.key} = {to_natural(p, x):.4g} is at the edge of its search range "
                f"({p.lower:.3g}, {p.upper:.3g}): the likelihood is largest at the boundary, the usual standard error "
                "does not apply (reported as nan) and likelihood-ratio tests against the boundary are chi-bar-squared "
                "(Self & Liang 1987)" + (f"; at its lower edge {meaning[p.key]}" if at_low and p.key in meaning else "")
            )
    return on_boundary


def _observed_information(
    obj: _Objective, u_hat: np.ndarray, all_free: list[FreeParameter], on_boundary: np.ndarray, notes: list[str]
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Newton-polished estimate, the inverse observed information of the inner estimates, convergence.

    An estimate whose own finite-difference steps leave the valid region is at the edge of
    the values its component accepts: it joins the boundary estimates and the rest are
    polished again.
    """
    cov_u = np.full((u_hat.size, u_hat.size), np.nan)
    u_hat = u_hat.copy()
    while True:
        inner = np.flatnonzero(~on_boundary)
        if not inner.size:
            return u_hat, cov_u, True

        def f_inner(w: np.ndarray, _inner=inner) -> float:
            u = u_hat.copy()
            u[_inner] = w
            return obj.full(u)

        w, grad, hess = _polish(f_inner, u_hat[inner])
        bad = ~np.isfinite(np.diag(hess))  # the parameter whose own steps leave the valid region
        if not bad.any():
            bad = ~np.all(np.isfinite(hess), axis=1)
        if bad.any():
            for i in inner[bad]:
                on_boundary[i] = True
                p = all_free[i]
                notes.append(
                    f"{p.key} = {to_natural(p, float(u_hat[i])):.4g} is at the edge of the values the "
                    f"{p.key.split('.')[0]} accepts: the likelihood is largest at the boundary and the usual standard "
                    "error does not apply (reported as nan); consider fixing it"
                )
            continue
        u_hat[inner] = w
        cov_inner = _invert_information(hess, [all_free[i].key for i in inner])
        cov_u[np.ix_(inner, inner)] = cov_inner
        decrement = float(grad @ cov_inner @ grad)
        if not decrement < 1e-4:
            notes.append(f"the Newton decrement at the estimate is {decrement:.3g} (not converged)")
            return u_hat, cov_u, False
        return u_hat, cov_u, True


def _reported(
    all_free: list[FreeParameter], u_hat: np.ndarray, cov_u: np.ndarray, amp_key: str | None
) -> tuple[dict[str, float], dict[str, float], np.ndarray]:
    """Estimates, standard errors and covariance on the reported scale, in report order.

    Report order: process parameters, covariance shape parameters, then the amplitude.
    """
    names = [p.key for p in all_free]
    values = [to_natural(p, float(x)) for p, x in zip(all_free, u_hat)]
    slope = np.array([natural_slope(p, float(x)) for p, x in zip(all_free, u_hat)])
    if amp_key is not None and amp_key.startswith("process."):
        # u = log(sigma^2): sigma = exp(u / 2)
        values[0] = math.sqrt(values[0])
        slope[0] = values[0] / 2.0
    vcov = slope[:, None] * cov_u * slope[None, :]
    order = sorted(range(len(names)), key=lambda i: (names[i] == amp_key, not names[i].startswith("process."), i))
    names = [names[i] for i in order]
    vcov = vcov[np.ix_(order, order)]
    params = dict(zip(names, [values[i] for i in order]))
    stderr = {
        k: float(math.sqrt(vcov[i, i])) if np.isfinite(vcov[i, i]) and vcov[i, i] >= 0 else math.nan
        for i, k in enumerate(names)
    }
    return params, stderr, vcov


def _result(
    obj: _Objective,
    setup: _Setup,
    u_hat: np.ndarray,
    cov_u: np.ndarray,
    all_free: list[FreeParameter],
    converged: bool,
) -> FitResult:
    """The :class:`FitResult` at the estimate."""
    loglik = -obj.full(u_hat)
    if not math.isfinite(loglik):
        raise NumericalError("the maximised likelihood is not finite; check the data and the starting values")
    params, stderr, vcov = _reported(all_free, u_hat, cov_u, setup.amp_key)
    natural = obj.natural(u_hat[1:] if setup.amp_key else u_hat)
    stats, g = obj.parts(natural)
    amp = math.exp(float(u_hat[0])) if setup.amp_key else 1.0
    mean = mean_se = None
    notes = list(setup.notes)
    if stats.mean is not None:
        mean = stats.mean
        mean_se = np.sqrt(amp * g / stats.mean_information)[:, None] * np.ones((1, mean.shape[1]))
    if stats.mean_parameters:
        notes.append(
            f"the profiled mean adds {stats.mean_parameters * setup.n_active} parameters ({stats.mean_parameters} per "
            "coefficient) to k; with few time points the scale is biased low by about a factor 1 - 1/(P T) "
            "(incidental parameters)"
        )
    process_values = {k.split(".", 1)[1]: v for k, v in natural.items() if k.startswith("process.")}
    return FitResult(
        process=setup.model.name,
        covariance=setup.family.name,
        params=params,
        stderr=stderr,
        vcov=vcov,
        loglik=float(loglik),
        aic=float(2.0 * setup.n_params - 2.0 * loglik),
        bic=float(setup.n_params * math.log(setup.n_obs) - 2.0 * loglik),
        n_obs=int(setup.n_obs),
        n_params=int(setup.n_params),
        fixed=setup.held,
        mean=mean,
        mean_stderr=mean_se,
        config=_fitted_config(setup, params, process_values),
        converged=converged,
        notes=tuple(notes),
        diagnostics=_diagnostics(setup, process_values, amp * g, stats),
        method=stats.method,
    )


def compare_models(
    coefficients: np.ndarray,
    times: np.ndarray,
    *,
    processes: Sequence[str | Mapping[str, Any]] | Mapping[str, str | Mapping[str, Any]] | None = None,
    covariance: str | Mapping[str, Any] = "power-law",
    basis: Basis | Mapping[str, Any],
    fixed: Mapping[str, Any] | None = None,
    select: np.ndarray | Sequence[int] | None = None,
    registry: Registry | None = None,
) -> ModelComparison:
    """Fit several processes to the same paths and rank them by AIC and BIC.

    Parameters
    ----------
    coefficients, times, covariance, basis, select, registry : as for :func:`fit`.
    processes : names or config tables (labels are the names, which must then be unique),
        or ``{label: name or config}``; by default every registered process with a
        Gaussian law and no required parameter
        (:func:`~stochshape.inference.fittable_processes`).
    fixed : as for :func:`fit`; ``"covariance.*"`` keys apply to every model, ``"process.*"``
        keys to the models whose process has that parameter.

    Returns
    -------
    ModelComparison

    Raises
    ------
    InputError
        If the models' likelihoods are not of the same observations (a stationary start
        adds ``x(t_0)``): their AIC and BIC cannot be compared.
    """
    reg = registry if registry is not None else Registry()
    if processes is None:
        processes = fittable_processes(reg)
    if isinstance(processes, Mapping):
        items = [(str(k), v) for k, v in processes.items()]
    else:
        items = [(component_config(p, "process")["name"], p) for p in processes]
        labels = [k for k, _ in items]
        if len(set(labels)) != len(labels):
            raise InvalidParameterError(
                f"processes {labels} repeat a name: give {{label: config}} to compare variants of one process"
            )
    if not items:
        raise InvalidParameterError("give at least one process to compare")
    b = resolve_basis(basis, reg)
    results: dict[str, FitResult] = {}
    for label, proc in items:
        conf = component_config(proc, "process")
        names = reg.get("process", conf["name"]).parameter_names()
        keep = {}
        for k, v in (fixed or {}).items():
            table, _, name = k.partition(".")
            if table == "covariance" or name in names:
                keep[k] = v
        results[label] = fit(
            coefficients, times, process=conf, covariance=covariance, basis=b, fixed=keep, select=select, registry=reg
        )
    counts = {r.n_obs for r in results.values()}
    if len(counts) > 1:
        raise InputError(
            "the models' likelihoods use different observations ("
            + ", ".join(f"{k}: n = {r.n_obs}" for k, r in results.items())
            + "): a stationary start includes x(t_0). Compare models conditioned alike"
        )
    best_aic = min(results, key=lambda k: results[k].aic)
    best_bic = min(results, key=lambda k: results[k].bic)
    return ModelComparison(results=results, best_aic=best_aic, best_bic=best_bic)


# -- pieces of fit ---------------------------------------------------------------------------


def _split_fixed(fixed: Mapping[str, Any], cls: type) -> tuple[dict, dict]:
    """``fixed`` as (process parameters, covariance parameters); a key naming no parameter raises."""
    proc, cov = {}, {}
    allowed = cls.parameter_names()
    for key, value in fixed.items():
        table, _, param = str(key).partition(".")
        if table == "process" and param in allowed:
            proc[param] = value
        elif table == "covariance" and param:
            cov[param] = value
        else:
            raise InvalidParameterError(
                f"fixed key {key!r} names no parameter: use 'process.<name>' (for {cls.name!r}: "
                f"{', '.join(sorted(allowed)) or 'none'}) or 'covariance.<name>'"
            )
    return proc, cov


def _grid_start(obj: _Objective, free: list[FreeParameter], v0: np.ndarray, bounds) -> np.ndarray:
    """The best starting point over a grid of each process parameter (others at their start)."""
    best = v0.copy()
    best_f = obj.profile(best)
    for i, p in enumerate(free):
        if not p.key.startswith("process."):
            continue
        lo, hi = bounds[i]
        if lo is None or hi is None:
            continue
        for x in np.linspace(lo, hi, GRID_POINTS)[1:-1]:
            trial = best.copy()
            trial[i] = x
            f = obj.profile(trial)
            if f < best_f:
                best, best_f = trial, f
    return best


def _selection(select: Any, size: int) -> np.ndarray:
    """Indices of the selected basis elements from a mask or indices; all by default."""
    if select is None:
        return np.arange(size)
    sel = np.asarray(select)
    if sel.dtype == bool:
        if sel.shape != (size,):
            raise InputError(
                f"select must be a boolean mask of {size} entries (one per basis element), got shape {sel.shape}"
            )
        idx = np.flatnonzero(sel)
    elif np.issubdtype(sel.dtype, np.integer) and sel.ndim == 1:
        idx = np.unique(sel)
        if idx.size and (idx[0] < 0 or idx[-1] >= size):
            raise InputError(f"select holds indices outside [0, {size}): {idx[0]} .. {idx[-1]}")
    else:
        raise InputError(
            f"select must be a boolean mask or integer indices of basis elements, got {sel.dtype} {sel.shape}"
        )
    if idx.size == 0:
        raise InputError("select chooses no basis element; choose at least one")
    return idx


def _invert_information(hess: np.ndarray, names: list[str]) -> np.ndarray:
    """The inverse of the observed information; a singular one names the parameters involved."""
    if not np.all(np.isfinite(hess)):
        raise NumericalError(
            f"the observed information of {names} is not finite at the estimate: the likelihood is not smooth "
            "there (an estimate at the edge of the valid parameter range?); fix the parameter concerned"
        )
    d = np.sqrt(np.abs(np.diag(hess)))
    if np.any(d == 0):
        zero = [names[i] for i in np.flatnonzero(d == 0)]
        raise NumericalError(
            f"the likelihood does not depend on {zero} for these data: they are not identifiable; "
            "fix them with fixed=..."
        )
    corr = hess / np.outer(d, d)
    evals, evecs = np.linalg.eigh(corr)
    if evals[0] <= 1e-9 * max(evals[-1], 1.0):
        direction = evecs[:, 0]
        involved = [names[i] for i in np.flatnonzero(np.abs(direction) > 0.2)]
        if evals[0] < -1e-6:
            raise NumericalError(
                "the observed information is not positive definite at the estimate "
                f"(smallest eigenvalue {evals[0]:.3g} along {involved}): the optimiser did not reach a maximum; "
                "give other starting values"
            )
        raise NumericalError(
            f"the parameters {involved} are not separately identifiable from these data (the observed information "
            "is singular along a combination of them); fix all but one with fixed={...}"
        )
    return np.linalg.inv(corr) / np.outer(d, d)


def _fitted_config(setup: _Setup, params: Mapping[str, float], process_values: Mapping[str, float]) -> dict[str, Any]:
    """``{"process": ..., "covariance": ...}`` tables of the fitted model (profiled quantities put in)."""
    values = {
        k.split(".", 1)[1]: v for k, v in {**setup.held, **params}.items() if k.startswith("process.")
    }
    model = setup.model
    fitted = model.cls(**{**model.params, **values, **process_values})
    full = model.full_statistics(process_values)
    if full is not None:
        fitted = fitted.profiled(full)
    cov_values = {k.split(".", 1)[1]: v for k, v in {**setup.held, **params}.items() if k.startswith("covariance.")}
    return {"process": fitted.to_config(), "covariance": setup.family.config(cov_values)}


def by_level(levels: Any, frequency: Any, empirical: Any, fitted: Any) -> dict[str, list]:
    """A fit's per-level check (what :func:`level_table` shows): the coefficients' means at each basis level.

    Parameters
    ----------
    levels, frequency, empirical, fitted : ``(K,)`` per coefficient: its level, its frequency,
        the measured and the fitted mean square.

    Returns
    -------
    dict of equal-length lists ``level``, ``frequency``, ``count``, ``empirical``, ``fitted``,
    one entry per level, increasing.
    """
    lv = np.asarray(levels)
    freq, emp, fit = (np.asarray(x, dtype=np.float64) for x in (frequency, empirical, fitted))
    out: dict[str, list] = {"level": [], "frequency": [], "count": [], "empirical": [], "fitted": []}
    for level in np.unique(lv):
        sel = lv == level
        out["level"].append(int(level))
        out["frequency"].append(float(freq[sel].mean()))
        out["count"].append(int(sel.sum()))
        out["empirical"].append(float(emp[sel].mean()))
        out["fitted"].append(float(fit[sel].mean()))
    return out


def _diagnostics(
    setup: _Setup, process_values: Mapping[str, float], eigenvalues: np.ndarray, stats: PathStatistics
) -> dict[str, Any]:
    """Per level: empirical and fitted mean squared increment per unit time; the pooled lag-1 correlation."""
    obs, idx = setup.obs, setup.index
    levels = np.asarray(setup.basis.levels)[idx]
    freq = np.asarray(setup.basis.frequencies, dtype=np.float64)[idx]
    d = obs.increments[:, :, idx]  # (P, T, K', 3)
    dt = obs.steps
    var, lag, mean = setup.model.increment_moments(process_values, stats)
    lam = np.asarray(eigenvalues, dtype=np.float64)
    active = lam > 0
    ms = np.einsum("ptkc,t->k", d * d, 1.0 / dt) / (3 * obs.n_paths * obs.n_steps)
    fitted = lam * float(np.mean(var / dt))
    if mean is not None:
        fitted = fitted + np.einsum("ptkc,t->k", mean * mean, 1.0 / dt) / (3 * obs.n_paths * obs.n_steps)
    out: dict[str, Any] = by_level(levels, freq, ms, fitted)
    # lag-1 correlation of the increments, every coefficient weighted by 1 / (a lambda_k)
    w = np.where(active, 1.0 / np.where(active, lam, 1.0), 0.0)
    cross = float(np.einsum("ptkc,ptkc,k->", d[:, :-1], d[:, 1:], w))
    first = float(np.einsum("ptkc,k->", d[:, :-1] ** 2, w))
    second = float(np.einsum("ptkc,k->", d[:, 1:] ** 2, w))
    n_series = 3 * obs.n_paths * int(active.sum())
    m_cross = n_series * float(lag.sum())
    m_first = n_series * float(var[:-1].sum())
    m_second = n_series * float(var[1:].sum())
    if mean is not None:
        m_cross += float(np.einsum("ptkc,ptkc,k->", mean[:, :-1], mean[:, 1:], w))
        m_first += float(np.einsum("ptkc,k->", mean[:, :-1] ** 2, w))
        m_second += float(np.einsum("ptkc,k->", mean[:, 1:] ** 2, w))
    out["lag1_empirical"] = cross / math.sqrt(first * second) if first > 0 and second > 0 else math.nan
    out["lag1_fitted"] = m_cross / math.sqrt(m_first * m_second) if m_first > 0 and m_second > 0 else math.nan
    return out


def _json_ready(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return _json_ready(value.tolist())
    if isinstance(value, np.generic):
        return _json_ready(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    return value
