"""The coarse-to-fine schedule: from the base tetrahedron to the input mesh, level by level.

Levels are undone one round at a time (:mod:`.insertion`); the map is relaxed whenever the number
of vertices has grown by :data:`GROWTH` since the last relaxation (after every round on small
meshes), and at the finest level. A relaxation of a level with fewer than :data:`GLOBAL_BELOW`
triangles starts with Gauss-Newton steps of the whole map (:mod:`.gauss_newton`), which are cheap
there; every relaxation ends with sweeps of vertex-by-vertex Newton steps (:mod:`.local`), at
most :data:`GLOBAL_SWEEPS` of them after Gauss-Newton steps.

Energies per level (:mod:`.energy`): targets from the hierarchy's masses (the input's triangle
areas at the finest level); the solid-angle energy while triangles are large (fewer than
:data:`FLAT_FROM` of them), the chord-area energy after; the conformal term measured against
equilateral triangles on coarse levels and against the input's triangles at the finest.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from stochshape.speed import SPDFactor

from .density_step import density_step, log_ratios
from .energy import Energy, reference_cotangents
from .gauss_newton import Assembler, gauss_newton
from .hierarchy import Hierarchy, Round
from .insertion import insert_round, place_tetrahedron
from .local import Stars, relax
from .topology import own_vertices

__all__ = ["coarse_to_fine", "level_energy", "GROWTH", "GLOBAL_BELOW", "FLAT_FROM"]

#: Relax when the vertex count has grown by this factor since the last relaxation.
GROWTH = 1.6
#: ... and after every round while the mesh has fewer triangles than this.
RELAX_EVERY_BELOW = 200
#: Levels with fewer triangles than this start each relaxation with Gauss-Newton steps.
GLOBAL_BELOW = 6000
#: Gauss-Newton steps per relaxation of a coarse level.
COARSE_ITERATIONS = 3
#: The most sweeps after them (the global steps have done the long-range work; the sweeps only
#: even out the triangles, and on a small level their cost is mostly per-call overhead).
GLOBAL_SWEEPS = 2
#: Levels with at least this many triangles use the chord-area energy.
FLAT_FROM = 100
#: Weight of the flat energy's guard term on the intermediate levels, and during the finest level's
#: global corrections (lighter there: it would otherwise hold back the long triangles where limbs join).
GUARD = 1.0
FINAL_GUARD = 0.1
#: Weight of the conformal term on the levels below the finest.
COARSE_CONFORMAL = 0.03
#: Gauss-Newton steps and smooth corrections per cycle at the finest level.
CYCLE_ITERATIONS = 10
CYCLE_DENSITY_STEPS = 3
#: The finest level's Gauss-Newton steps factor their Hessian once every this many steps.
FINE_REFACTOR_EVERY = 3
#: Cycles at the finest level start without Gauss-Newton steps (smooth corrections and sweeps
#: only, far cheaper on large meshes); Gauss-Newton steps join from the first cycle that lowers
#: the mean |log ratio| by less than this fraction.
SMOOTH_GAIN = 0.2
#: The most cycles at the finest level.
MAX_CYCLES = 40
#: Factor by which the conformal weight falls from one cycle to the next.
WEIGHT_DECAY = 3.0
#: Cycles stop when one lowers the mean |log ratio| by less than this fraction.
MIN_GAIN = 0.005


def quantised(x: np.ndarray) -> np.ndarray:
    """``x`` rounded to 30 significant bits: the same numbers whatever round-off a rigid motion of
    the input brought, so that the optimisation on the sphere repeats bit for bit."""
    mantissa, exponent = np.frexp(x)
    return np.ldexp(np.round(mantissa * 2.0**30) / 2.0**30, exponent)


def level_energy(
    targets: np.ndarray, faces: np.ndarray, reference: np.ndarray | None, conformal: float, *, final: bool
) -> Energy:
    """The energy of one level: normalised targets, kind, guard and conformal term."""
    t = quantised(targets / targets.sum())
    t = t / t.sum()
    cot = quantised(reference_cotangents(reference, faces))
    kind = "flat" if final or len(faces) >= FLAT_FROM else "solid"
    return Energy(targets=t, kind=kind, guard=GUARD, conformal=conformal, cot=cot)


def coarse_to_fine(
    hierarchy: Hierarchy,
    vertices: np.ndarray,
    areas: np.ndarray,
    *,
    conformal: float,
    iterations: int,
    sweeps: int,
    tolerance: float,
    callback: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
    stage: Callable[[str], None] = lambda text: None,
) -> np.ndarray:
    """Embed the hierarchy on the sphere, level by level, and return the points ``(V, 3)``.

    Parameters
    ----------
    hierarchy : the input mesh's hierarchy (:func:`.hierarchy.build_hierarchy`).
    vertices : (V, 3) the input (unit area), for the finest level's reference triangles.
    areas : (F,) the input's triangle areas, the finest level's targets.
    conformal : weight of the conformal term at the start of the finest level's corrections (the
        coarser levels use :data:`COARSE_CONFORMAL`).
    iterations : the most Gauss-Newton steps at the finest level.
    sweeps : vertex-by-vertex sweeps per relaxation.
    tolerance : the finest level stops its global corrections once the mean ``|log(area ratio)|``
        is at most this.
    callback : called as ``callback(round index, points, faces)`` after each relaxation.
    stage : called with a short description of each level's work as it starts (progress).

    Every step keeps the map an embedding of the current level, so the result is one of the
    input (each accepted move and placement keeps all incident triangles positively oriented).
    """
    n = len(vertices)
    pos = np.zeros((n, 3))
    pos[:, 2] = 1.0  # a placeholder until each vertex is inserted
    place_tetrahedron(pos, hierarchy.base_faces)
    rounds = hierarchy.rounds
    if not rounds:  # the input is a tetrahedron
        energy = level_energy(areas, hierarchy.base_faces, vertices, conformal, final=True)
        _finish(pos, hierarchy.base_faces, energy, iterations, sweeps, tolerance, conformal, stage)
        return pos
    last = count = 4
    for j in range(len(rounds) - 1, -1, -1):
        final = j == 0
        stage(f"embedding level {len(rounds) - j} of {len(rounds)} ({count + len(rounds[j].removed)} vertices)")
        # the level's own vertices, numbered in order: a coarse level's work then scales with its
        # size, not the input's, and every number is what it would be on the whole array
        ids, rnd = _own_vertices(rounds[j])
        level = pos[ids]
        energy = level_energy(areas if final else rnd.targets, rnd.faces, vertices[ids] if final else None,
                              conformal if final else COARSE_CONFORMAL, final=final)
        insert_round(level, rnd, energy, len(ids))
        count += len(rnd.removed)
        relaxed = True
        if final:
            _finish(level, rnd.faces, energy, iterations, sweeps, tolerance, conformal, stage, ids)
        elif count >= GROWTH * last or len(rnd.faces) < RELAX_EVERY_BELOW:
            level_sweeps = sweeps
            if len(rnd.faces) < GLOBAL_BELOW:
                level[:] = gauss_newton(level, rnd.faces, energy, iterations=COARSE_ITERATIONS)
                level_sweeps = min(sweeps, GLOBAL_SWEEPS)
            relax(level, Stars.of(rnd.faces, len(ids), ids=ids), energy, level_sweeps)
            last = count
        else:
            relaxed = False
        pos[ids] = level
        if relaxed and callback is not None:
            callback(j, pos, rounds[j].faces)
    return pos


def _own_vertices(rnd: Round) -> tuple[np.ndarray, Round]:
    """The vertices ``ids`` (ascending) of a round's finer mesh, and the round with vertex ``ids[i]`` numbered ``i``."""
    ids, local = own_vertices(rnd.faces)
    return ids, Round(faces=local[rnd.faces], targets=rnd.targets, removed=local[rnd.removed],
                      partner=local[rnd.partner])


def _finish(
    pos: np.ndarray,
    faces: np.ndarray,
    energy: Energy,
    iterations: int,
    sweeps: int,
    tolerance: float,
    conformal: float,
    stage: Callable[[str], None] = lambda text: None,
    ids: np.ndarray | None = None,
) -> None:
    """The finest level: sweeps, then cycles of global corrections until the areas are close enough.

    A cycle is :data:`CYCLE_DENSITY_STEPS` smooth corrections (:mod:`.density_step`, sharing one
    pair of factorisations) and two sweeps, preceded, once the cycles without them gain less than
    :data:`SMOOTH_GAIN`, by up to :data:`CYCLE_ITERATIONS` Gauss-Newton steps (one factorisation per
    :data:`FINE_REFACTOR_EVERY` steps), which stop once the areas are within ``tolerance``; the
    smooth corrections are then left out. The conformal term has weight ``conformal * min(1,
    tolerance / error)`` in the first cycle (``error`` the mean ``|log ratio|`` when the level
    starts) and a third of the previous weight in each next one (0 once it falls below 3e-4): the
    map keeps as much conformality as the area tolerance allows. Cycles stop when the mean
    ``|log ratio|`` is at most ``tolerance``; when a cycle with Gauss-Newton steps and without
    conformal term gains less than :data:`MIN_GAIN`; when ``iterations`` Gauss-Newton steps have
    been spent, or after :data:`MAX_CYCLES` cycles; ``iterations = 0`` skips them. A last round
    of sweeps follows unless the areas are already within the tolerance. ``ids`` numbers the
    level's vertices in the input (:meth:`.local.Stars.of`).
    """
    stars = Stars.of(faces, len(pos), ids=ids)
    relax(pos, stars, energy, max(1, sweeps // 2))
    energy.guard = FINAL_GUARD
    assembler: Assembler | None = None
    hessian: SPDFactor | None = None  # the last Gauss-Newton factorisation, whose analysis the next reuses
    current = float(np.abs(log_ratios(pos, faces, energy.targets)).mean())
    budget = iterations
    # far from the tolerance, start with a proportionally lighter conformal term
    weight = conformal * min(1.0, tolerance / current) if current > 0 else conformal
    newton = False
    cycles = 0
    factors: dict = {}

    def within(p: np.ndarray) -> bool:  # the Gauss-Newton steps stop once the areas meet the tolerance
        return float(np.abs(log_ratios(p, faces, energy.targets)).mean()) <= tolerance

    while budget > 0 and cycles < MAX_CYCLES and current > tolerance:
        cycles += 1
        stage(f"correcting areas, cycle {cycles} (mean |log area ratio| {current:.3f}, target {tolerance:g})")
        energy.conformal = weight
        if newton:
            steps = min(CYCLE_ITERATIONS, budget)
            budget -= steps
            assembler = assembler or Assembler(faces, len(pos))
            info: dict = {}
            pos[:] = gauss_newton(pos, faces, energy, iterations=steps, assembler=assembler,
                                  refactor_every=FINE_REFACTOR_EVERY, done=within, info=info, factor=hessian)
            hessian = info["factor"]
        factors["current"] = False  # the points have moved: factor again, on the same analyses
        # smooth corrections only while the areas are off by more than the tolerance (once the
        # Gauss-Newton steps have met it, the sweeps alone even out the triangles)
        for _ in range(0 if newton and within(pos) else CYCLE_DENSITY_STEPS):
            pos[:] = density_step(pos, faces, energy, factors)[0]
        relax(pos, stars, energy, 2)
        value = float(np.abs(log_ratios(pos, faces, energy.targets)).mean())
        gained = current - value
        current = value
        if value <= tolerance:
            break
        if weight > 0:
            weight = weight / WEIGHT_DECAY if weight > 3e-4 else 0.0
        elif newton and gained < MIN_GAIN * current:
            break
        if not newton and gained < SMOOTH_GAIN * (current + gained):
            newton = True
    if current > tolerance:
        relax(pos, stars, energy, sweeps)
