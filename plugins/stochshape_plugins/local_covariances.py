"""Covariances for bases with levels and locations: a per-level decay and localised noise.

``level-decay``
    ``lambda_k = scale * f_k^(-2 alpha)`` on the levels ``>= min_level`` (zero below), with
    ``f_k`` the basis' degree-equivalent frequency: ``2**j`` at wavelet level ``j``, so
    ``lambda_j = scale * 2^(-2 j alpha)``, and ``l + 1`` at harmonic degree ``l``, where it
    is the ``sobolev`` law with ``nu = alpha``. With ``~F^2`` elements below frequency ``F``
    the series ``sum_k lambda_k f_k^(2 nu)`` converges for ``nu < alpha - 1``: samples lie
    in ``H^nu`` for ``nu < alpha - 1``, capped by the basis' smoothness (``1/2`` for the
    HEALPix wavelets; Cohen 2003 for the norm equivalence behind it).

``localised``
    ``lambda_k = base_k * a(omega_k)^2``: the eigenvalues of a base covariance times the
    square of a weight ``a`` at each element's location ``omega_k``. The weight is a
    function on the sphere (``weight``: a callable, or ``"module:function"`` in a config),
    or regions given by centres on the sphere with a smooth fall-off
    (:func:`region_weight`). Only bases whose elements have locations can carry it
    (wavelets, not spherical harmonics). For a bounded weight that is not zero
    everywhere, the regularity is the base's.

The regions themselves (weights on the sphere, and regions of a mesh turned into
parameters) are in :mod:`stochshape_plugins.regions`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np

from stochshape import Basis, Covariance, hookimpl
from stochshape.errors import (
    IncompatibleComponentsError,
    InputError,
    InvalidParameterError,
    StochShapeError,
)
from stochshape.validation import as_array, as_unit_points, function_parameter, int_parameter, real_parameter

from .covariances import REFERENCE_TRACE, default_scale
from .regions import region_weight

__all__ = ["DEFAULT_BASE", "LevelDecay", "Localised"]

class _ReadOnly(dict):
    """A read-only config table on its way through pickle (restored as a ``MappingProxyType``)."""


#: The default scale of :class:`LevelDecay`: the default noise level (see :mod:`stochshape_plugins.covariances`).
LEVEL_DECAY_SCALE = default_scale(lambda f: f ** (-2.0 * 2.0))
#: The frequencies of the default bases with locations (``healpix-haar`` and ``wavelet`` at level 3): 12
#: elements at frequency 1, then ``36 * 4**(j - 1)`` at ``2**j`` on levels 1 to 3.
LOCATED_FREQUENCIES = np.concatenate([np.ones(12), *(np.full(36 * 4 ** (j - 1), 2.0**j) for j in (1, 2, 3))])
#: The scale of :data:`DEFAULT_BASE`: the default noise level on the default bases with locations.
LOCALISED_SCALE = REFERENCE_TRACE / float(np.sum(LOCATED_FREQUENCIES ** (-2.0 * 2.0)))
#: The default base covariance of :class:`Localised` (a read-only config table): ``level-decay``
#: with the default noise level on the default bases with locations (spherical harmonics carry none).
DEFAULT_BASE: Mapping[str, Any] = MappingProxyType({"name": "level-decay", "scale": LOCALISED_SCALE})


class LevelDecay(Covariance):
    """``lambda_k = scale * f_k^(-2 alpha)`` for elements of level ``>= min_level``, else 0.

    For wavelets (``f = 2**j``) this is ``scale * 2^(-2 j alpha)``, constant on each level;
    for spherical harmonics (``f = l + 1``) it equals ``sobolev`` with ``nu = alpha``.

    Parameters
    ----------
    alpha : decay exponent ``>= 0``; samples lie in ``H^nu`` for ``nu < alpha - 1``
        (capped by the basis' smoothness, ``1/2`` for Haar).
    scale : positive factor (the variance of a level-0 coefficient per unit time); the
        default gives the default run's noise level on the default basis (see
        :mod:`stochshape_plugins.covariances`).
    min_level : levels below it get eigenvalue 0: it removes the coarse (for wavelets
        face-sized) elements, which matters under a :class:`Localised` weight, since an
        element's variance spreads over its whole support.
    """

    name = "level-decay"
    check_params = ({}, {"alpha": 1.5, "scale": 0.5, "min_level": 1})
    invalid_params = (
        {"alpha": -1.0},
        {"alpha": "2"},
        {"scale": 0.0},
        {"scale": math.inf},
        {"min_level": -1},
        {"min_level": 1.5},
    )

    def __init__(self, *, alpha: float = 2.0, scale: float = LEVEL_DECAY_SCALE, min_level: int = 0) -> None:
        real_parameter(alpha, "alpha", low=0.0)
        real_parameter(scale, "scale", low=0.0, low_open=True)
        int_parameter(min_level, "min_level", low=0)
        self.alpha = alpha
        self.scale = scale
        self.min_level = min_level

    def check_compatible(self, basis: Basis) -> None:
        top = int(np.max(basis.levels))
        if top < self.min_level:
            raise IncompatibleComponentsError(
                f"{self.describe()} gives every element of {basis.describe()} eigenvalue 0: its levels end at "
                f"{top}, below min_level={self.min_level}; lower min_level or use a finer basis"
            )

    def eigenvalues(self, basis: Basis) -> np.ndarray:
        f = np.asarray(basis.frequencies, dtype=np.float64)
        lam = float(self.scale) * f ** (-2.0 * float(self.alpha))
        lam[np.asarray(basis.levels) < self.min_level] = 0.0
        return lam

    def regularity(self, basis: Basis | None = None) -> float:
        nu = float(self.alpha) - 1.0
        return nu if basis is None else min(nu, basis.smoothness)


class Localised(Covariance):
    """``lambda_k = base_k * a(omega_k)^2``: noise whose amplitude depends on where an element sits.

    Parameters
    ----------
    base : the covariance whose eigenvalues are weighted, as a config table
        ``{"name": ..., **params}`` (default :data:`DEFAULT_BASE`, ``level-decay`` with
        the scale :data:`LOCALISED_SCALE` that gives the default bases with locations the
        default noise level)
        or, in Python, a :class:`~stochshape.Covariance` instance (then :meth:`to_config`
        cannot be written to a file).
    weight : the amplitude ``a`` as a function of unit vectors ``(n, 3) -> (n,)``: a
        callable, or a ``"package.module:function"`` reference (the form a config can
        hold); ``""`` (the default) for none. Exclusive with ``centres``.
    centres : region centres ``[[x, y, z], ...]`` on the sphere (normalised here), empty by
        default; the weight is then :func:`region_weight`: ``inside`` within ``radius`` of
        a centre, ``outside`` beyond ``radius + falloff``, smooth in between.
    radius : region radius in radians, in ``(0, pi]`` (default 0.5, about 29 degrees).
    falloff : width in radians of the smooth transition, in ``[0, pi]`` (default 0.25;
        ``0`` gives a sharp edge).
    inside, outside : the weight ``a`` inside and outside the regions, ``>= 0``
        (defaults 1 and 0.1: a variance ratio of 100 far from the edge).

    With neither ``weight`` nor ``centres`` the weight is 1 and the covariance is its base.

    The element's location is its centre (:attr:`~stochshape.Basis.locations`); an
    element's variance spreads over its whole support, so the contrast between inside
    and outside is sharp only for elements smaller than the region (see ``min_level`` of
    :class:`LevelDecay`). Regularity: the base's, for a bounded weight (the series
    ``sum lambda_k a_k^2 f_k^(2 nu)`` is at most ``max a^2`` times the base's and at least
    ``min a^2`` times it); for the HEALPix wavelets, below ``H^(1/2)`` only.
    """

    name = "localised"
    check_params = (
        {"centres": [[0.0, 0.0, 1.0]], "radius": 0.6},
        {"weight": "stochshape_plugins.regions:northern_cap", "base": {"name": "level-decay", "alpha": 1.5}},
        {},
    )
    invalid_params = (
        {"centres": [[0.0, 0.0, 0.0]]},
        {"centres": [[1.0, 0.0]]},
        {"centres": [[0.0, 0.0, 1.0]], "radius": 0.0},
        {"centres": [[0.0, 0.0, 1.0]], "radius": 4.0},
        {"centres": [[0.0, 0.0, 1.0]], "falloff": -0.1},
        {"falloff": None},
        {"centres": [[0.0, 0.0, 1.0]], "inside": -1.0},
        {"centres": [[0.0, 0.0, 1.0]], "weight": "stochshape_plugins.regions:northern_cap"},
        {"weight": "no_such_module_xyz:f"},
        {"weight": "stochshape_plugins.local_covariances:no_such_function"},
        {"weight": "not a reference"},
        {"weight": 3.0},
        {"base": {"alpha": 2.0}},
        {"base": {"name": "no-such-covariance"}},
        {"base": {"name": "level-decay", "alpha": -1.0}},
        {"base": "level-decay"},
    )

    def __init__(
        self,
        *,
        base: Mapping[str, Any] | Covariance = DEFAULT_BASE,
        weight: str | Callable[[np.ndarray], np.ndarray] = "",
        centres: Sequence[Sequence[float]] = (),
        radius: float = 0.5,
        falloff: float = 0.25,
        inside: float = 1.0,
        outside: float = 0.1,
    ) -> None:
        self._base = _build_base(base)
        has_weight = not (isinstance(weight, str) and weight == "")
        has_centres = not (isinstance(centres, (list, tuple)) and len(centres) == 0)
        if has_weight and has_centres:
            raise InvalidParameterError("give either weight (a function) or centres (regions), not both")
        self._weight_function = _check_weight(weight) if has_weight else None
        self._centres = _check_centres(centres) if has_centres else None
        real_parameter(radius, "radius", low=0.0, high=math.pi, low_open=True)
        real_parameter(falloff, "falloff", low=0.0, high=math.pi)
        real_parameter(inside, "inside", low=0.0)
        real_parameter(outside, "outside", low=0.0)
        self.base = base
        self.weight = weight
        self.centres = centres
        self.radius = radius
        self.falloff = falloff
        self.inside = inside
        self.outside = outside

    def __getstate__(self) -> dict[str, Any]:
        # pickle cannot copy a read-only mapping (the default base): send it as a dict
        state = dict(self.__dict__)
        if isinstance(state["base"], MappingProxyType):
            state["base"] = _ReadOnly(state["base"])
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        if isinstance(state["base"], _ReadOnly):
            state["base"] = MappingProxyType(dict(state["base"]))
        self.__dict__.update(state)

    @property
    def base_covariance(self) -> Covariance:
        """The base covariance (built from :attr:`base`)."""
        return self._base

    def weight_values(self, points: np.ndarray) -> np.ndarray:
        """The weight ``a`` at unit vectors ``points (n, 3)``: ``(n,)`` finite values."""
        pts = as_unit_points(points)
        if self._weight_function is not None:
            try:
                a = np.asarray(self._weight_function(pts), dtype=np.float64)
            except StochShapeError:
                raise
            except Exception as exc:
                raise InputError(f"the weight function {self.weight!r} failed on {pts.shape[0]} points: {exc}") from exc
            if a.shape != (pts.shape[0],) or not np.all(np.isfinite(a)):
                raise InputError(
                    f"the weight function {self.weight!r} must return {pts.shape[0]} finite values for points of "
                    f"shape {pts.shape}, got shape {a.shape}"
                    + ("" if a.shape != (pts.shape[0],) else " with NaN or infinite entries")
                )
            return a
        if self._centres is None:
            return np.ones(pts.shape[0])
        return region_weight(
            pts,
            self._centres,
            radius=float(self.radius),
            falloff=float(self.falloff),
            inside=float(self.inside),
            outside=float(self.outside),
        )

    def check_compatible(self, basis: Basis) -> None:
        if basis.locations is None:
            raise IncompatibleComponentsError(
                f"covariance {self.name!r} weights each element by its location, but the elements of "
                f"{basis.describe()} "
                "have no location (they are global); use a basis with localised elements such as 'healpix-haar' "
                "or 'wavelet', or a covariance that depends on levels only such as 'level-decay'"
            )
        self._base.check_compatible(basis)

    def eigenvalues(self, basis: Basis) -> np.ndarray:
        self.check_compatible(basis)
        lam = np.asarray(self._base.eigenvalues(basis), dtype=np.float64)
        a = self.weight_values(np.asarray(basis.locations))
        return lam * a * a

    def regularity(self, basis: Basis | None = None) -> float:
        return float(self._base.regularity(basis))


def _build_base(base: Mapping[str, Any] | Covariance) -> Covariance:
    if isinstance(base, Covariance):
        return base
    if not isinstance(base, Mapping) or not isinstance(base.get("name"), str):
        raise InvalidParameterError(
            f"base must be a covariance config table such as {{'name': 'level-decay', 'alpha': 2.0}} "
            f"(or a Covariance instance), got {base!r}"
        )
    from stochshape.errors import UnknownComponentError
    from stochshape.registry import active_registry

    try:
        return active_registry().from_config("covariance", base)  # type: ignore[return-value]
    except UnknownComponentError as exc:
        raise InvalidParameterError(f"base: {exc}") from None
    except InvalidParameterError as exc:
        raise InvalidParameterError(f"base {dict(base)!r}: {exc}") from None


def _check_weight(weight: object) -> Callable:
    if isinstance(weight, str):
        return function_parameter(weight, "weight")
    if callable(weight):
        return weight
    raise InvalidParameterError(
        f"weight must be a function of (n, 3) unit vectors or a 'package.module:function' reference, got {weight!r}"
    )


def _check_centres(centres: object) -> np.ndarray:
    try:
        c = as_array(centres, "centres", shape=(None, 3))
    except InputError as exc:
        raise InvalidParameterError(f"centres must be a list of [x, y, z] points: {exc}") from None
    if c.shape[0] == 0:
        raise InvalidParameterError("centres must hold at least one [x, y, z] point")
    norm = np.linalg.norm(c, axis=1)
    if np.any(norm <= 1e-12):
        raise InvalidParameterError(f"centre {int(np.argmin(norm))} is the zero vector; give a direction")
    return c / norm[:, None]


@hookimpl
def register_covariances():
    return [LevelDecay, Localised]
