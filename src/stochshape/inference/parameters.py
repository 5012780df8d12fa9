"""Which parameters a fit estimates, on which scale, and how the covariance's eigenvalues follow.

A fitted parameter is named like a config entry, ``"<table>.<parameter>"``:
``"process.<name>"`` for a process's estimable parameters and its amplitude,
``"covariance.alpha"``, ``"covariance.scale"``, ... The optimiser and the finite-difference
Hessian work on a transformed, unbounded scale ``u``: the scale each process parameter
declares (:class:`~stochshape.law.Estimable`: ``log`` for a positive rate, a logit for
an index in an interval), ``log`` for a scale or an amplitude, the identity for the other
covariance parameters (decay exponents); standard errors are carried back by the delta
method.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from numbers import Real
from typing import Any

import numpy as np

from ..basis import Basis
from ..errors import InvalidParameterError, StochShapeError
from ..registry import Registry

__all__ = ["FreeParameter", "CovarianceFamily", "DEFAULT_FREE", "to_natural", "from_natural", "natural_slope"]

#: Covariance parameters estimated by default (besides the scale), for the built-in
#: families. A family not listed here has every parameter whose default is a float
#: estimated (``scale`` apart); pass ``estimate=`` or ``fixed=`` to change the set.
DEFAULT_FREE: dict[str, tuple[str, ...]] = {
    "identity": (),
    "power-law": ("alpha",),
    "bessel": ("s",),
    "sobolev": ("nu",),
    "level-decay": ("alpha",),
    "localised": (),
}


@dataclass(frozen=True)
class FreeParameter:
    """A parameter the optimiser moves.

    Attributes
    ----------
    key : ``"process.<name>"``, ``"covariance.alpha"``, ...
    transform : ``"log"``, ``"logit"`` or ``"identity"``.
    lower, upper : natural bounds: the open interval of a logit, and the search interval
        (``-inf``/``inf`` when unbounded) where an estimate counts as on the boundary.
    start : natural starting value.
    logit_range : ``(a, b)`` of the logit ``x = a + (b - a) / (1 + e^{-u})``.
    """

    key: str
    transform: str
    lower: float
    upper: float
    start: float
    logit_range: tuple[float, float] = (0.0, 1.0)

    def bounds_u(self) -> tuple[float | None, float | None]:
        lo = None if not math.isfinite(self.lower) else from_natural(self, self.lower)
        hi = None if not math.isfinite(self.upper) else from_natural(self, self.upper)
        if self.transform == "log" and self.lower <= 0:
            lo = None
        return lo, hi


def to_natural(p: FreeParameter, u: float) -> float:
    if p.transform == "log":
        return math.exp(u)
    if p.transform == "logit":
        a, b = p.logit_range
        return a + (b - a) / (1.0 + math.exp(-u))
    return float(u)


def from_natural(p: FreeParameter, x: float) -> float:
    if p.transform == "log":
        return math.log(x)
    if p.transform == "logit":
        a, b = p.logit_range
        return math.log((x - a) / (b - x))
    return float(x)


def natural_slope(p: FreeParameter, u: float) -> float:
    """``dx/du`` at ``u`` (the delta method's Jacobian)."""
    x = to_natural(p, u)
    if p.transform == "log":
        return x
    if p.transform == "logit":
        a, b = p.logit_range
        return (x - a) * (b - x) / (b - a)
    return 1.0


class CovarianceFamily:
    """A registered covariance with some parameters free, giving eigenvalues on a basis.

    Parameters
    ----------
    config : ``{"name": ..., **params}``; the given parameters are starting values (or the
        values of fixed ones), the rest take the class's defaults.
    basis : the basis the coefficients live in.
    registry : where the covariance class is looked up.
    fixed : ``{parameter: value}`` held fixed (names without the ``"covariance."`` prefix).
    estimate : the parameters to estimate instead of the default set (:data:`DEFAULT_FREE`).
    select : indices of the basis elements in the fit; the eigenvalues are computed on the
        whole basis and then restricted to them (all by default).

    Attributes
    ----------
    scale_linear : whether the family has a parameter ``scale`` that multiplies every
        eigenvalue (checked numerically): it is then profiled in closed form.
    free : the names of the free parameters other than a linear ``scale``.
    """

    def __init__(
        self,
        config: Mapping[str, Any],
        basis: Basis,
        registry: Registry,
        fixed: Mapping[str, Any],
        estimate: Sequence[str] | None = None,
        select: np.ndarray | None = None,
    ) -> None:
        self.name = str(config["name"])
        self.select = np.arange(basis.size) if select is None else np.asarray(select)
        self.cls = registry.get("covariance", self.name)
        self.basis = basis
        names = self.cls.parameter_names()
        import inspect

        sig = inspect.signature(self.cls.__init__)
        defaults = {
            p.name: p.default
            for p in sig.parameters.values()
            if p.name in names and p.default is not inspect.Parameter.empty
        }
        given = {k: v for k, v in config.items() if k != "name"}
        for key in (*given, *fixed):
            if key not in names:
                raise InvalidParameterError(
                    f"covariance {self.name!r} has no parameter {key!r}; "
                    f"its parameters are: {', '.join(names) or 'none'}"
                )
        self.values: dict[str, Any] = {**defaults, **given, **fixed}
        try:
            base = self.cls(**self.values)
            lam = np.asarray(base.eigenvalues(basis), dtype=np.float64)
        except StochShapeError as exc:
            raise type(exc)(f"covariance {self.name!r} with {self.values}: {exc}") from None
        self.start_eigenvalues = lam[self.select]
        self.scale_linear = False
        if "scale" in names and "scale" in self.values and _is_real(self.values["scale"]):
            try:
                doubled = np.asarray(
                    self.cls(**{**self.values, "scale": 2.0 * float(self.values["scale"])}).eigenvalues(basis)
                )
                self.scale_linear = bool(np.allclose(doubled, 2.0 * lam, rtol=1e-12, atol=0.0))
            except StochShapeError:
                self.scale_linear = False
        if estimate is None:
            if self.name in DEFAULT_FREE:
                wanted = list(DEFAULT_FREE[self.name])
            else:
                wanted = [k for k, v in defaults.items() if isinstance(v, float) and k != "scale"]
            if "scale" in names and not self.scale_linear and "scale" in self.values:
                wanted.append("scale")
        else:
            wanted = list(estimate)
            for key in wanted:
                if key not in names:
                    raise InvalidParameterError(
                        f"covariance {self.name!r} has no parameter {key!r} to estimate; its parameters are: "
                        f"{', '.join(names)}"
                    )
                if not _is_real(self.values.get(key)):
                    raise InvalidParameterError(
                        f"covariance.{key} = {self.values.get(key)!r} is not a real number and cannot be estimated"
                    )
        self.free = tuple(k for k in wanted if k not in fixed and not (k == "scale" and self.scale_linear))

    def parameters(self) -> list[FreeParameter]:
        """The free parameters (other than a linear scale) with their transforms."""
        out = []
        for k in self.free:
            start = float(self.values[k])
            if k == "scale":
                out.append(FreeParameter(f"covariance.{k}", "log", 0.0, math.inf, start))
            else:
                out.append(FreeParameter(f"covariance.{k}", "identity", -math.inf, math.inf, start))
        return out

    def eigenvalues(self, values: Mapping[str, float], *, unit_scale: bool) -> np.ndarray | None:
        """Eigenvalues of the selected elements with the free parameters at ``values``
        (and ``scale = 1`` if ``unit_scale``).

        Returns ``None`` when the constructor rejects the values or the eigenvalues are not
        finite and non-negative (the optimiser treats that as zero likelihood).
        """
        params = {**self.values, **values}
        if unit_scale:
            params["scale"] = 1.0
        try:
            lam = np.asarray(self.cls(**params).eigenvalues(self.basis), dtype=np.float64)
        except StochShapeError:
            return None
        if lam.shape != (self.basis.size,) or not np.all(np.isfinite(lam)) or np.any(lam < 0):
            return None
        return lam[self.select]

    def config(self, values: Mapping[str, float]) -> dict[str, Any]:
        """The config table of the family at ``values``."""
        from ..component import _plain

        return {"name": self.name, **{k: _plain(v) for k, v in {**self.values, **values}.items()}}


def _is_real(value: Any) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(float(value))
