"""The ``area-preserving`` parameterisation: a bijective, area-preserving map onto the sphere.

A conformal map keeps angles but squeezes a shape's thin parts (limbs, fingers, ears) into tiny
regions of the sphere, where a truncated basis cannot resolve them and double precision cannot
keep them apart. This map instead gives every spherical triangle (its chord triangle) the same
share of the total area as the mesh triangle has of the mesh's, and it is a bijection of the
closed genus-0 surface onto the sphere by construction:

1. the mesh is simplified to a tetrahedron in rounds of independent half-edge collapses
   (:mod:`.hierarchy`);
2. the tetrahedron is put on the sphere and the rounds are undone in reverse order, each vertex
   placed inside the kernel of its ring (:mod:`.insertion`), in the manner of Praun & Hoppe
   (2003);
3. after each growth of the mesh, the area energy (:mod:`.energy`) is lowered by Gauss-Newton
   steps of the whole map (:mod:`.gauss_newton`) and sweeps of vertex-by-vertex Newton steps over
   independent sets (:mod:`.local`); both accept only moves that keep every triangle positively
   oriented;
4. the result is checked (no folded triangle, total solid angle ``4 pi``) and rotated to line up
   with the mesh.

The mesh is checked first (:func:`stochshape.meshcheck.check_mesh`): an open, non-manifold,
disconnected, inconsistently wound or higher-genus mesh raises a
:class:`~stochshape.errors.MeshError` subclass that says what to do.
"""

from __future__ import annotations

import warnings
from typing import ClassVar

import numpy as np

from stochshape import Parameterisation, SphericalMap, hookimpl
from stochshape.errors import DistortionWarning
from stochshape.mesh import Mesh
from stochshape.validation import bool_parameter, int_parameter, real_parameter

from .pipeline import area_preserving_map

__all__ = ["AreaPreserving", "area_preserving_map", "register_parameterisations"]


class AreaPreserving(Parameterisation):
    """Bijective, area-preserving map of a closed genus-0 mesh onto the unit sphere.

    Parameters
    ----------
    conformal_weight : the trade-off between area and angle distortion, in ``[0, 1]`` (default
        0.1): the weight of the energy's conformal term. 0 fits areas alone (least area
        distortion, most angle distortion); larger values give better-shaped spherical triangles
        for less area accuracy, within ``tolerance`` (docs/parameterisations.md tabulates its
        effect on the shared meshes).
    iterations : the most Gauss-Newton steps of the whole map at the finest level, in ``[0, 10000]``.
    sweeps : vertex-by-vertex relaxation sweeps per level, in ``[1, 1000]`` (at most 2 after a
        coarse level's Gauss-Newton steps).
    tolerance : the finest level's global corrections stop once the mean ``|log(area ratio)|`` is
        at most this, in ``[0, 1]`` (0: until they stop gaining).
    align : rotate the sphere to line up with the mesh, so the map rotates with it.

    The map uses the additive update rule: the shape function is the mesh itself,
    ``s(omega_i) = v_i``. See :func:`.pipeline.area_preserving_map` for the steps and guarantees.
    """

    name: ClassVar[str] = "area-preserving"
    check_params = (
        {"iterations": 3, "sweeps": 2},
        {"conformal_weight": 0.0, "iterations": 0, "sweeps": 1, "align": False},
    )
    invalid_params = (
        {"conformal_weight": -0.1},
        {"conformal_weight": 2.0},
        {"conformal_weight": float("nan")},
        {"iterations": -1},
        {"iterations": 2.5},
        {"sweeps": 0},
        {"tolerance": -0.01},
        {"tolerance": "small"},
        {"align": "yes"},
    )

    def __init__(
        self,
        *,
        conformal_weight: float = 0.1,
        iterations: int = 300,
        sweeps: int = 5,
        tolerance: float = 0.05,
        align: bool = True,
    ) -> None:
        real_parameter(conformal_weight, "conformal_weight", low=0.0, high=1.0)
        int_parameter(iterations, "iterations", low=0, high=10000)
        int_parameter(sweeps, "sweeps", low=1, high=1000)
        real_parameter(tolerance, "tolerance", low=0.0, high=1.0)
        bool_parameter(align, "align")
        self.conformal_weight = conformal_weight
        self.iterations = iterations
        self.sweeps = sweeps
        self.tolerance = tolerance
        self.align = align

    def fit(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> SphericalMap:
        """Map the mesh; raises a :class:`~stochshape.errors.MeshError` subclass for unsuitable meshes.

        Parameters
        ----------
        mesh : a :class:`~stochshape.mesh.Mesh`, or the vertices (V, 3);
        faces : (F, 3), with vertices (not with a Mesh).

        Returns
        -------
        SphericalMap with ``points`` (V, 3) and its quality report, additive update rule.
        """
        mesh = Mesh.of(mesh, faces, order="K")  # arrays are checked here, once
        points = area_preserving_map(mesh.vertices, mesh.faces, **self.get_params())
        smap = self.make_map(mesh.vertices, mesh.faces, points, mesh=mesh)
        quality = smap.quality
        if quality.area_log_mean > self.tolerance:
            warnings.warn(
                f"the area-preserving map ends at a mean |log area ratio| of {quality.area_log_mean:.3g}, above its "
                f"tolerance {self.tolerance:g} (angle error mean {quality.angle_mean:.1f} deg): its areas are not "
                "preserved as asked; repair or remesh slivers and tiny triangles, or give more iterations",
                DistortionWarning,
                stacklevel=2,
            )
        return smap


@hookimpl
def register_parameterisations():
    return [AreaPreserving]
