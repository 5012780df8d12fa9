"""One noise level across covariances: every family's default moves a shape as much as the default run."""

import math
import warnings

import numpy as np
import pytest

from stochshape import Registry, Simulator
from stochshape.cli import main
from stochshape.config import DEFAULT_CONFIG
from stochshape.errors import IncompatibleComponentsError
from stochshape.meshio import load_shape
from stochshape_plugins.covariances import REFERENCE_RMS, REFERENCE_TRACE
from stochshape_plugins.local_covariances import LOCATED_FREQUENCIES

REGISTRY = Registry()
FAMILIES = REGISTRY.as_dict()["covariance"]
#: The basis a family is run with when it refuses the default one (its elements need locations).
LOCATED = {"name": "healpix-haar"}


def _simulator(name: str) -> Simulator:
    """The default run of a covariance family: only its name given (a located basis if it needs one)."""
    try:
        return Simulator.from_config({"covariance": {"name": name}}, REGISTRY)
    except IncompatibleComponentsError:
        return Simulator.from_config({"covariance": {"name": name}, "basis": LOCATED}, REGISTRY)


def test_the_reference_is_the_default_run_s_covariance():
    assert DEFAULT_CONFIG["covariance"] == REGISTRY.from_config("covariance", {"name": "bessel"}).to_config()
    lam = Simulator.from_config(DEFAULT_CONFIG, REGISTRY).eigenvalues
    assert math.isclose(lam.sum(), REFERENCE_TRACE, rel_tol=1e-12)
    assert math.isclose(REFERENCE_RMS, math.sqrt(3 * REFERENCE_TRACE / (4 * math.pi)), rel_tol=1e-15)
    assert 0.1 < REFERENCE_RMS < 0.2


def test_the_located_frequencies_are_those_of_the_default_located_bases():
    for name in ("healpix-haar", "wavelet"):
        basis = REGISTRY.from_config("basis", {"name": name})
        np.testing.assert_array_equal(np.sort(basis.frequencies), np.sort(LOCATED_FREQUENCIES))


@pytest.mark.parametrize("name", FAMILIES)
def test_every_default_has_the_reference_trace(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = _simulator(name)
    assert math.isclose(sim.eigenvalues.sum(), REFERENCE_TRACE, rel_tol=1e-12), sim.covariance.describe()


@pytest.mark.parametrize("name", FAMILIES)
def test_default_run_of_every_family_moves_spot_by_a_few_percent(name, mesh_file):
    spot = load_shape(str(mesh_file("spot.obj")))
    diagonal = float(np.linalg.norm(spot.vertices.max(axis=0) - spot.vertices.min(axis=0)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the radial map folds Spot; the identity is not trace class
        sim = _simulator(name)
        traj = sim.run(spot.vertices, spot.faces, steps=1, seed=0, n_paths=16)
    v = np.asarray(traj.vertices)
    rms = float(np.sqrt(np.mean(np.sum((v[:, -1] - v[:, 0]) ** 2, axis=-1))))
    assert 0.01 < rms / diagonal < 0.10, f"{sim.covariance.describe()} moves Spot by {rms / diagonal:.1%}"


def test_a_covariance_that_is_not_trace_class_says_so_in_one_line(tmp_path, capsys):
    args = ["simulate", "--covariance", "identity", "--set", "basis.max_degree=3", "--steps", "2", "--no-render"]
    assert main([*args, "--out", str(tmp_path / "run")]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if "trace class" in line]
    assert len(lines) == 1 and lines[0].startswith("stochshape: warning:") and "16 elements" in lines[0]
