"""A third-party plugin, installed from examples/, shows up in the registry and passes the kit."""

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stochshape import Registry
from stochshape.testing import check_component

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "example_plugin"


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
    sys.modules.pop("stochshape_example_plugin", None)


@pytest.mark.slow
def test_installed_plugin_is_registered_and_passes_the_kit(installed):
    reg = Registry()
    assert "example-exponential" in reg.names("covariance")
    assert "stochshape-example-plugin" in reg.provider("covariance", "example-exponential")
    check_component(reg.get("covariance", "example-exponential"))


@pytest.mark.slow
def test_installed_plugin_is_listed_by_the_cli(installed):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(installed), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run(
        [sys.executable, "-m", "stochshape.cli", "plugins", "--json"], env=env, capture_output=True, text=True, check=True
    )
    assert "example-exponential" in json.loads(out.stdout)["covariance"]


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
