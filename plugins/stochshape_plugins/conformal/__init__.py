"""The ``conformal`` parameterisation: a conformal map of a closed genus-0 mesh onto the sphere.

A conformal map preserves angles, so the sphere's harmonics see the surface without the
shear that radial projection brings, and, unlike radial projection, it is a bijection
for any closed genus-0 surface, star-shaped or not. Methods:

* ``"choi"`` (default): Choi, Lam & Lui (2015), "FLASH": two sparse Laplace solves
  (:mod:`.flash`);
* ``"cmcf"``: conformalized mean-curvature flow, Kazhdan, Solomon & Ben-Chen (2012)
  (:mod:`.cmcf`), several times slower and nearly insensitive to small mesh changes;

both followed by Möbius balancing (Baden, Crane & Kazhdan 2018, :mod:`.mobius`). The
mesh is checked first (:func:`stochshape.meshcheck.check_mesh`): an open, non-manifold,
disconnected, inconsistently wound or higher-genus mesh raises a
:class:`~stochshape.errors.MeshError` subclass that says what to do.

The map returned never folds a triangle (by the test of
:func:`stochshape.quality.map_quality`): a few folds from near-degenerate triangles are
untangled locally and verified (:mod:`.untangle`); a mesh whose thin parts crowd the
conformal map below what double precision can orient (:mod:`.folds`) raises
:class:`~stochshape.errors.FoldedMapError`, which names the ``area-preserving``
parameterisation as the remedy.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from stochshape import Parameterisation, SphericalMap, hookimpl
from stochshape.mesh import Mesh
from stochshape.validation import bool_parameter, choice_parameter, int_parameter, real_parameter

from .pipeline import LAPLACIAN_CHOICES, METHODS, conformal_map

__all__ = ["Conformal", "conformal_map", "register_parameterisations"]


class Conformal(Parameterisation):
    """Conformal map of a closed genus-0 mesh onto the unit sphere.

    Parameters
    ----------
    method : ``"choi"`` (Choi, Lam & Lui 2015) or ``"cmcf"`` (Kazhdan, Solomon & Ben-Chen 2012).
    laplacian : ``"auto"`` (cotangent; then intrinsic Delaunay, a verified local repair,
        and Tutte's graph Laplacian while a triangle folds), ``"cotan"``,
        ``"intrinsic-delaunay"`` or ``"uniform"`` (Tutte: not conformal).
    balance : Möbius balancing (Baden, Crane & Kazhdan 2018), on by default.
    align : rotate the sphere to line up with the mesh, so the map rotates with it.
    south_fraction : fraction of vertices fixed in Choi's south-pole correction, in (0, 0.5].
    cmcf_step : time step of the flow for a unit-area surface, > 0.
    cmcf_iterations : most flow steps, in [1, 10000].
    cmcf_tol : flow stopping tolerance, degrees of mean corner-angle change, > 0.

    The map uses the additive update rule: the shape function is the mesh itself,
    ``s(omega_i) = v_i``. See :func:`.pipeline.conformal_map` for the steps and the
    guarantees.
    """

    name: ClassVar[str] = "conformal"
    check_params = (
        {},
        {"method": "cmcf"},
        {"balance": False, "align": False},
        {"laplacian": "intrinsic-delaunay", "south_fraction": 0.2},
    )
    invalid_params = (
        {"method": "lscm"},
        {"laplacian": "tutte"},
        {"laplacian": None},
        {"balance": "yes"},
        {"align": 1},
        {"south_fraction": 0.0},
        {"south_fraction": 0.9},
        {"cmcf_step": -0.1},
        {"cmcf_iterations": 0},
        {"cmcf_tol": float("nan")},
    )

    def __init__(
        self,
        *,
        method: str = "choi",
        laplacian: str = "auto",
        balance: bool = True,
        align: bool = True,
        south_fraction: float = 0.1,
        cmcf_step: float = 0.1,
        cmcf_iterations: int = 100,
        cmcf_tol: float = 1e-2,
    ) -> None:
        choice_parameter(method, "method", METHODS)
        choice_parameter(laplacian, "laplacian", LAPLACIAN_CHOICES)
        bool_parameter(balance, "balance")
        bool_parameter(align, "align")
        real_parameter(south_fraction, "south_fraction", low=0.0, high=0.5, low_open=True)
        real_parameter(cmcf_step, "cmcf_step", low=0.0, low_open=True)
        int_parameter(cmcf_iterations, "cmcf_iterations", low=1, high=10000)
        real_parameter(cmcf_tol, "cmcf_tol", low=0.0, low_open=True)
        self.method = method
        self.laplacian = laplacian
        self.balance = balance
        self.align = align
        self.south_fraction = south_fraction
        self.cmcf_step = cmcf_step
        self.cmcf_iterations = cmcf_iterations
        self.cmcf_tol = cmcf_tol

    def fit(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> SphericalMap:
        """Map the mesh; raises a :class:`~stochshape.errors.MeshError` subclass for unsuitable meshes.

        Parameters
        ----------
        mesh : a :class:`~stochshape.mesh.Mesh`, or the vertices (V, 3);
        faces : (F, 3), with vertices (not with a Mesh).

        Returns
        -------
        SphericalMap with ``points`` (V, 3) and its quality report, additive update rule;
        no triangle folds.

        Raises
        ------
        stochshape.errors.FoldedMapError
            When no map tried is free of folds (a mesh with long thin parts: use the
            ``area-preserving`` parameterisation); see :func:`.pipeline.conformal_map`.
        """
        mesh = Mesh.of(mesh, faces, order="K")  # arrays are checked here, once
        points = conformal_map(mesh, **self.get_params())
        return self.make_map(mesh.vertices, mesh.faces, points, mesh=mesh)


@hookimpl
def register_parameterisations():
    return [Conformal]
