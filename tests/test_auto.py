"""The ``auto`` parameterisation, the default: the first bijective map, the reason recorded, honest refusals."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from conftest import CLOSED_GENUS0, mesh_path

from stochshape import FoldWarning, Mesh, Registry, Simulator
from stochshape.cli import main
from stochshape.config import DEFAULT_CONFIG
from stochshape.errors import FoldedMapError, InvalidParameterError
from stochshape.meshcheck import GenusError, OpenMeshError
from stochshape.shapes import torus
from stochshape.simulator import fold_remedy
from stochshape.store import load
from stochshape_plugins.auto import MAPS, ChoiceQuality, ChosenMap

REGISTRY = Registry()

#: Meshes on which radial and conformal both fail, so ``auto`` runs the area-preserving map
#: (seconds each).
AREA_PRESERVING = ("human_man.obj", "scorpion.obj")


def auto(**params):
    return REGISTRY.from_config("parameterisation", {"name": "auto", **params})


def one_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# -- the default ------------------------------------------------------------------------------


def test_auto_is_the_default_parameterisation():
    assert DEFAULT_CONFIG["parameterisation"] == {"name": "auto"}
    assert isinstance(Simulator.from_config(DEFAULT_CONFIG).parameterisation, type(auto()))


def test_the_default_run_is_bit_for_bit_an_explicit_radial_run(tmp_path):
    assert main(["simulate", "--no-render", "--quiet", "--out", str(tmp_path / "default")]) == 0
    radial_run = ["simulate", "--no-render", "--quiet", "--parameterisation", "radial", "--out", str(tmp_path / "r")]
    assert main(radial_run) == 0
    default, radial = load(tmp_path / "default"), load(tmp_path / "r")
    assert default.config["parameterisation"]["name"] == "auto"
    assert np.array_equal(default.vertices[...], radial.vertices[...])
    quality = json.loads((tmp_path / "default" / "quality.json").read_text())
    assert (quality["map"], quality["choice"]) == ("radial", "radial bijective")


# -- the choice, on every closed genus-0 mesh ---------------------------------------------------


def _closed_meshes():
    return [
        pytest.param(name, marks=pytest.mark.slow) if name in AREA_PRESERVING else name
        for name in CLOSED_GENUS0
        if mesh_path(name) is not None
    ]


@pytest.mark.parametrize("name", _closed_meshes())
def test_the_chosen_map_never_folds_on_a_closed_genus0_mesh(name, mesh):
    m = mesh(name)
    smap = auto().fit(m.vertices, m.faces)
    assert isinstance(smap, ChosenMap) and smap.chosen in MAPS
    assert smap.folds == 0 and smap.bijective and smap.folding is None
    q = smap.quality
    assert isinstance(q, ChoiceQuality) and q.n_flipped == 0 and q.bijective
    # the reason names each map tried, in order, ending with the chosen one
    clauses = q.choice.split("; ")
    assert clauses[-1] == f"{smap.chosen} bijective"
    assert [c.split()[0] for c in clauses] == list(MAPS[: MAPS.index(smap.chosen) + 1])
    if smap.chosen != "radial":  # none of these meshes is star-shaped
        assert clauses[0].startswith("radial folds ") and f"of {len(m.faces)} triangles" in clauses[0]


def test_spot_gets_the_conformal_map_and_the_reason_says_why(mesh):
    m = mesh("spot.obj")
    q = auto().fit(m.vertices, m.faces).quality
    assert (q.map, q.choice) == ("conformal", "radial folds 678 of 5856 triangles; conformal bijective")
    assert q.summary().startswith("conformal chosen (radial folds 678 of 5856 triangles; conformal bijective); 0/5856")


def test_the_chosen_map_is_the_map_alone(mesh):
    """auto adds nothing to the map it chose: points and update rule are those of the map fitted alone."""
    m = mesh("spot.obj")
    chosen = auto().fit(m.vertices, m.faces)
    alone = REGISTRY.from_config("parameterisation", {"name": "conformal"}).fit(m.vertices, m.faces)
    assert np.array_equal(chosen.points, alone.points) and chosen.update == alone.update


def test_a_default_run_on_spot_says_no_fold_and_records_the_choice(mesh_file, tmp_path, capsys):
    out = tmp_path / "spot"
    assert main(["simulate", str(mesh_file("spot.obj")), "--steps", "3", "--no-render", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "fold" not in captured.err
    assert "map (auto): conformal chosen (radial folds 678 of 5856 triangles; conformal bijective)" in captured.out
    quality = json.loads((out / "quality.json").read_text())
    assert quality["map"] == "conformal" and quality["n_flipped"] == 0


# -- meshes without a bijective map --------------------------------------------------------------


def test_a_torus_is_refused_in_one_line_naming_manifold_harmonics(capsys, tmp_path):
    v, f = torus()
    with pytest.raises(GenusError, match="genus 1") as info:
        auto().fit(v, f)
    message = str(info.value)
    assert "--basis manifold-harmonics" in message and message.startswith("no map to the sphere is bijective")
    assert "radial folds" in message
    assert main(["simulate", "builtin:torus", "--steps", "2", "--no-render", "--out", str(tmp_path / "t")]) == 1
    assert "--basis manifold-harmonics" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "t").exists()


def test_bob_is_refused_and_runs_with_the_intrinsic_basis(mesh, tmp_path, capsys):
    m = mesh("bob.obj")
    with pytest.raises(GenusError, match="--basis manifold-harmonics"):
        auto().fit(m.vertices, m.faces)
    assert main(["simulate", str(mesh_path("bob.obj")), "--basis", "manifold-harmonics", "--steps", "2",
                 "--no-render", "--out", str(tmp_path / "bob")]) == 0
    assert "fold" not in capsys.readouterr().err


def test_an_open_mesh_that_radial_folds_is_refused_naming_manifold_harmonics(mesh):
    m = mesh("spot.obj")
    with pytest.raises(OpenMeshError, match="--basis manifold-harmonics"):
        # a hole where vertex 0 and its fan of faces were
        auto().fit(m.vertices[1:], m.faces[~(m.faces == 0).any(axis=1)] - 1)


def test_an_open_mesh_that_radial_maps_one_to_one_takes_radial():
    v, f = torus()  # the outer half of a torus is star-shaped about the torus's centre
    outer = Mesh(v, f[(v[f].mean(axis=1)[:, :2] ** 2).sum(axis=1) > 1.0], repair=True)  # drops the inner vertices
    smap = auto().fit(outer)
    assert smap.chosen == "radial" and smap.folding is None


def test_a_list_of_maps_that_all_fold_keeps_the_last_and_says_so(mesh):
    m = mesh("spot.obj")
    smap = auto(maps=["radial"]).fit(m.vertices, m.faces)
    assert smap.chosen == "radial" and smap.folds == 678
    assert smap.quality.choice == "radial folds 678 of 5856 triangles; radial kept, though it folds"


def test_maps_are_tried_in_the_order_given(mesh):
    m = mesh("spot.obj")
    assert auto(maps=["conformal", "radial"]).fit(m.vertices, m.faces).quality.choice == "conformal bijective"


@pytest.mark.parametrize("maps", [[], ["radial", "radial"], ["tutte"], "radial", None])
def test_bad_lists_of_maps_are_refused(maps):
    with pytest.raises(InvalidParameterError, match="maps must"):
        auto(maps=maps)


# -- fold warnings name a remedy the mesh admits ---------------------------------------------------


def _fold_warnings(config, vertices, faces):
    sim = Simulator.from_config(config)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim.run(vertices, faces, steps=2, seed=0)
    return [str(w.message) for w in caught if issubclass(w.category, FoldWarning)]


def test_radials_fold_warning_on_a_torus_names_manifold_harmonics_not_a_map_that_refuses_it():
    v, f = torus()
    (message,) = _fold_warnings({"parameterisation": {"name": "radial", "update": "radial"}}, v, f)
    assert "--basis manifold-harmonics" in message and "genus 1" in message
    assert "area-preserving" not in message and "conformal" not in message
    # the remedy named works: the intrinsic basis runs on the torus without a fold warning
    intrinsic = {"basis": {"name": "manifold-harmonics"}, "parameterisation": {"name": "intrinsic"}}
    assert _fold_warnings(intrinsic, v, f) == []


def test_radials_fold_warning_on_a_closed_genus0_mesh_names_auto(mesh):
    m = mesh("spot.obj")
    (message,) = _fold_warnings({"parameterisation": {"name": "radial", "update": "radial"}}, m.vertices, m.faces)
    assert "folds 678 of 5856 triangles" in message and "--parameterisation auto" in message


def test_the_refusal_of_a_folded_map_names_the_remedy_the_mesh_admits(mesh):
    m = mesh("bob.obj")
    sim = Simulator.from_config({"parameterisation": {"name": "radial"}})
    with pytest.raises(FoldedMapError) as info:
        sim.encode(m.vertices, m.faces)
    assert "--basis manifold-harmonics" in str(info.value) and "area-preserving" not in str(info.value)
    spot = mesh("spot.obj")
    assert "manifold-harmonics" not in fold_remedy(spot.vertices, spot.faces)



def test_the_readme_check_sees_a_fold_warning(mesh_file, tmp_path, capsys):
    """tests/test_docs.py fails a README command whose standard error warns of folds: it sees this one."""
    from test_docs import fold_warnings

    args = ["simulate", str(mesh_file("spot.obj")), "--parameterisation", "radial", "--steps", "2", "--no-render"]
    assert main([*args, "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert len(fold_warnings(err)) == 1
    assert fold_warnings("x.py:3: FoldWarning: the 'radial' map folds 1 of 2 triangles\n")
    assert not fold_warnings("skipped torus / radial: no map\n")


def test_fitting_meshes_of_a_torus_through_a_folded_map_names_manifold_harmonics(tmp_path, capsys):
    run = tmp_path / "torus"
    assert main(["simulate", "builtin:torus", "--parameterisation", "radial", "--set", "basis.max_degree=4",
                 "--steps", "3", "--no-render", "--quiet", "--out", str(run)]) == 0
    assert main(["export", str(run), "--format", "obj"]) == 0
    config = tmp_path / "radial.toml"
    config.write_text('[basis]\nname = "spherical-harmonics"\nmax_degree = 4\n[parameterisation]\nname = "radial"\n')
    capsys.readouterr()
    assert main(["fit", str(run / "meshes-obj"), "--config", str(config), "--out", str(tmp_path / "fit")]) == 1
    err = one_line(capsys.readouterr().err)
    assert "folds" in err and "--basis manifold-harmonics" in err and "area-preserving" not in err
