"""The ``auto`` parameterisation, the default: the first map that is a bijection of the mesh.

It tries, in order, ``radial`` (exact and instant, bijective on star-shaped meshes such as
the built-in blob), ``conformal`` (bijective on most closed genus-0 meshes, refused with a
:class:`~stochshape.errors.FoldedMapError` on meshes whose thin parts it crowds) and
``area-preserving`` (bijective on every closed genus-0 mesh, and the slowest), and keeps
the first whose map does not fold. Each map is built through the registry and called by
its public :meth:`~stochshape.parameterisation.Parameterisation.fit`, so ``auto`` gives
exactly what the chosen map gives alone: where radial is chosen, a run is bit for bit a
run with ``radial``.

A mesh that is not a closed genus-0 surface (a handle, a hole) has no bijective map to
the sphere. When radial folds on such a mesh, ``auto`` refuses it in one line naming
``--basis manifold-harmonics``, the basis of the mesh itself, which needs no map (a
parameterisation cannot change the basis of a run).

The map's quality report (:class:`ChoiceQuality`, ``quality.json`` of a run) says which
map was chosen and why, for example
``"radial folds 678 of 5856 triangles; conformal bijective"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np

from stochshape import MeshError, Parameterisation, SphericalMap, hookimpl
from stochshape.errors import FoldedMapError, InvalidParameterError
from stochshape.mesh import Mesh
from stochshape.meshcheck import GenusError, OpenMeshError, check_mesh
from stochshape.quality import MapQuality

__all__ = ["Auto", "ChoiceQuality", "ChosenMap", "MAPS", "register_parameterisations"]

#: The maps ``auto`` may try, in the default order.
MAPS: tuple[str, ...] = ("radial", "conformal", "area-preserving")

#: The remedy named when no map to the sphere can be bijective.
INTRINSIC_REMEDY = "use --basis manifold-harmonics, the basis of the mesh itself, which needs no map to the sphere"


@dataclass(frozen=True)
class ChoiceQuality(MapQuality):
    """A :class:`~stochshape.quality.MapQuality` report that also says which map ``auto`` chose.

    Attributes
    ----------
    map : the name of the chosen parameterisation (``"radial"``, ``"conformal"``, ...).
    choice : why, one clause per map tried, e.g. ``"radial folds 678 of 5856 triangles;
        conformal bijective"``.
    """

    map: str = ""
    choice: str = ""

    def summary(self) -> str:
        """The chosen map and why, then the report's line."""
        return f"{self.map} chosen ({self.choice}); {super().summary()}"


class ChosenMap(SphericalMap):
    """The :class:`~stochshape.parameterisation.SphericalMap` of the map ``auto`` chose.

    It holds the chosen map's arrays and update rule unchanged; its :attr:`quality` is a
    :class:`ChoiceQuality` naming the map (:attr:`chosen`) and the reason (:attr:`reason`).
    """

    chosen: str
    reason: str

    @classmethod
    def of(cls, smap: SphericalMap, chosen: str, reason: str) -> ChosenMap:
        """Wrap ``smap`` (its attributes, including measurements already made, are shared)."""
        out = cls.__new__(cls)
        out.__dict__.update(smap.__dict__)
        out.__dict__.pop("quality", None)
        out.chosen = chosen
        out.reason = reason
        return out

    @cached_property
    def quality(self) -> ChoiceQuality:  # type: ignore[override]
        base = SphericalMap.quality.func(self)  # type: ignore[attr-defined]
        return ChoiceQuality(**asdict(base), map=self.chosen, choice=self.reason)


class Auto(Parameterisation):
    """The first of ``maps`` that maps the mesh bijectively onto the sphere.

    Parameters
    ----------
    maps : the parameterisations to try, in order, each with its default parameters; a
        non-empty list of distinct names among ``"radial"``, ``"conformal"`` and
        ``"area-preserving"`` (default: all three, in that order).

    A map is taken when it does not fold (:attr:`SphericalMap.folding
    <stochshape.parameterisation.SphericalMap.folding>` is ``None``); a map that refuses
    the mesh is passed over. When none is taken, a mesh that is not a closed genus-0
    surface is refused with a :class:`~stochshape.errors.MeshError` naming
    ``--basis manifold-harmonics``; otherwise the last map's folded result is returned
    (the run then warns or refuses as for that map).
    """

    name: ClassVar[str] = "auto"
    #: It only chooses among other maps: a comparison of maps (:mod:`stochshape.compare`) leaves it out.
    selector: ClassVar[bool] = True
    check_params = ({}, {"maps": ["radial", "area-preserving"]})
    invalid_params = (
        {"maps": []},
        {"maps": ["radial", "radial"]},
        {"maps": ["tutte"]},
        {"maps": "radial"},
    )

    def __init__(self, *, maps: Sequence[str] = MAPS) -> None:
        if isinstance(maps, str) or not isinstance(maps, Sequence) or not maps:
            raise InvalidParameterError(
                f"maps must be a non-empty list of names among {', '.join(map(repr, MAPS))}, got {maps!r}"
            )
        unknown = [m for m in maps if m not in MAPS]
        if unknown or len(set(maps)) != len(maps):
            raise InvalidParameterError(
                f"maps must list distinct names among {', '.join(map(repr, MAPS))}, got {list(maps)!r}"
            )
        self.maps = maps
        from stochshape.registry import active_registry

        registry = active_registry()
        self._candidates: tuple[Parameterisation, ...] = tuple(
            registry.from_config("parameterisation", {"name": m}) for m in maps  # type: ignore[misc]
        )

    def fit(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> SphericalMap:
        """Map the mesh with the first bijective map of :attr:`maps`.

        Parameters
        ----------
        mesh : a :class:`~stochshape.mesh.Mesh`, or ``(V, 3)`` vertices with ``faces (F, 3)``
            (checked here, once, and handed to each map as the same ``Mesh``).

        Returns
        -------
        ChosenMap
            The chosen map's points and update rule; its quality report names the map and why.

        Raises
        ------
        stochshape.errors.MeshError
            When no map is bijective and the mesh is not a closed genus-0 surface: the
            message names ``--basis manifold-harmonics``.
        stochshape.errors.InputError
            For bad arrays (from the first map tried).
        """
        mesh = Mesh.of(mesh, faces, order="K")
        reasons: list[str] = []
        last: tuple[str, SphericalMap] | None = None
        checked = False
        for i, param in enumerate(self._candidates):
            if i and param.name != "radial" and not checked:  # a map of closed genus-0 surfaces comes next
                refusal = self._refusal(mesh, reasons)
                if refusal is not None:
                    raise refusal
                checked = True
            try:
                smap = param.fit(mesh)
            except FoldedMapError as exc:
                reasons.append(f"{param.name} refused ({_first_clause(exc)})")
                continue
            except MeshError as exc:
                if isinstance(exc, (GenusError, OpenMeshError)):
                    raise self._intrinsic_error(type(exc), reasons, _first_clause(exc)) from None
                raise
            folding = smap.folding
            if folding is None:
                reasons.append(f"{param.name} bijective")
                return ChosenMap.of(smap, param.name, "; ".join(reasons))
            reasons.append(folding.replace("the map", param.name, 1))
            last = (param.name, smap)
        refusal = None if checked else self._refusal(mesh, reasons)
        if refusal is not None:
            raise refusal
        if last is None:
            raise FoldedMapError(
                f"no map of {list(self.maps)!r} maps this mesh bijectively ({'; '.join(reasons)}); "
                "add 'area-preserving' to parameterisation.maps"
            )
        return ChosenMap.of(last[1], last[0], "; ".join(reasons) + f"; {last[0]} kept, though it folds")

    def _refusal(self, mesh: Mesh, reasons: list[str]) -> MeshError | None:
        """The error for a mesh with a handle or a hole (no bijective map to the sphere), or ``None``.

        Other defects are left to the maps, whose errors name their fixes.
        """
        for cls, message in check_mesh(mesh).problems("a bijective map to the sphere"):
            if cls in (GenusError, OpenMeshError):
                return self._intrinsic_error(cls, reasons, message.split(";")[0])
        return None

    @staticmethod
    def _intrinsic_error(cls: type[MeshError], reasons: list[str], problem: str) -> MeshError:
        tried = f"{'; '.join(reasons)}, and " if reasons else ""
        problem = "the " + problem if problem.startswith("mesh ") else problem
        return cls(
            f"no map to the sphere is bijective here ({tried}{problem}: conformal and area-preserving need a "
            f"closed genus-0 surface); {INTRINSIC_REMEDY}"
        )


def _first_clause(exc: Exception) -> str:
    """The first clause of an error's message, without the remedy."""
    return str(exc).split(";")[0].split(". ")[0].split(": ")[0].rstrip(".")


@hookimpl
def register_parameterisations():
    return [Auto]
