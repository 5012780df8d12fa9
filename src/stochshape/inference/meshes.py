"""A sequence of meshes of one connectivity, encoded as coefficient paths through one map.

The fit sees coefficients, so a sequence of frames ``v(t_0), ..., v(t_T)`` (the same
vertices and triangles, moving) becomes ``(T+1, K, 3)`` coefficients:

1. the **first** frame is mapped to the sphere by the parameterisation, ``omega_i``;
2. every frame is encoded through **that same map** and basis: weighted least squares
   with the spherical areas of the first frame's map (:func:`stochshape.encoding.encode_mesh`
   with the same points, weights and basis values for every frame).

Mapping each frame anew would not do: a map is defined up to a rotation and changes
with the mesh, so the coefficients would jump with the reparameterisation, a motion that
is not the shape's. With one map, the encoding is the linear map
``c(t) = G^{-1} E^T W v(t)`` (``G = E^T W E``), so frames made by the model itself through
that map, ``v(t) = v(t_0) + E D(t)``, give back ``c(t) - c(t_0) = D(t)`` exactly (up to the
tiny ridge), and the part of the mesh the truncated basis cannot represent cancels in the
increments.

**A non-bijective map** (one that folds triangles, such as radial projection of a shape
that is not star-shaped) sends several sheets of the surface to the same region of the
sphere: the shape function ``s(omega_i) = v_i`` is then multi-valued there, and least
squares returns a blend of the overlapping sheets. Motion of one sheet leaks into the
coefficients that describe the other, the residual grows, and coefficient increments of
real (not model-made) motion are no longer independent across coefficients, which the
likelihood assumes. :attr:`EncodedSequence.quality` reports the folds; use a bijective
parameterisation (``conformal``) for fitting.

**The radial update rule** (``radial`` parameterisation with ``update="radial"``) models a
deformation of the unit sphere: there the coefficients are the sphere's plus the least
squares fit of ``(v_i(t) - v_i(t_0)) / r_i``, so that the simulator's radial rule reproduces
the frames.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..basis import Basis
from ..encoding import encode_mesh, vertex_weights
from ..errors import InputError
from ..leastsquares import RIDGE
from ..mesh import Mesh
from ..parameterisation import Parameterisation, SphericalMap
from ..quality import MapQuality
from ..registry import Registry
from ..validation import as_array, as_faces, as_times, real_parameter
from .likelihood import component_config

__all__ = ["EncodedSequence", "encode_sequence"]


@dataclass(frozen=True)
class EncodedSequence:
    """Coefficient paths of a mesh sequence.

    Attributes
    ----------
    coefficients : (T+1, K, 3) coefficients of each frame, ready for
        :func:`~stochshape.inference.fit` with :attr:`times`.
    times : (T+1,) the frames' times.
    map : the :class:`~stochshape.parameterisation.SphericalMap` of the first frame, used
        for every frame.
    basis_rows : (K, V) basis values at the mapped vertices (row ``k`` is ``e_k``).
    residual : (T+1,) RMS distance between each frame and its reconstruction from the
        coefficients, relative to the bounding-box diagonal of the first frame (what the
        truncated basis cannot represent; constant in time when the motion lies in the span).
    """

    coefficients: np.ndarray
    times: np.ndarray
    map: SphericalMap
    basis_rows: np.ndarray
    residual: np.ndarray

    @property
    def quality(self) -> MapQuality:
        """The map's quality report (folded triangles, bijectivity, distortion)."""
        return self.map.quality


def encode_sequence(
    frames: np.ndarray | Sequence[np.ndarray],
    faces: np.ndarray,
    times: np.ndarray,
    *,
    basis: Basis | Mapping[str, Any] | None = None,
    parameterisation: Parameterisation | Mapping[str, Any] | None = None,
    simulator: Any = None,
    weights: str = "sphere",
    ridge: float = RIDGE,
    centre: np.ndarray | None = None,
    scale: str | float = "rms-radius",
    registry: Registry | None = None,
) -> EncodedSequence:
    """Encode frames of one mesh connectivity through one map into coefficient paths.

    Parameters
    ----------
    frames : (T+1, V, 3) vertex positions of each frame (or a sequence of ``(V, 3)`` arrays),
        in the units of the shape.
    faces : (F, 3) the triangles shared by every frame.
    times : (T+1,) strictly increasing times of the frames.
    basis, parameterisation : the components (instances or config tables), or give
        ``simulator`` (a :class:`~stochshape.Simulator`) to use its two.
    weights : quadrature weights of the encoding (:func:`stochshape.encoding.vertex_weights`),
        computed once from the first frame's map.
    ridge : Tikhonov weight added to the Gram matrix (the simulator's by default).
    centre, scale : the frame of the coefficients (additive rule): the shape function of a
        frame is ``(v - centre) / scale``. By default the first frame's own, as in a run
        (:meth:`stochshape.Simulator.measure`: its area-weighted centroid and RMS radius),
        so fitted variances are per squared RMS radius per unit time and compare with a
        run's covariance; ``scale = 1.0`` and ``centre = (0, 0, 0)`` keep the vertices'
        units. The radial rule's coefficients describe the unit sphere and have no units.
    registry : where components given as config tables are looked up.

    Returns
    -------
    EncodedSequence

    Raises
    ------
    InputError
        Frames that do not share one vertex count, NaN values, times that do not match the
        frames or do not increase.
    MeshError
        From the parameterisation, for a first frame it cannot map.
    """
    if simulator is not None:
        if basis is not None or parameterisation is not None:
            raise InputError("give either simulator or basis and parameterisation, not both")
        basis, parameterisation = simulator.basis, simulator.parameterisation
    if basis is None or parameterisation is None:
        raise InputError("encode_sequence needs a basis and a parameterisation (or a simulator)")
    reg = registry
    if not isinstance(basis, Basis):
        reg = reg if reg is not None else Registry()
        basis = reg.from_config("basis", component_config(basis, "basis"))
    if not isinstance(parameterisation, Parameterisation):
        reg = reg if reg is not None else Registry()
        parameterisation = reg.from_config("parameterisation", component_config(parameterisation, "parameterisation"))
    try:
        v = as_array(
            np.stack([np.asarray(f, dtype=np.float64) for f in frames])
            if not isinstance(frames, np.ndarray)
            else frames,
            "frames",
        )
    except ValueError as exc:
        raise InputError(f"frames must all have the same number of vertices (one connectivity): {exc}") from None
    if v.ndim != 3 or v.shape[2] != 3 or v.shape[0] < 1:
        raise InputError(f"frames must have shape (T+1, V, 3), got {v.shape}")
    t = as_times(times)
    if t.size != v.shape[0]:
        raise InputError(f"{v.shape[0]} frames but {t.size} times: give one time per frame")
    f = as_faces(faces, v.shape[1])
    smap = parameterisation.fit(v[0], f)
    basis = basis.bind(v[0], f)  # a basis on the mesh itself takes the first frame's elements
    E = basis.evaluate(smap.points)  # (V, K)
    w = vertex_weights(smap.points, f, weights, v[0]) if smap.domain == "sphere" else basis.quadrature()[1]
    gains = smap.gains(v[0])
    first = Mesh(v[0], f)
    if scale == "rms-radius":
        unit = first.rms_radius
    else:
        unit = real_parameter(scale, "scale", low=0.0, low_open=True)
    origin = first.centroid if centre is None else as_array(centre, "centre", shape=(3,))
    if gains is None:
        target = (v - origin) / unit  # the shape function of each frame, in the frame's units
    else:
        target = (v - v[0]) / gains[None, :, None]  # the sphere's displacement under the radial rule
    coef = np.stack(
        [encode_mesh(basis, frame, f, smap.points, weights=w, ridge=ridge, basis_values=E) for frame in target]
    )  # (T+1, K, 3): every frame through the first frame's map, basis values and weights
    recon = np.einsum("vk,tkc->tvc", E, coef)
    if gains is None:
        err = (origin + unit * recon) - v
    else:
        err = v[0] + gains[None, :, None] * recon - v
        coef = coef + basis.project(lambda p: p)[None]  # c(t_0) = the unit sphere, as in a run
    diag = float(np.linalg.norm(v[0].max(axis=0) - v[0].min(axis=0)))
    residual = np.sqrt(np.mean(np.sum(err * err, axis=2), axis=1)) / max(diag, np.finfo(float).tiny)
    return EncodedSequence(
        coefficients=coef, times=t, map=smap, basis_rows=np.ascontiguousarray(E.T), residual=residual
    )
