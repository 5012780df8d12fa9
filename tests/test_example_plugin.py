"""A third-party plugin, installed from examples/, shows up in the registry and passes the kit.

The example package holds one component of three kinds (a basis, a covariance, a
process); each must be registered by its entry point, pass the contract kit, and import
nothing from stochshape but the plugin SDK, ``stochshape.plugin``.
"""

import ast
import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stochshape import Registry
from stochshape.testing import check_component

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "example_plugin"
#: ``(kind, name)`` of each component of the example package.
COMPONENTS = [
    ("basis", "example-low-harmonics"),
    ("covariance", "example-exponential"),
    ("process", "example-scaled-brownian"),
]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The example plugin installed with pip into a private folder put on sys.path."""
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(EXAMPLE)],
        check=True,
    )
    sys.path.insert(0, str(target))
    importlib.invalidate_caches()
    yield target
    sys.path.remove(str(target))
    for name in [m for m in sys.modules if m.split(".")[0] == "stochshape_example_plugin"]:
        sys.modules.pop(name)


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "name"), COMPONENTS, ids=[name for _, name in COMPONENTS])
def test_installed_plugin_is_registered_and_passes_the_kit(installed, kind, name):
    reg = Registry()
    assert name in reg.names(kind)
    assert "stochshape-example-plugin" in reg.provider(kind, name)
    report = check_component(reg.get(kind, name))
    assert report.passed and not report.xfailed


def test_the_example_imports_only_the_plugin_sdk():
    package = EXAMPLE / "stochshape_example_plugin"
    sources = sorted(package.glob("*.py"))
    assert len(sources) >= 4, f"the example package's modules are missing: {sources}"
    seen = []
    for path in sources:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                seen += [(path.name, a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                seen.append((path.name, node.module or ""))
    outside = [
        f"{f}: {m}" for f, m in seen if m.split(".")[0] == "stochshape" and m != "stochshape.plugin"
    ]
    assert not outside, f"the example imports stochshape outside the plugin SDK: {outside}"
    assert any(m == "stochshape.plugin" for _, m in seen), "the scan found no import of stochshape.plugin"


@pytest.mark.slow
def test_the_example_basis_is_the_harmonics_of_degree_3(installed):
    """The closed forms equal the built-in recurrence, element by element (same convention)."""
    from stochshape_example_plugin import LowHarmonics
    from stochshape_plugins.harmonics import SphericalHarmonics

    pts = np.random.default_rng(0).standard_normal((200, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    for degree in range(4):
        own = LowHarmonics(degree=degree).evaluate(pts)
        builtin = SphericalHarmonics(max_degree=degree).evaluate(pts)
        assert np.abs(own - builtin).max() < 1e-13


def test_the_example_process_is_fitted_through_its_law(installed):
    """A fit of simulated paths recovers the clock's exponent within four standard errors."""
    from stochshape.inference import fit
    from stochshape_example_plugin import Exponential, LowHarmonics, ScaledBrownian

    basis = LowHarmonics()
    truth = ScaledBrownian(exponent=0.6)
    lam = Exponential(rate=0.5, scale=0.01).eigenvalues(basis)
    times = np.linspace(0.0, 2.0, 101)
    rngs = [np.random.default_rng(seed) for seed in range(4)]
    paths = truth.simulate_paths(np.zeros((basis.size, 3)), times, lam, rngs)
    result = fit(paths, times, process="example-scaled-brownian", covariance={"name": "example-exponential"},
                 basis=basis, registry=Registry())
    est, se = result.params["process.exponent"], result.stderr["process.exponent"]
    assert 0 < se < 0.1 and abs(est - 0.6) < 4 * se, (est, se)
    assert abs(result.params["covariance.rate"] - 0.5) < 4 * result.stderr["covariance.rate"]


@pytest.mark.slow
def test_installed_plugin_is_listed_by_the_cli(installed):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(installed), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run(
        [sys.executable, "-m", "stochshape.cli", "plugins", "--json"], env=env, capture_output=True, text=True, check=True
    )
    listed = json.loads(out.stdout)
    for kind, name in COMPONENTS:
        assert name in listed[kind]


def test_kit_reports_a_broken_plugin():
    from stochshape_plugins.covariances import PowerLaw

    class Broken(PowerLaw):
        name = "broken"
        invalid_params = ({"alpha": 1.0},)  # valid parameters declared invalid: the kit must object

        def eigenvalues(self, basis):
            return -super().eigenvalues(basis)

    with pytest.raises(AssertionError) as info:
        check_component(Broken)
    msg = str(info.value)
    assert "check_invalid_params" in msg and "negative eigenvalue" in msg
