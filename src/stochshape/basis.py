"""The :class:`Basis` interface: an orthonormal family of functions on a domain (the unit sphere, or a mesh)."""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from .component import Component
from .errors import InputError
from .leastsquares import fit_coefficients
from .mesh import Mesh, accepting_mesh
from .validation import as_array, as_unit_points

__all__ = ["Basis", "ANALYSIS_BLOCK"]

#: Basis values (points x elements) evaluated at a time by :meth:`Basis.analyse`.
ANALYSIS_BLOCK = 2**24


class Basis(Component, abc.ABC):
    """An orthonormal family ``e_0, ..., e_{K-1}`` of real functions in ``L^2(S^2)``.

    ``L^2(S^2)`` carries the area measure (total ``4 pi``). Points of the sphere are unit
    vectors, arrays of shape ``(n, 3)``. Coefficients of a function are an array whose
    first axis has length ``K`` (``(K,)`` for one function, ``(K, 3)`` for a shape).

    Obligations of an implementation:

    * :attr:`size` is ``K``; :attr:`levels` gives each element's integer level (degree
      ``l`` for spherical harmonics, scale ``j`` for wavelets), non-decreasing in ``k`` so
      that the first ``K'`` elements are a coarser basis;
    * :attr:`frequencies` gives a degree-equivalent frequency ``f_k >= 1`` (``l + 1`` for
      harmonics, ``2**j`` for wavelets) such that the number of elements with frequency
      below ``F`` grows like ``F**2``; covariances use it so that a decay law means the
      same Sobolev regularity in any basis;
    * :meth:`evaluate` returns ``E[i, k] = e_k(points[i])``;
    * :meth:`quadrature` returns points and weights on which ``sum_q w_q f(x_q) g(x_q)``
      equals ``<f, g>`` exactly for every ``f, g`` in the span, so that
      :meth:`analyse` inverts :meth:`synthesise` on that grid.

    :attr:`smoothness` is the supremum of the Sobolev orders ``s`` such that every element
    lies in ``H^s`` (infinite for harmonics, ``1/2`` for Haar wavelets).

    **Domains.** :attr:`domain` says where the functions live: ``"sphere"`` (the default,
    everything above) or ``"mesh"``: the surface of the mesh a run moves, whose elements
    depend on that mesh (for example the eigenfunctions of its own Laplace–Beltrami
    operator). A basis on a mesh is a template until :meth:`bind` gives a copy bound to a
    mesh; then points are positions on that surface (``(n, 3)``, not unit vectors),
    ``L^2`` carries the surface's area measure in units of the shape's size, and
    :meth:`quadrature` is exact for products of elements on that mesh. Its :attr:`size`
    is known before binding; its levels and frequencies may change when it is bound. A
    basis on the sphere is bound to every mesh (:meth:`bind` returns it unchanged). A
    basis goes with a parameterisation of the same domain (:attr:`Parameterisation.domain
    <stochshape.parameterisation.Parameterisation.domain>`).
    """

    kind: ClassVar[str] = "basis"
    smoothness: ClassVar[float] = math.inf
    #: Where the functions live: ``"sphere"`` or ``"mesh"`` (see the class docstring).
    domain: ClassVar[str] = "sphere"
    #: Whether :meth:`transform_synthesis` is implemented (a fast transform at scattered points).
    has_transform: ClassVar[bool] = False

    @property
    @abc.abstractmethod
    def size(self) -> int:
        """The number ``K`` of basis elements."""

    @property
    @abc.abstractmethod
    def levels(self) -> np.ndarray:
        """``(K,)`` int64 level of each element, non-decreasing."""

    @property
    def frequencies(self) -> np.ndarray:
        """``(K,)`` float degree-equivalent frequency of each element; default ``levels + 1``."""
        return self.levels.astype(np.float64) + 1.0

    @property
    def locations(self) -> np.ndarray | None:
        """``(K, 3)`` unit vector at which each element is centred, or ``None`` if not local."""
        return None

    @abc.abstractmethod
    def evaluate(self, points: np.ndarray) -> np.ndarray:
        """Values of every element at the given points.

        Parameters
        ----------
        points : (n, 3) array of unit vectors.

        Returns
        -------
        (n, K) float64 array, ``E[i, k] = e_k(points[i])``.
        """

    @abc.abstractmethod
    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """A grid ``(points (Q, 3), weights (Q,))`` exact for products of elements."""

    @property
    def bound(self) -> bool:
        """Whether the elements are known: always for a basis on the sphere, after :meth:`bind` on a mesh."""
        return True

    def bound_to(self, vertices: np.ndarray, faces: np.ndarray) -> bool:
        """Whether this basis can be used on this mesh as it is (always on the sphere)."""
        return True

    def bind(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> Basis:
        """This basis on a mesh: a :class:`~stochshape.mesh.Mesh`, or ``vertices (V, 3)`` and ``faces (F, 3)``.

        A basis on the sphere returns itself. A basis on the domain ``"mesh"`` returns a
        copy with the same parameters whose elements are those of this mesh (and
        ``self`` when it is bound to it already); it raises
        :class:`~stochshape.errors.MeshError` for a mesh it cannot handle. An
        implementation takes the :class:`~stochshape.mesh.Mesh` the run checked
        (``mesh = Mesh.of(mesh, faces)``), with its cached centroid and RMS radius; one of
        the earlier form ``bind(self, vertices, faces)`` is adapted to take a Mesh too
        (deprecated).
        """
        return self

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Adapt a :meth:`bind` of the earlier form ``bind(self, vertices, faces)`` to take a Mesh alone."""
        super().__init_subclass__(**kwargs)
        if "bind" in cls.__dict__:
            cls.bind = accepting_mesh(cls.__dict__["bind"])  # type: ignore[method-assign]

    @classmethod
    def with_size(cls, size: int) -> Basis:
        """The smallest member of this family with at least ``size`` elements.

        Used to compare bases at equal coefficient budgets. Families without a size
        parameter raise ``NotImplementedError`` (the default).
        """
        raise NotImplementedError(f"{cls.__qualname__} does not say how to build it with a given size")

    def transform_synthesis(self, coefficients: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Values of many functions at scattered points by a fast transform (optional).

        Parameters
        ----------
        coefficients : (n, K) one function per row.
        points : (m, 3) unit vectors (already checked).

        Returns
        -------
        (n, m) float64 values, equal to ``coefficients @ evaluate(points).T`` within
        :data:`stochshape.synthesis.TRANSFORM_TOLERANCE` of the coefficients' size.
        Implementations set :attr:`has_transform` and :meth:`check_transform`.
        """
        raise NotImplementedError(f"{type(self).__qualname__} has no fast transform")

    def check_transform(self) -> None:
        """Raise :class:`~stochshape.errors.StochShapeError` if the transform cannot run here (a missing package)."""

    # -- derived operations -------------------------------------------------------------

    def synthesise(self, coefficients: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Values ``sum_k c_k e_k`` at the points: ``(n,)`` or ``(n, m)`` for ``(K,)`` or ``(K, m)`` input."""
        c = self._coefficients(coefficients)
        values: np.ndarray = self.evaluate(self._points(points)) @ c
        return values

    def analyse(self, values: np.ndarray) -> np.ndarray:
        """Coefficients of a function from its values at the :meth:`quadrature` points.

        Exact for functions in the span. ``values`` is ``(Q,)`` or ``(Q, m)``; returns
        ``(K,)`` or ``(K, m)``.
        """
        pts, w = self.quadrature()
        v = as_array(values, "values")
        if v.ndim not in (1, 2) or v.shape[0] != pts.shape[0]:
            raise InputError(
                f"values must have {pts.shape[0]} rows, one per quadrature point of {self.describe()}, "
                f"got shape {v.shape}"
            )
        wv = v * w if v.ndim == 1 else v * w[:, None]
        step = max(1, ANALYSIS_BLOCK // self.size)  # bounds the memory of the basis values
        out = np.zeros((self.size, *v.shape[1:]))
        for a in range(0, len(pts), step):
            out += self.evaluate(pts[a : a + step]).T @ wv[a : a + step]
        return out

    def project(self, function: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Coefficients of ``function`` (a callable of ``(Q, 3)`` unit vectors) by quadrature."""
        pts, _ = self.quadrature()
        return self.analyse(function(pts))

    def fit(
        self,
        points: np.ndarray,
        values: np.ndarray,
        weights: np.ndarray | None = None,
        ridge: float = 0.0,
    ) -> np.ndarray:
        """Weighted least-squares coefficients from values at scattered points.

        Minimises ``sum_i w_i |sum_k c_k e_k(x_i) - v_i|^2 + ridge * |c|^2`` through the
        Gram matrix (:func:`stochshape.leastsquares.fit_coefficients`, which also takes a
        Gaussian prior).

        Parameters
        ----------
        points : (n, 3) unit vectors.
        values : (n,) or (n, m) values at the points.
        weights : (n,) non-negative weights (for example the spherical area around each
            point); uniform when omitted.
        ridge : non-negative Tikhonov weight; needed when the points do not determine the
            ``K`` coefficients (fewer points than coefficients, or clustered points).

        Raises
        ------
        NumericalError
            If the normal equations are singular; the message gives the fix.
        """
        pts = self._points(points)
        w = np.ones(pts.shape[0]) if weights is None else weights
        return fit_coefficients(self, pts, values, w, ridge=ridge)

    # -- helpers for implementations ----------------------------------------------------

    def _points(self, points: np.ndarray) -> np.ndarray:
        return as_unit_points(points)

    def _coefficients(self, coefficients: np.ndarray) -> np.ndarray:
        c = as_array(coefficients, "coefficients")
        if c.ndim not in (1, 2) or c.shape[0] != self.size:
            raise InputError(
                f"coefficients must have {self.size} rows for {self.describe()} (shape (K,) or (K, m)), "
                f"got shape {c.shape}"
            )
        return c

    # -- public input checks, for implementations ---------------------------------------

    def checked_points(self, points: np.ndarray) -> np.ndarray:
        """``points`` as ``(n, 3)`` float64 unit vectors, for the start of :meth:`evaluate`.

        Raises
        ------
        InputError
            For NaN or infinite entries, a shape other than ``(n, 3)``, or points off the
            unit sphere (the contract kit's bad-input check expects exactly this).
        """
        return self._points(points)

    def checked_coefficients(self, coefficients: np.ndarray) -> np.ndarray:
        """``coefficients`` as a finite float64 ``(K,)`` or ``(K, m)`` array for this basis.

        Raises
        ------
        InputError
            For NaN or infinite entries or a first axis other than :attr:`size`.
        """
        return self._coefficients(coefficients)
