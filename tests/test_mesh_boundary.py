"""A run checks its mesh once and measures each geometric quantity once.

Parameterisations and bases take the checked :class:`~stochshape.mesh.Mesh` (``fit(mesh)``,
``bind(mesh)``); these tests count, with the checks and the geometry wrapped wherever they
were imported, what one ``Simulator.run`` and one ``stochshape simulate`` compute.
"""

from __future__ import annotations

import collections
import sys
import warnings

import numpy as np
import pytest
from conftest import mesh_path

from stochshape import Simulator, cli, geometry, meshcheck, validation
from stochshape.errors import FoldWarning
from stochshape.mesh import Mesh
from stochshape.parameterisation import Parameterisation, SphericalMap
from stochshape.registry import default_registry
from stochshape.shapes import builtin

#: What is counted: (module, function) pairs, by what they compute.
COUNTED = {
    "vertices": [(validation, "as_vertices"), (meshcheck, "_vertices")],
    "faces": [(validation, "as_faces")],
    "solid_angles": [(geometry, "solid_angles")],
    "face_areas": [(geometry, "face_areas")],
}

CONFIGS = {
    "radial": {},
    "conformal": {"parameterisation": {"name": "conformal"}},
    "intrinsic": {"parameterisation": {"name": "intrinsic"}, "basis": {"name": "manifold-harmonics", "n_modes": 16}},
    "radial-ou": {"process": {"name": "ou"}},
}


@pytest.fixture
def counts(monkeypatch):
    """Counts of each quantity (and, under ``(name, id(first argument))``, per array it was computed for)."""
    reg = default_registry()
    for kind in ("basis", "parameterisation"):  # import the plugins, so that their names are wrapped too
        for name in ("radial", "conformal", "intrinsic") if kind == "parameterisation" else ("manifold-harmonics",):
            reg.get(kind, name)
    tally: collections.Counter = collections.Counter()
    seen: list = []  # the first arguments, held so that no two of them share an id

    def wrapped(what, fn):
        def counting(*args, **kwargs):
            tally[what] += 1
            if args:
                tally[what, id(args[0])] += 1
                seen.append(args[0])
            return fn(*args, **kwargs)

        return counting

    for what, functions in COUNTED.items():
        for owner, attr in functions:
            original = getattr(owner, attr)
            wrapper = wrapped(what, original)
            for module in list(sys.modules.values()):
                names = getattr(module, "__dict__", None) or {}
                for key, value in list(names.items()):
                    if value is original:
                        monkeypatch.setattr(module, key, wrapper)
    return tally


@pytest.mark.parametrize("case", sorted(CONFIGS))
def test_a_run_checks_its_mesh_once(case, counts):
    v, f = builtin("blob")
    sim = Simulator.from_config(CONFIGS[case])
    counts.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FoldWarning)
        traj = sim.run(v, f, steps=3, seed=0)
        _ = traj.vertices, traj.map.quality, traj.map.folding, traj.start_coefficients
    assert counts["vertices"] == 1, f"vertices checked {counts['vertices']} times in one run"
    assert counts["faces"] == 1, f"faces checked {counts['faces']} times in one run"
    if traj.map.domain == "sphere":  # the map's solid angles: for its folds, its quality and the encoding's weights
        assert counts["solid_angles", id(traj.map.points)] == 1
    if case == "radial":
        assert counts["solid_angles"] == 1
    if case == "intrinsic":  # the mesh's moments give both the basis' unit and the run's frame
        assert counts["face_areas"] == 1
    if case == "conformal":  # the mesh's areas at unit scale serve both the map's normalised copy and its quality
        assert counts["face_areas"] == 5, "moments, the mesh at unit scale, two fold counts and the quality's chords"


@pytest.mark.parametrize("case", ["radial", "intrinsic"])
def test_simulate_checks_its_mesh_once(case, counts, tmp_path, capsys):
    args = ["simulate", "builtin:blob", "--steps", "3", "--out", str(tmp_path / "run"), "--no-render", "--quiet"]
    if case == "intrinsic":
        args += ["--parameterisation", "intrinsic", "--basis", "manifold-harmonics", "--set", "basis.n_modes=16"]
    counts.clear()
    assert cli.main(args) == 0
    assert counts["vertices"] == 1, f"vertices checked {counts['vertices']} times in one simulate"
    assert counts["faces"] == 1, f"faces checked {counts['faces']} times in one simulate"
    if case == "radial":  # the fold check and the quality report share the map's solid angles
        assert counts["solid_angles"] == 1
    else:
        assert counts["face_areas"] == 1


def test_simulate_checks_a_mesh_file_once(counts, tmp_path, capsys):
    """A file's mesh is checked once: its defects are described from the checked Mesh."""
    path = mesh_path("spot.obj")
    if path is None:
        pytest.skip("test mesh spot.obj is not available")
    args = ["simulate", str(path), "--parameterisation", "intrinsic", "--basis", "manifold-harmonics",
            "--set", "basis.n_modes=8", "--steps", "2", "--out", str(tmp_path / "run"), "--no-render", "--quiet"]
    counts.clear()
    assert cli.main(args) == 0
    assert (counts["vertices"], counts["faces"]) == (1, 1)


def test_fit_takes_a_mesh_or_arrays_alike():
    v, f = builtin("ellipsoid")
    mesh = Mesh(v, f)
    for name in ("radial", "conformal", "intrinsic"):
        p = default_registry().from_config("parameterisation", {"name": name})
        # the same map, to the rounding of the memory layout (a Mesh is laid out by column; arrays keep theirs)
        assert np.allclose(p.fit(mesh).points, p.fit(v, f).points, rtol=0, atol=1e-12), name
        assert np.array_equal(p.fit(mesh).points, p.fit(np.asfortranarray(v), f).points), name
        assert p.fit(mesh).faces is mesh.faces  # the checked arrays travel on


class EarlierForm(Parameterisation):
    """A plugin written for the earlier signature ``fit(self, vertices, faces)``."""

    name = "earlier-form"

    def fit(self, vertices, faces):
        v = np.asarray(vertices, dtype=np.float64)
        d = v - v.mean(axis=0)
        return self.make_map(v, np.asarray(faces), d)


def test_a_plugin_of_the_earlier_form_still_runs():
    v, f = builtin("ellipsoid")
    p = EarlierForm()
    mesh = Mesh(v, f)
    assert np.array_equal(p.fit(mesh).points, p.fit(mesh.vertices, mesh.faces).points)  # handed the mesh's arrays
    sim = Simulator.from_config({})
    sim = Simulator(sim.basis, p, sim.covariance, sim.process)
    traj = sim.run(v, f, steps=2, seed=0)
    assert isinstance(traj.map, SphericalMap) and np.isfinite(traj.vertices).all()
