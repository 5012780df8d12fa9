"""What a reconstruction comparison measured: its rows, its skips and the names of its measures.

:mod:`stochshape.compare` computes a :class:`Comparison`; :mod:`stochshape.compare.report`
and :mod:`stochshape.compare.figures` write it. The values live here, apart from both, so
that neither writer imports the module that computes them.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ALL", "MEASURES", "MODES", "SKIP_CAUSES", "Comparison", "ComparisonRow", "MapChoice", "SkippedRow"]

#: How ``K`` coefficients are chosen.
MODES: tuple[str, ...] = ("linear", "best")
#: The error measures of a row, by field name; functions have ``rel_l2`` only.
MEASURES: dict[str, str] = {
    "rel_l2": "relative L2 error",
    "rms": "RMS vertex distance",
    "chamfer": "Chamfer distance",
    "hausdorff": "Hausdorff distance",
}
#: Why a combination was not measured (:attr:`SkippedRow.cause`):
#:
#: * ``map-refused``: the parameterisation rejects the mesh (a
#:   :class:`~stochshape.errors.MeshError`, such as a conformal map of a genus-1 mesh, or a
#:   :class:`~stochshape.errors.NumericalError` of the map);
#: * ``map-folds``: the map folds triangles (:class:`~stochshape.errors.FoldedMapError`),
#:   and folds are not allowed;
#: * ``too-few-vertices``: the basis holding the budget has more than ``V / 2`` elements;
#: * ``no-size``: the basis cannot be built with that many elements (``with_size``
#:   raises);
#: * ``fit-singular``: the least-squares fit is singular;
#: * ``other-domain``: the basis and the input live on different domains (a basis of the
#:   mesh itself and a function of the sphere, or a map to the sphere; a basis of the
#:   sphere and the map of a mesh onto itself).
SKIP_CAUSES: tuple[str, ...] = (
    "map-refused", "map-folds", "too-few-vertices", "no-size", "fit-singular", "other-domain",
)
#: Stands for every basis, budget or mode in a :class:`SkippedRow`.
ALL = "all"

@dataclass(frozen=True)
class ComparisonRow:
    """One measurement: an input, a map, a basis, a budget and a mode (module docstring)."""

    input: str
    kind: str  # "function" or "mesh"
    parameterisation: str  # "-" for functions
    basis: str
    basis_size: int
    K: int
    mode: str
    rel_l2: float
    rms: float
    chamfer: float
    hausdorff: float
    encode_s: float
    decode_s: float


@dataclass(frozen=True)
class SkippedRow:
    """Combinations that were not measured, and why.

    Attributes
    ----------
    input, kind, parameterisation : as in :class:`ComparisonRow` (``"-"`` for functions).
    basis, K, mode : the basis, budget and mode left out, or :data:`ALL` for every one.
    cause : one of :data:`SKIP_CAUSES`.
    reason : the reason in words (the message of the error that caused it).
    """

    input: str
    kind: str
    parameterisation: str
    basis: str
    K: int | str
    mode: str
    cause: str
    reason: str

    def covers(self, input: str, parameterisation: str, basis: str, K: int, mode: str) -> bool:
        """Whether this skip leaves out the combination ``(input, parameterisation, basis, K, mode)``."""
        return (
            (self.input, self.parameterisation) == (input, parameterisation)
            and self.basis in (ALL, basis)
            and self.K in (ALL, K)
            and self.mode in (ALL, mode)
        )


@dataclass(frozen=True)
class MapChoice:
    """The map a selector parameterisation (``auto``) gave for a mesh: its rows are that map's.

    A selector only chooses among the other maps
    (:attr:`~stochshape.parameterisation.Parameterisation.selector`), so it adds no
    measurement of its own; the comparison fits it on each mesh and names the measured map
    whose points it gave, bit for bit.

    Attributes
    ----------
    input : the mesh.
    parameterisation : the selector's name.
    chosen : the name of the map whose points the selector gave; ``""`` if it refused the
        mesh or gave points of no map fitted here.
    reason : the selector's own account (its map's quality summary), or why it refused.
    """

    input: str
    parameterisation: str
    chosen: str
    reason: str


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare_reconstruction` measured, and what it left out.

    Attributes
    ----------
    rows : one :class:`ComparisonRow` per measured input x map x basis x K x mode.
    skipped : one :class:`SkippedRow` per combination (or group of them) not measured.
    budgets : the budgets ``K``, increasing.
    functions, meshes : the names of the inputs, in order.
    bases, parameterisations : the registered names that took part (the maps measured;
        selectors are in ``choices``).
    choices : one :class:`MapChoice` per mesh and selector parameterisation.
    """

    rows: tuple[ComparisonRow, ...]
    skipped: tuple[SkippedRow, ...]
    budgets: tuple[int, ...]
    functions: tuple[str, ...]
    meshes: tuple[str, ...]
    bases: tuple[str, ...]
    parameterisations: tuple[str, ...]
    choices: tuple[MapChoice, ...] = ()

    def skip_for(self, input: str, parameterisation: str, basis: str, K: int, mode: str) -> SkippedRow | None:
        """The record that leaves out a combination, or ``None`` if it was not skipped."""
        for skip in self.skipped:
            if skip.covers(input, parameterisation, basis, K, mode):
                return skip
        return None
