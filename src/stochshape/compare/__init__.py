"""Reconstruction error of every basis at equal coefficient budgets.

For each input — an analytic function on the sphere, or a mesh mapped by each
parameterisation that accepts it — and each registered basis that can be built at a
given size (:meth:`~stochshape.Basis.with_size`), the input is encoded once with enough
elements for the largest budget and rebuilt from ``K`` coefficients in two ways:

* ``linear``: the first ``K`` elements, in the basis' order (coarse levels first);
* ``best``: the ``K`` largest coefficients, by energy summed over the columns.

Errors (the fields of :class:`ComparisonRow`):

* ``rel_l2``: the relative ``L^2(S^2)`` error ``||s - s_K|| / ||s||``. For a function,
  on a Gauss–Legendre reference grid of degree ``reference_degree`` (the same grid for
  every basis; coefficients are the grid's quadrature of ``<f, e_k>``). For a mesh, the
  shape function is known at the mapped vertices only: the norm is the discrete one with
  the vertices' spherical areas as weights (:func:`~stochshape.encoding.vertex_weights`),
  of the shape centred at its weighted mean, so translations do not count.
* ``rms``, ``chamfer`` and ``hausdorff`` (meshes only; ``nan`` for functions): the RMS
  vertex distance and the symmetric mean and largest surface distances of
  :func:`~stochshape.metrics.reconstruction_error`, relative to the mesh's bounding-box
  diagonal.
* ``encode_s`` and ``decode_s``: seconds spent fitting the coefficients (once per input,
  map and basis; the map itself is not counted) and rebuilding at that budget.

For a mesh the basis is not orthonormal at the scattered vertices, so each budget's
elements (the first ``K``, or the ``K`` of largest energy in the fit with every element)
are fitted on their own by the same weighted least squares, rather than truncated from
the full fit (which, where a map leaves parts of the sphere without vertices, can be far
worse than either).

A mesh with ``V`` vertices determines at most about ``V`` coefficients, so for a mesh each
basis is used at the budgets whose basis has at most ``V / 2`` elements, and the
encoding carries the tiny ridge of every mesh encoding (:data:`~stochshape.leastsquares.RIDGE`):
a map that squeezes thin parts of a mesh leaves regions of the sphere without vertices,
where no coefficient is determined. Plugins installed later take part without any change
here, as long as their basis implements ``with_size``.

A basis of the mesh itself (:attr:`~stochshape.Basis.domain` ``"mesh"``, such as
``manifold-harmonics``) is measured with the parameterisations of that domain (``intrinsic``,
the map of the mesh onto itself): its elements are bound to each mesh
(:meth:`~stochshape.Basis.bind`) and fitted at the vertices with the basis' own quadrature
weights (the mesh's lumped masses), so ``rel_l2`` is then the relative ``L^2`` error on the
surface, at the same budgets ``K`` as the bases of the sphere. Every other pairing of a basis
and a map (or a function) of different domains is an ``other-domain`` skip.

A parameterisation that only chooses among the others
(:attr:`~stochshape.parameterisation.Parameterisation.selector`, ``auto``) adds no map of
its own: it is fitted on each mesh and recorded as a :class:`MapChoice` naming the measured
map whose points it gave (its rows are that map's) and its reason.

Every combination of input, map, basis, budget and mode that is not measured is
recorded as a :class:`SkippedRow` with its cause (one of :data:`SKIP_CAUSES`) and the
reason in words, so :class:`Comparison` accounts for the whole grid. The files of a
comparison (tables, figures) are written by :func:`write_results`
(:mod:`stochshape.compare.report`).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..basis import Basis
from ..encoding import vertex_weights
from ..errors import FoldedMapError, InvalidParameterError, MeshError, NumericalError
from ..geometry import gauss_legendre_grid
from ..leastsquares import RIDGE, normal_equations, solve_normal_equations
from ..metrics import reconstruction_error
from ..registry import Registry
from ..validation import int_parameter
from .results import ALL, MEASURES, MODES, SKIP_CAUSES, Comparison, ComparisonRow, MapChoice, SkippedRow

__all__ = [
    "ALL",
    "BUDGETS",
    "MEASURES",
    "MODES",
    "SKIP_CAUSES",
    "Comparison",
    "ComparisonRow",
    "MapChoice",
    "SkippedRow",
    "sphere_functions",
    "comparison_bases",
    "compare_reconstruction",
    "write_results",
]

#: The default coefficient budgets.
BUDGETS: tuple[int, ...] = (16, 64, 256, 1024, 4096)
#: Reference grid points evaluated at a time (bounds the memory of the basis values).
REFERENCE_BLOCK = 2**24

SphereFunction = Callable[[np.ndarray], np.ndarray]


def sphere_functions() -> dict[str, SphereFunction]:
    """Analytic test functions on the sphere, of decreasing smoothness.

    * ``smooth``: three Gaussian bumps, ``sum_j exp(-|omega - a_j|^2 / 0.3)`` (analytic);
    * ``kink``: a cone, ``|omega . a|`` (continuous, with a kink along a great circle);
    * ``edge``: the indicator of a spherical cap of angular radius 0.6 (a sharp edge).
    """
    a = np.array([[0.0, 0.0, 1.0], [0.8, 0.6, 0.0], [-0.36, 0.48, -0.8]])
    axis = np.array([0.48, -0.6, 0.64])

    def smooth(p):
        return np.exp(-((p[:, None, :] - a[None]) ** 2).sum(axis=2) / 0.3).sum(axis=1)

    def kink(p):
        return np.abs(p @ axis)

    def edge(p):
        return (p @ axis > math.cos(0.6)).astype(np.float64)

    return {"smooth": smooth, "kink": kink, "edge": edge}


def comparison_bases(registry: Registry, size: int) -> dict[str, Basis]:
    """Every registered basis that can be built with at least ``size`` elements, by name."""
    out = {}
    for name in registry.names("basis"):
        try:
            out[name] = registry.get("basis", name).with_size(size)
        except (NotImplementedError, InvalidParameterError):  # no size parameter, or too large
            continue
    return out


@dataclass(frozen=True)
class _BasisPlan:
    """A basis at the budgets it takes part in for one input, and the budgets it misses.

    ``basis`` is built for the largest usable budget (``None`` if there is none);
    ``missing`` holds ``(K or ALL, cause, reason)``.
    """

    name: str
    basis: Basis | None
    budgets: tuple[int, ...]
    missing: tuple[tuple[int | str, str, str], ...]

    def skips(self, input: str, kind: str, parameterisation: str) -> list[SkippedRow]:
        """The budgets this basis misses, as records for one input and map."""
        return [SkippedRow(input, kind, parameterisation, self.name, K, ALL, cause, reason)
                for K, cause, reason in self.missing]


def _plan_basis(cls: type[Basis], budgets: Sequence[int], vertices: int | None) -> _BasisPlan:
    """Size ``cls`` for each budget; for a mesh of ``vertices`` vertices, at most ``V / 2`` elements."""
    name = cls.name
    missing: list[tuple[int | str, str, str]] = []
    usable, basis = [], None
    if vertices is None and cls.domain != "sphere":
        return _BasisPlan(name, None, (), ((ALL, "other-domain", f"{name!r} lives on a mesh, not on the sphere"),))
    for K in budgets:
        try:
            sized = cls.with_size(K)
        except NotImplementedError as exc:
            return _BasisPlan(name, None, (), ((ALL, "no-size", f"{name!r} cannot be built with a given size: {exc}"),))
        except InvalidParameterError as exc:
            missing.append((K, "no-size", f"no {name!r} basis holds {K} elements: {exc}"))
            continue
        if vertices is not None and sized.size > vertices // 2:
            reason = (f"the {name!r} basis for K = {K} has {sized.size} elements, "
                      f"more than V/2 = {vertices // 2} for a mesh of {vertices} vertices")
            missing.append((K, "too-few-vertices", reason))
            continue
        usable.append(K)
        basis = sized
    return _BasisPlan(name, basis, tuple(usable), tuple(missing))


def _masks(coef: np.ndarray, budgets: Sequence[int], per_column: bool) -> list[tuple[int, str, np.ndarray]]:
    """``(K, mode, keep)`` for each budget and mode; ``keep`` is a boolean ``(K_total, m)`` mask.

    ``best`` keeps the largest coefficients of each column (``per_column``) or by energy
    summed over the columns (the three coordinates of a shape).
    """
    n, m = coef.shape
    energy = coef**2 if per_column else np.repeat((coef**2).sum(axis=1, keepdims=True), m, axis=1)
    order = np.argsort(-energy, axis=0, kind="stable")  # (n, m)
    out = []
    for K in budgets:
        linear = np.zeros((n, m), dtype=bool)
        linear[:K] = True
        best = np.zeros((n, m), dtype=bool)
        np.put_along_axis(best, order[:K], True, axis=0)
        out += [(K, "linear", linear), (K, "best", best)]
    return out


def _reference_residuals(basis: Basis, coefficients: np.ndarray, pts, w, values) -> np.ndarray:
    """``sum_q w_q (f - s)^2`` on the reference grid for each column of ``coefficients (K, S m)``."""
    m = values.shape[1]
    step = max(256, REFERENCE_BLOCK // max(basis.size, coefficients.shape[1]))
    out = np.zeros(coefficients.shape[1])
    for a in range(0, len(pts), step):
        b = slice(a, a + step)
        r = np.tile(values[b], coefficients.shape[1] // m) - basis.synthesise(coefficients, pts[b])
        out += w[b] @ r**2
    return out


def _compare_functions(
    functions: Mapping[str, SphereFunction], basis: Basis, budgets: Sequence[int], degree: int
) -> list[ComparisonRow]:
    """Rows for analytic functions in one basis.

    The coefficients estimate the ``L^2`` projection in two ways: the basis' own analysis
    of the function sampled on its quadrature grid (exact for functions in the span, the
    right choice for bases of piecewise-constant functions), and the reference grid's
    quadrature of ``<f, e_k>`` (accurate for smooth bases, whose own grid aliases what
    lies beyond their band). For each function the estimate that reconstructs it better
    on the reference grid, with every coefficient kept, is used.
    """
    pts, w = gauss_legendre_grid(degree)
    values = np.stack([f(pts) for f in functions.values()], axis=1)  # (Q, m)
    m = values.shape[1]
    start = time.perf_counter()
    own_pts, _ = basis.quadrature()
    own = basis.analyse(np.stack([f(own_pts) for f in functions.values()], axis=1))
    step = max(256, REFERENCE_BLOCK // basis.size)
    ref = np.zeros((basis.size, m))
    for a in range(0, len(pts), step):
        ref += basis.evaluate(pts[a : a + step]).T @ (w[a : a + step, None] * values[a : a + step])
    full = _reference_residuals(basis, np.concatenate([own, ref], axis=1), pts, w, values).reshape(2, m)
    coef = np.where(full[0] <= full[1], own, ref)
    encode_s = time.perf_counter() - start
    masks = _masks(coef, budgets, per_column=True)
    start = time.perf_counter()
    kept = np.concatenate([np.where(keep, coef, 0.0) for _, _, keep in masks], axis=1)  # (K_total, S m)
    residual = _reference_residuals(basis, kept, pts, w, values)
    decode_s = (time.perf_counter() - start) / len(masks)
    rel = np.sqrt(residual.reshape(len(masks), m) / (w @ values**2))
    return [
        ComparisonRow(name, "function", "-", basis.name, basis.size, K, mode, float(rel[i, j]),
                      math.nan, math.nan, math.nan, encode_s, decode_s)
        for i, (K, mode, _) in enumerate(masks)
        for j, name in enumerate(functions)
    ]


def _compare_mesh(
    name: str,
    vertices: np.ndarray,
    faces: np.ndarray,
    mapped: tuple[str, np.ndarray],
    basis: Basis,
    budgets: Sequence[int],
    samples: int,
) -> tuple[list[ComparisonRow], list[SkippedRow]]:
    """Rows for a mesh in one basis and map, each budget's elements refitted (module docstring).

    A singular fit is recorded as a skip: of every budget if it is the fit with every
    element, else of that budget and mode.
    """
    param_name, points = mapped
    start = time.perf_counter()
    E = np.asarray(basis.evaluate(points))
    w = vertex_weights(points, faces) if basis.domain == "sphere" else basis.quadrature()[1]
    gram, rhs = normal_equations(E, w, vertices)
    gram[np.diag_indices_from(gram)] += RIDGE
    what = f"{len(vertices)} mapped vertices do not determine the {{}} coefficients of {basis.describe()}"
    try:
        coef = solve_normal_equations(gram, rhs, what=what.format(basis.size))
    except NumericalError as exc:
        return [], [SkippedRow(name, "mesh", param_name, basis.name, ALL, ALL, "fit-singular", str(exc))]
    encode_s = time.perf_counter() - start
    centred = vertices - (w @ vertices) / w.sum()
    norm = float(w @ (centred**2).sum(axis=1))
    rows, skipped = [], []
    for K, mode, keep in _masks(coef, budgets, per_column=False):
        start = time.perf_counter()
        idx = np.flatnonzero(keep[:, 0])
        try:
            part = solve_normal_equations(gram[np.ix_(idx, idx)], rhs[idx], what=what.format(idx.size))
        except NumericalError as exc:
            skipped.append(SkippedRow(name, "mesh", param_name, basis.name, K, mode, "fit-singular", str(exc)))
            continue
        rebuilt = E[:, idx] @ part
        decode_s = time.perf_counter() - start
        err = reconstruction_error(vertices, faces, rebuilt, n_samples=samples)
        rel = math.sqrt(float(w @ ((vertices - rebuilt) ** 2).sum(axis=1)) / norm)
        rows.append(ComparisonRow(name, "mesh", param_name, basis.name, basis.size, K, mode,
                                  rel, err.rms, err.chamfer, err.hausdorff, encode_s, decode_s))
    return rows, skipped


def compare_reconstruction(
    meshes: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    functions: Mapping[str, SphereFunction] | None = None,
    *,
    budgets: Sequence[int] = BUDGETS,
    registry: Registry | None = None,
    reference_degree: int = 191,
    surface_samples: int = 20000,
    allow_folds: bool = False,
    progress: bool = False,
) -> Comparison:
    """Compare every registered basis (and parameterisation, for meshes) at each budget.

    Parameters
    ----------
    meshes : ``{name: (vertices, faces)}``; none by default.
    functions : ``{name: f}`` with ``f((n, 3) unit vectors) -> (n,)``; by default
        :func:`sphere_functions`. Give ``{}`` for none.
    budgets : coefficient counts ``K`` (sorted, duplicates removed).
    registry : where the bases and parameterisations come from (the installed plugins
        by default).
    reference_degree : degree of the Gauss–Legendre reference grid for functions.
    surface_samples : area-uniform samples per surface for the Chamfer and Hausdorff
        distances (:func:`~stochshape.metrics.reconstruction_error`).
    allow_folds : also encode meshes through maps that fold triangles (by default such a
        mesh and map are skipped, with the fold count in the reason).
    progress : show a progress bar (tqdm) on standard error; skips of a whole map or fit
        are also printed there.

    Returns
    -------
    Comparison
        ``rows``: one :class:`ComparisonRow` per input x parameterisation x basis x K x
        mode measured; ``skipped``: a :class:`SkippedRow` with its cause and reason for
        every other combination: a parameterisation that rejects a mesh or whose map
        folds (every basis, budget and mode of that mesh and map), a basis that cannot be
        built at a budget or, for a mesh, has more than ``V / 2`` elements there, and a
        singular fit.
    """
    budgets = sorted({int(k) for k in budgets})
    if not budgets or budgets[0] < 1:
        raise InvalidParameterError(f"budgets must be positive integers, got {budgets!r}")
    int_parameter(reference_degree, "reference_degree", low=1, high=2000)
    int_parameter(surface_samples, "surface_samples", low=1)
    reg = registry if registry is not None else Registry()
    funcs = sphere_functions() if functions is None else dict(functions)
    meshes = dict(meshes or {})
    classes = [reg.get("basis", n) for n in reg.names("basis")]
    # a parameterisation that only chooses among the others (auto) adds no map of its own
    params = [reg.create("parameterisation", n) for n in reg.names("parameterisation")
              if not reg.get("parameterisation", n).selector]
    selectors = [reg.create("parameterisation", n) for n in reg.names("parameterisation")
                 if reg.get("parameterisation", n).selector]
    function_plans = [_plan_basis(cls, budgets, None) for cls in classes] if funcs else []
    mesh_plans = {m: [_plan_basis(cls, budgets, len(v)) for cls in classes] for m, (v, _) in meshes.items()}
    bar = _progress(_count_tasks(function_plans, mesh_plans, len(params)) + len(meshes) * len(selectors), progress)
    rows: list[ComparisonRow] = []
    skipped: list[SkippedRow] = []
    choices: list[MapChoice] = []
    for plan in function_plans:
        skipped += [s for f in funcs for s in plan.skips(f, "function", "-")]
        if plan.basis is not None:
            bar.set_description(f"functions / {plan.name}")
            rows += _compare_functions(funcs, plan.basis, plan.budgets, reference_degree)
            bar.update()
    for mname, (v, f) in meshes.items():
        plans = mesh_plans[mname]
        fitted: dict[str, np.ndarray] = {}  # the points of every map that fitted, folded or not
        for param in params:
            bar.set_description(f"{mname} / {param.name}")
            try:
                mapped = _map_points(param, v, f, allow_folds, fitted)
            except (MeshError, NumericalError) as exc:
                cause = "map-folds" if isinstance(exc, FoldedMapError) else "map-refused"
                skipped.append(SkippedRow(mname, "mesh", param.name, ALL, ALL, ALL, cause, str(exc)))
                bar.write(f"skipped {mname} / {param.name}: {exc}")
                bar.update(sum(p.basis is not None for p in plans))
                continue
            for plan in plans:
                if plan.basis is not None and plan.basis.domain != param.domain:
                    reason = (
                        f"{plan.name!r} lives on the {plan.basis.domain}, "
                        f"the {param.name!r} map on the {param.domain}"
                    )
                    skipped.append(SkippedRow(mname, "mesh", param.name, plan.name, ALL, ALL, "other-domain", reason))
                    bar.update()
                    continue
                skipped += plan.skips(mname, "mesh", param.name)
                if plan.basis is None:
                    continue
                bar.set_description(f"{mname} / {param.name} / {plan.name}")
                try:
                    basis = plan.basis.bind(v, f)  # a basis of the mesh itself takes its elements
                except (MeshError, NumericalError) as exc:
                    skipped.append(SkippedRow(mname, "mesh", param.name, plan.name, ALL, ALL, "map-refused", str(exc)))
                    bar.update()
                    continue
                new_rows, new_skips = _compare_mesh(mname, v, f, mapped, basis, plan.budgets, surface_samples)
                rows += new_rows
                skipped += new_skips
                for s in new_skips:
                    bar.write(f"skipped {mname} / {param.name} / {plan.name} (K = {s.K}, {s.mode}): {s.reason}")
                bar.update()
        for selector in selectors:
            bar.set_description(f"{mname} / {selector.name}")
            choices.append(_choice(mname, selector, v, f, fitted))
            bar.update()
    bar.close()
    return Comparison(
        rows=tuple(rows),
        skipped=tuple(skipped),
        budgets=tuple(budgets),
        functions=tuple(funcs),
        meshes=tuple(meshes),
        bases=tuple(cls.name for cls in classes),
        parameterisations=tuple(p.name for p in params),
        choices=tuple(choices),
    )


def _count_tasks(
    function_plans: Sequence[_BasisPlan], mesh_plans: Mapping[str, list[_BasisPlan]], n_params: int
) -> int:
    """Fits to run: one per basis for the functions, one per mesh, map and basis."""
    built = sum(p.basis is not None for p in function_plans)
    return built + n_params * sum(p.basis is not None for plans in mesh_plans.values() for p in plans)


def _map_points(
    param, vertices: np.ndarray, faces: np.ndarray, allow_folds: bool, fitted: dict[str, np.ndarray] | None = None
) -> tuple[str, np.ndarray]:
    """``(name, points)`` of a mesh's map; a map that folds raises unless ``allow_folds``.

    The points of a map that fits (folded or not) are also put in ``fitted``, by name.
    """
    smap = param.fit(vertices, faces)
    if fitted is not None:
        fitted[param.name] = smap.points
    if smap.folding is not None and not allow_folds:
        raise FoldedMapError(
            f"{smap.folding.replace('the map', f'the {param.name!r} map', 1)}, so the shape cannot be encoded "
            "through it (include it with --allow-folds)"
        )
    return param.name, smap.points


def _choice(
    name: str, selector, vertices: np.ndarray, faces: np.ndarray, fitted: Mapping[str, np.ndarray]
) -> MapChoice:
    """The measured map whose points ``selector`` gives for a mesh, and the selector's reason."""
    try:
        smap = selector.fit(vertices, faces)
    except (MeshError, NumericalError) as exc:
        return MapChoice(name, selector.name, "", f"refused: {exc}")
    points = np.asarray(smap.points)
    chosen = next((n for n, p in fitted.items() if p.shape == points.shape and np.array_equal(p, points)), "")
    return MapChoice(name, selector.name, chosen, smap.quality.summary())


class _NoProgress:
    """The interface of the tqdm bar used here, doing nothing."""

    def set_description(self, text: str) -> None:
        pass

    def update(self, n: int = 1) -> None:
        pass

    def write(self, text: str) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, enabled: bool):
    """A tqdm bar on standard error, or :class:`_NoProgress`."""
    if not enabled:
        return _NoProgress()
    from tqdm import tqdm

    return tqdm(total=total, unit="fit")


def write_results(
    result: Comparison, out: str | os.PathLike, *, formats: Sequence[str] = ("png", "pdf", "svg")
) -> dict[str, Path]:
    """Write the tables and figures of a comparison into the folder ``out``.

    See :func:`stochshape.compare.report.write_results`, which this calls.
    """
    from .report import write_results as write

    return write(result, out, formats=formats)
