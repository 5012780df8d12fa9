"""Contract checks of :class:`~stochshape.basis.Basis` implementations.

A basis on the domain ``"mesh"`` is checked bound to :func:`~stochshape.testing.data.domain_mesh`,
with points on that surface where a basis on the sphere gets unit vectors.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, StochShapeError
from .data import domain_mesh, random_domain_points, random_unit_points
from .skips import CheckSkipped, applies_when

#: Largest allowed ``max |G - I|`` of the Gram matrix on the basis' own quadrature.
ORTHONORMALITY_TOL = 1e-12


#: The fix named when ``evaluate`` accepts bad points.
POINTS_HINT = "; start evaluate() with self.checked_points(points)"


def _raises_input_error(func, *args, what: str, hint: str = "") -> None:
    try:
        func(*args)
    except InputError as exc:
        assert str(exc), f"{what}: InputError without a message"
    else:
        raise AssertionError(f"{what} did not raise InputError{hint}")


def _basis(cls, params):
    """The basis to check: built from ``params``, and bound to the check mesh if it lives on a mesh."""
    b = cls(**params)
    return b.bind(*domain_mesh()) if b.domain == "mesh" else b


def check_basis_shapes(cls, params) -> None:
    """Size, levels, frequencies, locations and evaluate() have the documented shapes."""
    template = cls(**params)
    assert template.domain in ("sphere", "mesh"), f"unknown domain {template.domain!r}"
    b = _basis(cls, params)
    assert b.bound and b.size == template.size, "a bound basis must keep the size of its template"
    K = b.size
    assert isinstance(K, (int, np.integer)) and K > 0, f"size must be a positive int, got {K!r}"
    levels = np.asarray(b.levels)
    assert levels.shape == (K,) and np.issubdtype(levels.dtype, np.integer), (
        f"levels: shape {levels.shape}, {levels.dtype}"
    )
    assert np.all(np.diff(levels) >= 0), "levels must be non-decreasing"
    f = np.asarray(b.frequencies, dtype=float)
    assert f.shape == (K,) and np.all(np.isfinite(f)) and np.all(f >= 1), "frequencies must be (K,) finite and >= 1"
    loc = b.locations
    if loc is not None:
        loc = np.asarray(loc)
        assert loc.shape == (K, 3), f"locations must be (K, 3), got {loc.shape}"
        assert np.allclose(np.linalg.norm(loc, axis=1), 1.0, atol=1e-9), "locations must be unit vectors"
    pts = random_domain_points(b, 50)
    E = np.asarray(b.evaluate(pts))
    assert E.shape == (50, K), f"evaluate((50, 3)) returned shape {E.shape}, expected (50, {K})"
    assert np.all(np.isfinite(E)), "evaluate() returned non-finite values"


def check_basis_orthonormal(cls, params) -> None:
    """Gram matrix on the quadrature grid: ``max |G - I| < 1e-12``; on the sphere the weights sum to 4 pi."""
    b = _basis(cls, params)
    pts, w = b.quadrature()
    assert pts.ndim == 2 and pts.shape[1] == 3 and w.shape == (pts.shape[0],), "quadrature shapes"
    assert np.all(w > 0), "quadrature weights must be positive"
    if b.domain == "sphere":
        assert np.allclose(np.linalg.norm(pts, axis=1), 1.0, atol=1e-12), "quadrature points must be unit vectors"
        assert abs(w.sum() - 4 * np.pi) < 1e-10, f"quadrature weights sum to {w.sum()!r}, not 4 pi"
    E = np.asarray(b.evaluate(pts))
    gram = E.T @ (E * w[:, None])
    err = np.abs(gram - np.eye(b.size)).max()
    assert err < ORTHONORMALITY_TOL, f"max |G - I| = {err:.3g} exceeds {ORTHONORMALITY_TOL:g}"


def check_basis_analysis_synthesis(cls, params) -> None:
    """analyse(synthesise(c)) == c on the quadrature grid, for (K,) and (K, 3) coefficients."""
    b = _basis(cls, params)
    rng = np.random.default_rng(3)
    pts, _ = b.quadrature()
    for shape in [(b.size,), (b.size, 3)]:
        c = rng.standard_normal(shape)
        values = b.synthesise(c, pts)
        assert values.shape == (pts.shape[0], *shape[1:]), f"synthesise returned shape {values.shape}"
        back = b.analyse(values)
        err = np.abs(back - c).max()
        assert err < 1e-10, f"analyse(synthesise(c)) differs from c by {err:.3g}"


def check_basis_fit_scattered(cls, params) -> None:
    """Least squares at scattered points recovers the coefficients of a function in the span."""
    b = _basis(cls, params)
    rng = np.random.default_rng(4)
    if b.domain == "mesh":  # points inside the triangles, several per element
        scattered = random_domain_points(b, 8 * b.size, seed=4)
        c = rng.standard_normal((b.size, 3))
        err = np.abs(b.fit(scattered, b.synthesise(c, scattered)) - c).max()
        assert err < 1e-8, f"least-squares fit at scattered points is off by {err:.3g}"
        return
    pts, _ = b.quadrature()
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = 1e-3  # a small rotation keeps each point in its cell for piecewise bases
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    scattered = pts @ rot.T
    c = rng.standard_normal((b.size, 3))
    fitted = b.fit(scattered, b.synthesise(c, scattered))
    err = np.abs(fitted - c).max()
    assert err < 1e-8, f"least-squares fit at scattered points is off by {err:.3g}"


def check_basis_bad_input(cls, params) -> None:
    """NaN, non-unit (on the sphere) or wrongly shaped points and coefficients raise InputError.

    An implementation gets this by starting :meth:`~stochshape.basis.Basis.evaluate` with
    ``self.checked_points(points)``. A basis on a mesh also refuses, with InputError, to
    evaluate before it is bound.
    """
    b = _basis(cls, params)
    pts = random_domain_points(b, 5)
    nan = pts.copy()
    nan[2, 1] = np.nan
    _raises_input_error(b.evaluate, nan, what="evaluate() with a NaN point", hint=POINTS_HINT)
    _raises_input_error(b.evaluate, pts[:, :2], what="evaluate() with (n, 2) points", hint=POINTS_HINT)
    if b.domain == "sphere":
        _raises_input_error(b.evaluate, 2 * pts, what="evaluate() with points off the sphere", hint=POINTS_HINT)
    else:
        _raises_input_error(cls(**params).evaluate, pts, what="evaluate() of a basis not bound to a mesh")
    _raises_input_error(b.synthesise, np.zeros(b.size + 1), pts, what="synthesise() with K + 1 coefficients")
    _raises_input_error(b.analyse, np.zeros(3), what="analyse() with the wrong number of values")


def _no_with_size(cls, params=None) -> str | None:
    try:
        cls.with_size(1)
    except NotImplementedError:
        return f"basis {cls.name!r} does not implement with_size"
    return None


#: Sizes at which ``with_size`` is checked.
WITH_SIZE_PROBES = range(1, 301)


@applies_when(_no_with_size)
def check_basis_with_size(cls, params) -> None:
    """``with_size(n)`` gives the smallest member with at least ``n`` elements.

    Over ``n = 1..300``: each ``with_size(n)`` is a member of at least ``n`` elements, a
    member's own size gives it back, and no size seen for another ``n`` lies in
    ``[n, with_size(n).size)`` (a smaller member would have been enough).
    """
    reason = _no_with_size(cls)
    if reason:
        raise CheckSkipped(reason)
    sizes = {}
    for n in WITH_SIZE_PROBES:
        b = cls.with_size(n)
        assert isinstance(b, cls) and b.size >= n, f"with_size({n}) gave {b!r} of size {b.size}"
        sizes[n] = b.size
    members = sorted(set(sizes.values()))
    for size in members:
        assert cls.with_size(size).size == size, f"with_size({size}) of a member's own size gave another size"
    for n, size in sizes.items():
        smaller = [m for m in members if n <= m < size]
        assert not smaller, f"with_size({n}) has {size} elements, but a member of {smaller[0]} elements exists"


def _no_transform(cls, params=None) -> str | None:
    if not cls.has_transform:
        return f"basis {cls.name!r} has no fast transform (has_transform is False)"
    return None


@applies_when(_no_transform)
def check_transform_matches_matrix(cls, params) -> None:
    """A fast transform (``has_transform``) gives the matrix path's values, within the synthesis tolerance.

    ``transform_synthesis(c, points)`` must equal ``c @ evaluate(points).T`` to
    :data:`stochshape.synthesis.TRANSFORM_TOLERANCE` of the values' scale
    (``sqrt(K)`` times the coefficients' largest entry), on scattered points, for several
    functions at once (the simulator may take either path).
    """
    reason = _no_transform(cls)
    if reason:
        raise CheckSkipped(reason)
    from ..synthesis import TRANSFORM_TOLERANCE

    b = cls(**params)
    try:
        b.check_transform()
    except StochShapeError as exc:
        raise CheckSkipped(f"the transform of {b.describe()} cannot run here: {exc}") from None
    pts = random_unit_points(97)
    c = np.random.default_rng(5).standard_normal((4, b.size))
    fast = np.asarray(b.transform_synthesis(c, pts))
    assert fast.shape == (4, pts.shape[0]), f"transform_synthesis returned shape {fast.shape}, expected (4, 97)"
    slow = c @ np.asarray(b.evaluate(pts)).T
    err = float(np.max(np.abs(fast - slow)))
    size = float(np.max(np.abs(c)))
    assert err <= TRANSFORM_TOLERANCE * size * max(1.0, np.sqrt(b.size)), (
        f"transform_synthesis differs from the matrix product by {err:.3g} "
        f"(allowed {TRANSFORM_TOLERANCE:g} of the coefficients' size)"
    )


CHECKS = (
    check_transform_matches_matrix,
    check_basis_shapes,
    check_basis_orthonormal,
    check_basis_analysis_synthesis,
    check_basis_fit_scattered,
    check_basis_bad_input,
    check_basis_with_size,
)
