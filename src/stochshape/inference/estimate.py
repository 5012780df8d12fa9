"""Maximum-likelihood fits of ``brownian``, ``ou`` and ``fbm`` to coefficient paths, and model choice.

How a fit works (``docs/fitting.md`` has the assumptions):

1. The covariance of every scalar series is ``a * g_k * S(psi)`` (:mod:`.likelihood`), with
   ``g_k`` the eigenvalues of the covariance family at its shape parameters (a decay
   exponent) and ``a`` one multiplicative **amplitude**. Given everything else, the MLE
   of ``a`` is closed-form, ``a = sum_k q_k / g_k / n``, so the optimiser only sees the
   *profile* likelihood of the remaining parameters (``theta``, the Hurst index, the
   decay exponent): one to three dimensions. A free OU mean is profiled in closed form too.
2. The profile is minimised by Nelder–Mead on transformed parameters (``log theta``,
   ``logit H``, the exponent as is), started from the best point of a coarse grid over
   the process parameter, then polished by Newton steps on the full likelihood.
3. Standard errors come from the **observed information** (Efron & Hinkley 1978): the
   Hessian of the negative log-likelihood at the optimum over all estimated parameters
   (the amplitude included), by central finite differences on the transformed scale with
   steps of a tenth of a standard error (a first pass at fixed steps sets them), then the
   delta method back to the reported parameters. A free OU mean enters through the
   profile: the curvature of a profile likelihood at its maximum equals the inverse of the
   corresponding block of the full inverse information, so these standard errors account
   for it.
4. ``aic = 2 k - 2 loglik`` (Akaike 1974) and ``bic = k log(n) - 2 loglik`` (Schwarz 1978),
   with ``k`` the number of estimated scalars and ``n`` the number of scalar observations
   in the likelihood (:attr:`FitResult.n_obs`).

Identifiability. The likelihood depends on the eigenvalues and the OU noise scale only
through their product: ``sigma^2 * lambda_k = sigma^2 * scale * g_k``. A fit estimates
**one** amplitude: ``"covariance.scale"`` when the covariance has a linear ``scale`` that
is not fixed (``process.sigma`` is then *held* at the value in the process config, ``1``
by default, and listed in :attr:`FitResult.fixed`; the product is
``sigma_held^2 * covariance.scale``); otherwise ``"process.sigma"`` (OU only, when
``covariance.scale`` is fixed or the family has none). For Brownian motion and fBM the
amplitude is ``covariance.scale``, in units of squared coefficient per unit time (per
unit time to the power ``2H`` for fBM): rescaling time by ``c`` multiplies it by ``c``
(``c^{2H}``), so rates refer to the units of ``times``.

References
----------
H. Akaike, "A new look at the statistical model identification", IEEE Trans. Automatic
Control 19(6), 716-723, 1974.
G. Schwarz, "Estimating the dimension of a model", Annals of Statistics 6(2), 461-464, 1978.
B. Efron and D. V. Hinkley, "Assessing the accuracy of the maximum likelihood estimator:
observed versus expected Fisher information", Biometrika 65(3), 457-483, 1978.
S. G. Self and K.-Y. Liang, "Asymptotic properties of maximum likelihood estimators and
likelihood ratio tests under nonstandard conditions", JASA 82(398), 605-610, 1987 (a
parameter on the boundary, such as OU's ``theta -> 0`` for Brownian data).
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
from ..registry import Registry
from ..validation import real_parameter
from .likelihood import (
    LIKELIHOODS,
    OULikelihood,
    ProcessLikelihood,
    UnitStats,
    component_config,
    likelihood_class,
    resolve_basis,
    split_process_config,
    unit_loglik,
)
from .observations import Observations, as_observations
from .parameters import CovarianceFamily, FreeParameter, from_natural, natural_slope, to_natural

__all__ = ["FitResult", "ModelComparison", "fit", "compare_models", "DEFAULT_PROCESSES"]

#: The processes :func:`compare_models` fits by default.
DEFAULT_PROCESSES: tuple[str, ...] = tuple(LIKELIHOODS)

#: Grid points of the first search over a process parameter.
GRID_POINTS = 11


@dataclass(frozen=True)
class FitResult:
    """A maximum-likelihood fit.

    Attributes
    ----------
    process, covariance : the fitted families' names.
    params : ``{key: estimate}`` of the estimated scalar parameters only, keyed like config
        entries (``"process.theta"``, ``"process.hurst"``, ``"covariance.alpha"``,
        ``"covariance.scale"``, ...).
    stderr : ``{key: standard error}`` for the same keys, from the observed information
        (``nan`` for a parameter on the boundary of its search range, see :attr:`notes`).
    vcov : (p, p) asymptotic covariance of the estimates in ``params`` order.
    loglik : the maximised log-likelihood (natural log).
    aic, bic : ``2 k - 2 loglik`` and ``k log(n_obs) - 2 loglik``.
    n_obs : scalar observations in the likelihood: ``3 P T`` per coefficient (paths x
        steps x coordinates; ``3 P (T + 1)`` for a stationary OU start), over the
        coefficients with a non-zero eigenvalue.
    n_params : ``k``, estimated scalars: ``len(params)`` plus ``3`` per coefficient for a
        free OU mean.
    fixed : parameters held at a value: given in ``fixed``, held for identifiability
        (``"process.sigma"`` when ``covariance.scale`` is estimated), or not estimated.
    mean, mean_stderr : (K, 3) the estimated OU mean and its standard errors given
        ``theta`` (``mean="free"`` only), else ``None``.
    config : ``{"process": {...}, "covariance": {...}}`` tables that rebuild the fitted model.
    converged : whether the optimiser and the Newton polish met their tolerances.
    notes : what a reader of the numbers must know (identifiability, boundaries).
    diagnostics : per level: ``level``, ``frequency``, ``count`` (coefficients),
        ``empirical`` and ``fitted`` mean of ``(x(t_{i+1}) - x(t_i))^2 / dt_i``; and
        ``lag1_empirical``, ``lag1_fitted``: the lag-1 correlation of the increments, pooled
        over coefficients weighted by ``1 / (a lambda_k)`` (what separates the processes:
        0 for Brownian motion, negative for OU, ``2^{2H-1} - 1`` for fBM on an even grid).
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
                f"| {row['model']}{mark} | {row['k']} | {row['loglik']:.2f} | {row['aic']:.2f} | {row['delta_aic']:.2f} "
                f"| {row['bic']:.2f} | {row['delta_bic']:.2f} | {row['aic_weight']:.3f} |"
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
        obs: Observations,
        lik: ProcessLikelihood,
        family: CovarianceFamily,
        free: list[FreeParameter],
        amp_key: str | None,
        held_factor: float,
        constant: Mapping[str, float],
    ) -> None:
        self.obs, self.lik, self.family, self.free = obs, lik, family, free
        self.constant = dict(constant)  # fixed process parameters, in every evaluation
        self.amp_key = amp_key
        self.held_factor = held_factor
        self.process_names = [p.key.split(".", 1)[1] for p in free if p.key.startswith("process.")]
        self._stats: dict[tuple, UnitStats] = {}
        self._eig: dict[tuple, np.ndarray | None] = {}
        self.active = family.start_eigenvalues > 0

    def natural(self, v: np.ndarray) -> dict[str, float]:
        """Natural values of the free parameters at ``v``, with the fixed process parameters."""
        return {**self.constant, **{p.key: to_natural(p, float(x)) for p, x in zip(self.free, v)}}

    def parts(self, values: Mapping[str, float]) -> tuple[UnitStats, np.ndarray | None]:
        pv = {k.split(".", 1)[1]: x for k, x in values.items() if k.startswith("process.")}
        cv = {k.split(".", 1)[1]: x for k, x in values.items() if k.startswith("covariance.")}
        pkey = tuple(sorted(pv.items()))
        if pkey not in self._stats:
            if len(self._stats) > 256:
                self._stats.clear()
            self._stats[pkey] = self.lik.stats(pv)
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
        return self._stats[pkey], self._eig[ckey]

    def amplitude_hat(self, stats: UnitStats, g: np.ndarray) -> float:
        a = self.active
        return float(np.sum(stats.quad[a] / g[a]) / (stats.count * np.count_nonzero(a)))

    def profile(self, v: np.ndarray) -> float:
        """Negative log-likelihood with the amplitude at its closed-form MLE."""
        try:
            values = self.natural(v)
        except (OverflowError, ValueError, ZeroDivisionError):
            return math.inf
        stats, g = self.parts(values)
        if g is None:
            return math.inf
        if self.amp_key is None:
            return _finite(-unit_loglik(stats, g, self.active))
        amp = self.amplitude_hat(stats, g)
        if not (amp > 0 and math.isfinite(amp)):
            return math.inf
        return _finite(-unit_loglik(stats, amp * g, self.active))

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
        if g is None:
            return math.inf
        return _finite(-unit_loglik(stats, amp * g, self.active))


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
    process: str | Mapping[str, Any] = "ou",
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
        ``brownian`` and ``ou`` take any grid; ``fbm`` uses the ``O(T^2)`` Toeplitz solver
        on an even grid and an ``O(T^3)`` dense Cholesky factor on an uneven one.
    process : ``"brownian"``, ``"ou"`` or ``"fbm"``, or a config table such as
        ``{"name": "ou", "theta": 2.0, "mean": "free"}``: given numeric values start the
        search (or are the values of fixed parameters). ``ou`` options: ``mean`` =
        ``"start"`` (default; the path's first value, known), ``"free"`` (a constant per
        coefficient and coordinate, estimated: ``3K`` more parameters), ``"sphere"`` or
        ``(K, 3)`` coefficients (known); ``stationary`` (default false).
    covariance : a registered covariance family, as a name or a config table
        (``{"name": "power-law", "alpha": 3.0}``); its eigenvalues are computed on ``basis``
        for each candidate parameter value, so any registered family works. Estimated by
        default: a linear ``scale`` (closed form) and the family's shape parameters
        (:data:`~stochshape.inference.parameters.DEFAULT_FREE`).
    basis : the basis of the coefficients (instance, or config table built with ``registry``).
    fixed : ``{"process.theta": 2.0, "covariance.alpha": 3.0, ...}``: held at these values.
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
        A process without a likelihood here (``ito``, ``bridge``), unknown or invalid
        parameters or ``fixed`` keys.
    NumericalError
        When the observed information is singular at an interior optimum (parameters not
        separately identifiable from these data; the message names them) or the optimiser
        does not reach a finite likelihood.
    """
    reg = registry if registry is not None else Registry()
    obs = as_observations(coefficients, times)
    b = resolve_basis(basis, reg)
    if b is None:
        raise InputError("fit needs the basis of the coefficients (basis=...), for the covariance's eigenvalues")
    if b.size != obs.size:
        raise InputError(
            f"the coefficients have K = {obs.size} rows but {b.describe()} has {b.size} elements; "
            "give the basis the coefficients were computed in"
        )
    idx = _selection(select, b.size)
    if idx.size != b.size:
        obs = as_observations(obs.paths[:, :, idx], obs.times)
    proc_conf = component_config(process, "process")
    reg.get("process", proc_conf["name"])  # an unknown name lists the registered ones
    lik_cls = likelihood_class(proc_conf["name"])
    numeric, options = split_process_config(proc_conf, lik_cls)
    cov_conf = component_config(covariance, "covariance")
    fixed = dict(fixed or {})
    fixed_proc, fixed_cov = _split_fixed(fixed, lik_cls, proc_conf["name"])
    family = CovarianceFamily(cov_conf, b, reg, fixed_cov, estimate, idx)
    lik = lik_cls(obs, {**options, **{k: v for k, v in fixed_proc.items() if k in ("mean", "stationary")}}, b)

    # the coefficients in the likelihood: those with a positive eigenvalue
    active = family.start_eigenvalues > 0
    if not active.any():
        raise InputError(f"{family.name!r} gives every coefficient eigenvalue 0 on {b.describe()}: nothing is random")
    if np.any(obs.moving & ~active):
        ks = idx[np.flatnonzero(obs.moving & ~active)]
        raise InputError(
            f"coefficient(s) {ks[:8].tolist()} move but covariance {family.name!r} gives them eigenvalue 0, so the "
            "likelihood is zero; use a covariance that gives them variance (e.g. min_level=0) or leave them out "
            "with select="
        )
    still = idx[np.flatnonzero(active & ~obs.moving)]
    if still.size:
        raise InputError(
            f"coefficient(s) {still[:8].tolist()} are constant over every path although the covariance gives them a "
            "positive eigenvalue: a constant Gaussian series has no likelihood to fit. Leave them out with select= "
            "(a mask of the basis elements to fit) or check the encoding"
        )

    notes: list[str] = []
    held: dict[str, Any] = {}
    # process parameters: free unless fixed
    free: list[FreeParameter] = []
    process_values: dict[str, float] = {}
    for p in lik.parameters:
        key = f"process.{p.name}"
        if p.name in fixed_proc:
            high = None if p.transform == "log" else 1.0
            process_values[p.name] = real_parameter(
                fixed_proc[p.name], key, low=0.0, high=high, low_open=True, high_open=True
            )
            held[key] = process_values[p.name]
            continue
        start = numeric.get(p.name, _process_default(proc_conf["name"], p.name, reg))
        if p.transform == "log":
            start = real_parameter(start, key, low=0.0, low_open=True)
        else:
            start = real_parameter(start, key, low=0.0, high=1.0, low_open=True, high_open=True)
        start = min(max(start, p.lower), p.upper)  # inside the search range
        free.append(FreeParameter(key, p.transform, p.lower, p.upper, start))

    # the amplitude
    amp_key: str | None = None
    held_factor = 1.0
    sigma_name = lik.amplitude
    if family.scale_linear and "scale" not in fixed_cov:
        amp_key = "covariance.scale"
        if sigma_name is not None:
            sigma = real_parameter(
                fixed_proc.get(sigma_name, numeric.get(sigma_name, 1.0)),
                f"process.{sigma_name}",
                low=0.0,
                low_open=True,
            )
            held[f"process.{sigma_name}"] = sigma
            held_factor = sigma**2
            if sigma_name not in fixed_proc:
                notes.append(
                    f"process.{sigma_name} and covariance.scale enter the likelihood only as {sigma_name}^2 * scale: "
                    f"process.{sigma_name} is held at {sigma:g} and covariance.scale is estimated "
                    f"({sigma_name}^2 * scale = {sigma:g}^2 * covariance.scale)"
                )
    elif sigma_name is not None and sigma_name not in fixed_proc:
        amp_key = f"process.{sigma_name}"
    elif sigma_name is not None:
        sigma = real_parameter(fixed_proc[sigma_name], f"process.{sigma_name}", low=0.0, low_open=True)
        held[f"process.{sigma_name}"] = sigma
        held_factor = sigma**2
    if "scale" in fixed_cov:
        held["covariance.scale"] = fixed_cov["scale"]
    free.extend(family.parameters())
    for name in family.cls.parameter_names():
        key = f"covariance.{name}"
        if key not in held and name not in family.free and key != amp_key:
            held[key] = _plain(family.values.get(name))

    obj = _Objective(
        obs, lik, family, free, amp_key, held_factor, {f"process.{k}": v for k, v in process_values.items()}
    )
    n_active = int(np.count_nonzero(active))
    n_params = len(free) + (1 if amp_key else 0) + lik.mean_parameters * n_active
    n_obs = lik.count * n_active
    if n_obs <= n_params:
        raise InputError(
            f"{n_obs} scalar observations cannot determine {n_params} parameters; observe more times, paths or "
            "coefficients, or fix parameters"
        )

    v0 = np.array([from_natural(p, p.start) for p in free])
    bounds = [p.bounds_u() for p in free]
    converged = True
    if free:
        v0 = _grid_start(obj, free, v0, bounds)
        if not math.isfinite(obj.profile(v0)):
            raise NumericalError(
                f"the likelihood of {lik_cls.name!r} with {family.name!r} is zero at the starting values "
                f"{ {p.key: p.start for p in free} }; give other starting values in the process or covariance config"
            )
        v_hat, converged = _optimise(obj, v0, bounds)
    else:
        v_hat = v0
    stats, g = obj.parts(obj.natural(v_hat))
    if g is None:
        raise NumericalError("the optimiser left the region where the covariance is valid; give other starting values")
    amp_hat = obj.amplitude_hat(stats, g) if amp_key else None
    u_hat = np.concatenate([[math.log(amp_hat)], v_hat]) if amp_key else v_hat.copy()
    all_free = ([FreeParameter(amp_key, "log", 0.0, math.inf, amp_hat)] if amp_key else []) + free

    # boundary estimates: no standard error, the others conditional on them
    on_boundary = np.zeros(u_hat.size, dtype=bool)
    offset = 1 if amp_key else 0
    for i, p in enumerate(free):
        lo, hi = bounds[i]
        x = v_hat[i]
        if (lo is not None and x - lo < 1e-3) or (hi is not None and hi - x < 1e-3):
            on_boundary[offset + i] = True
            notes.append(
                f"{p.key} = {to_natural(p, x):.4g} is at the edge of its search range "
                f"({p.lower:.3g}, {p.upper:.3g}): the likelihood is largest at the boundary, the usual standard error "
                "does not apply (reported as nan) and likelihood-ratio tests against the boundary are chi-bar-squared "
                "(Self & Liang 1987)"
                + ("; for theta this means the data look like Brownian motion" if p.key == "process.theta" else "")
            )
    cov_u = np.full((u_hat.size, u_hat.size), np.nan)
    while True:
        inner = np.flatnonzero(~on_boundary)
        if not inner.size:
            break

        def f_inner(w: np.ndarray, _inner=inner) -> float:
            u = u_hat.copy()
            u[_inner] = w
            return obj.full(u)

        w, grad, hess = _polish(f_inner, u_hat[inner])
        bad = ~np.isfinite(np.diag(hess))  # the parameter whose own steps leave the valid region
        if not bad.any():
            bad = ~np.all(np.isfinite(hess), axis=1)
        if bad.any():
            # a finite-difference step left the valid region: the estimate sits at its edge
            for i in inner[bad]:
                on_boundary[i] = True
                p = all_free[i]
                notes.append(
                    f"{p.key} = {to_natural(p, float(u_hat[i])):.4g} is at the edge of the values the {p.key.split('.')[0]} "
                    "accepts: the likelihood is largest at the boundary and the usual standard error does not apply "
                    "(reported as nan); consider fixing it"
                )
            continue
        u_hat[inner] = w
        cov_inner = _invert_information(hess, [all_free[i].key for i in inner])
        decrement = float(grad @ cov_inner @ grad)
        if not decrement < 1e-4:
            converged = False
            notes.append(f"the Newton decrement at the estimate is {decrement:.3g} (not converged)")
        cov_u[np.ix_(inner, inner)] = cov_inner
        break
    loglik = -obj.full(u_hat)
    if not math.isfinite(loglik):
        raise NumericalError("the maximised likelihood is not finite; check the data and the starting values")

    # back to the reported parameters
    names = [p.key for p in all_free]
    values = [to_natural(p, float(x)) for p, x in zip(all_free, u_hat)]
    slope = np.array([natural_slope(p, float(x)) for p, x in zip(all_free, u_hat)])
    if amp_key == "process.sigma":
        # u = log(sigma^2): sigma = exp(u / 2)
        values[0] = math.sqrt(values[0])
        slope[0] = values[0] / 2.0
    vcov = slope[:, None] * cov_u * slope[None, :]
    # report order: process parameters, covariance shape parameters, then the amplitude
    order = sorted(range(len(names)), key=lambda i: (names[i] == amp_key, not names[i].startswith("process."), i))
    names = [names[i] for i in order]
    values = [values[i] for i in order]
    vcov = vcov[np.ix_(order, order)]
    params = dict(zip(names, values))
    stderr = {
        k: float(math.sqrt(vcov[i, i])) if np.isfinite(vcov[i, i]) and vcov[i, i] >= 0 else math.nan
        for i, k in enumerate(names)
    }

    natural = obj.natural(u_hat[offset:])
    stats, g = obj.parts(natural)
    amp = math.exp(float(u_hat[0])) if amp_key else 1.0
    mean = mean_se = None
    if stats.mean is not None:
        mean = stats.mean
        mean_se = np.sqrt(amp * g / stats.mean_information)[:, None] * np.ones((1, 3))
    aic = 2.0 * n_params - 2.0 * loglik
    bic = n_params * math.log(n_obs) - 2.0 * loglik
    if lik.mean_parameters:
        notes.append(
            f"the free OU mean adds {3 * n_active} parameters (3 per coefficient) to k; with few time points the "
            "scale is biased low by about a factor 1 - 1/(P T) (incidental parameters)"
        )

    config = _fitted_config(proc_conf, lik, family, params, held, natural, mean)
    diag = _diagnostics(
        obs,
        lik,
        np.asarray(b.levels)[idx],
        np.asarray(b.frequencies, dtype=np.float64)[idx],
        {k.split(".", 1)[1]: v for k, v in natural.items() if k.startswith("process.")},
        amp * g,
        stats,
    )
    return FitResult(
        process=lik_cls.name,
        covariance=family.name,
        params=params,
        stderr=stderr,
        vcov=vcov,
        loglik=float(loglik),
        aic=float(aic),
        bic=float(bic),
        n_obs=int(n_obs),
        n_params=int(n_params),
        fixed=held,
        mean=mean,
        mean_stderr=mean_se,
        config=config,
        converged=converged,
        notes=tuple(notes),
        diagnostics=diag,
        method=lik.method,
    )


def compare_models(
    coefficients: np.ndarray,
    times: np.ndarray,
    *,
    processes: Sequence[str | Mapping[str, Any]] | Mapping[str, str | Mapping[str, Any]] = DEFAULT_PROCESSES,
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
        or ``{label: name or config}``; by default ``brownian``, ``ou`` and ``fbm``.
    fixed : as for :func:`fit`; ``"covariance.*"`` keys apply to every model, ``"process.*"``
        keys to the models whose process has that parameter.

    Returns
    -------
    ModelComparison

    Raises
    ------
    InputError
        If the models' likelihoods are not of the same observations (a stationary OU
        start adds ``x(t_0)``): their AIC and BIC cannot be compared.
    """
    reg = registry if registry is not None else Registry()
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
        lik_cls = likelihood_class(conf["name"])
        keep = {}
        for k, v in (fixed or {}).items():
            table, _, name = k.partition(".")
            if table == "covariance" or name in _process_keys(lik_cls):
                keep[k] = v
        results[label] = fit(
            coefficients, times, process=conf, covariance=covariance, basis=b, fixed=keep, select=select, registry=reg
        )
    counts = {r.n_obs for r in results.values()}
    if len(counts) > 1:
        raise InputError(
            "the models' likelihoods use different observations ("
            + ", ".join(f"{k}: n = {r.n_obs}" for k, r in results.items())
            + "): a stationary OU start includes x(t_0). Compare models conditioned alike"
        )
    best_aic = min(results, key=lambda k: results[k].aic)
    best_bic = min(results, key=lambda k: results[k].bic)
    return ModelComparison(results=results, best_aic=best_aic, best_bic=best_bic)


# -- pieces of fit ---------------------------------------------------------------------------


def _process_keys(lik_cls: type[ProcessLikelihood]) -> set[str]:
    keys = {p.name for p in lik_cls.parameters} | set(lik_cls.ignored)
    if lik_cls.amplitude:
        keys.add(lik_cls.amplitude)
    if lik_cls is OULikelihood:
        keys |= {"mean", "stationary"}
    return keys


def _split_fixed(fixed: Mapping[str, Any], lik_cls: type[ProcessLikelihood], name: str) -> tuple[dict, dict]:
    proc, cov = {}, {}
    allowed = _process_keys(lik_cls)
    for key, value in fixed.items():
        table, _, param = str(key).partition(".")
        if table == "process" and param in allowed:
            proc[param] = value
        elif table == "covariance" and param:
            cov[param] = value
        else:
            raise InvalidParameterError(
                f"fixed key {key!r} names no parameter: use 'process.<name>' (for {name!r}: "
                f"{', '.join(sorted(allowed)) or 'none'}) or 'covariance.<name>'"
            )
    return proc, cov


def _process_default(name: str, param: str, reg: Registry) -> float:
    import inspect

    cls = reg.get("process", name)
    default = inspect.signature(cls.__init__).parameters[param].default
    return float(default)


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
            f"the likelihood does not depend on {zero} for these data: they are not identifiable; fix them with fixed=..."
        )
    corr = hess / np.outer(d, d)
    evals, evecs = np.linalg.eigh(corr)
    if evals[0] <= 1e-9 * max(evals[-1], 1.0):
        direction = evecs[:, 0]
        involved = [names[i] for i in np.flatnonzero(np.abs(direction) > 0.2)]
        if evals[0] < -1e-6:
            raise NumericalError(
                f"the observed information is not positive definite at the estimate (smallest eigenvalue {evals[0]:.3g} "
                f"along {involved}): the optimiser did not reach a maximum; give other starting values"
            )
        raise NumericalError(
            f"the parameters {involved} are not separately identifiable from these data (the observed information "
            "is singular along a combination of them); fix all but one with fixed={...}"
        )
    return np.linalg.inv(corr) / np.outer(d, d)


def _fitted_config(proc_conf, lik, family, params, held, natural, mean) -> dict[str, Any]:
    proc = {"name": lik.name}
    for k, v in {**held, **params}.items():
        if k.startswith("process."):
            proc[k.split(".", 1)[1]] = v
    for k, v in natural.items():
        if k.startswith("process."):
            proc[k.split(".", 1)[1]] = v
    for k in ("mean", "stationary"):
        if k in proc_conf:
            proc[k] = _plain(proc_conf[k])
    if mean is not None:
        proc["mean"] = mean.tolist()
    cov_values = {k.split(".", 1)[1]: v for k, v in {**held, **params}.items() if k.startswith("covariance.")}
    return {"process": proc, "covariance": family.config(cov_values)}


def _diagnostics(
    obs: Observations, lik: ProcessLikelihood, levels: np.ndarray, freq: np.ndarray, values, eigenvalues, stats
) -> dict[str, Any]:
    """Per level: empirical and fitted mean squared increment per unit time; the pooled lag-1 correlation."""
    d = obs.increments  # (P, T, K, 3)
    dt = obs.steps
    var, lag, mean = lik.increment_moments(values, stats)
    lam = np.asarray(eigenvalues, dtype=np.float64)
    active = lam > 0
    ms = np.einsum("ptkc,t->k", d * d, 1.0 / dt) / (3 * obs.n_paths * obs.n_steps)
    fitted = lam * float(np.mean(var / dt))
    if mean is not None:
        fitted = fitted + np.einsum("ptkc,t->k", mean * mean, 1.0 / dt) / (3 * obs.n_paths * obs.n_steps)
    out: dict[str, Any] = {"level": [], "frequency": [], "count": [], "empirical": [], "fitted": []}
    for level in np.unique(levels):
        sel = levels == level
        out["level"].append(int(level))
        out["frequency"].append(float(freq[sel].mean()))
        out["count"].append(int(sel.sum()))
        out["empirical"].append(float(ms[sel].mean()))
        out["fitted"].append(float(fitted[sel].mean()))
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
    out["lag1_fitted"] = m_cross / math.sqrt(m_first * m_second)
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
