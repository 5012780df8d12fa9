"""The plugin SDK, ``stochshape.plugin``: every name resolves, is documented, and covers what plugins use."""

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import stochshape.plugin as sdk
from stochshape.plugin import Basis, InputError

ROOT = Path(__file__).resolve().parents[1]
API = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
PLUGINS = ROOT / "plugins" / "stochshape_plugins"
#: Packages the SDK must not load on import (the mesh checks and the kit load scipy on first use).
HEAVY = ("trimesh", "matplotlib", "igl", "scipy", "PIL", "pywt", "tqdm", "pytest")


def _sdk_section() -> str:
    start = API.index("## The plugin SDK")
    return API[start : API.index("\n## ", start + 1)]


def _homes(name: str, obj) -> list[str]:
    """The modules of stochshape, other than the SDK and the top level, whose ``__all__`` holds ``obj`` as ``name``."""
    homes = []
    for modname, module in list(sys.modules.items()):
        if not modname.startswith("stochshape.") or modname == "stochshape.plugin" or module is None:
            continue
        if name in getattr(module, "__all__", ()) and getattr(module, name, None) is obj:
            homes.append(modname)
    return homes


def test_every_name_resolves_once():
    assert len(sdk.__all__) == len(set(sdk.__all__)), "a name is listed twice in stochshape.plugin.__all__"
    missing = [name for name in sdk.__all__ if not hasattr(sdk, name)]
    assert not missing, f"stochshape.plugin.__all__ names what it cannot give: {missing}"
    namespace: dict = {}
    exec("from stochshape.plugin import *", namespace)  # noqa: S102 - the star import a plugin may write
    assert set(sdk.__all__) <= set(namespace)
    with pytest.raises(AttributeError):
        sdk.no_such_name  # noqa: B018


@pytest.mark.parametrize("name", sdk.__all__)
def test_every_name_is_documented_in_the_api_reference(name):
    obj = getattr(sdk, name)
    assert re.search(rf"`{re.escape(name)}`", _sdk_section()), f"{name} is not listed in docs/api.md's SDK table"
    homes = _homes(name, obj)
    assert homes, f"{name} is in no module's __all__ besides stochshape.plugin"
    documented = [h for h in homes if re.search(rf"^::: {re.escape(h)}(\.{re.escape(name)})?$", API, re.M)]
    assert documented, f"{name} (from {', '.join(homes)}) has no '::: module' entry in docs/api.md"


def test_the_sdk_is_light_to_import():
    code = f"import sys, stochshape.plugin; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == []


def test_lazy_names_are_the_modules_own():
    from stochshape import meshcheck, testing

    assert sdk.check_mesh is meshcheck.check_mesh and sdk.MeshReport is meshcheck.MeshReport
    assert sdk.check_component is testing.check_component
    assert sdk.parametrize_with_checks is testing.parametrize_with_checks
    assert {"check_mesh", "check_component"} <= set(dir(sdk))


def _stochshape_imports(path: Path) -> set[tuple[str, str]]:
    """``(module, name)`` of every ``from stochshape... import name`` in a file (absolute imports)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and not node.level and node.module:
            if node.module == "stochshape" or node.module.startswith("stochshape."):
                found.update((node.module, a.name) for a in node.names)
    return found


def test_the_sdk_holds_everything_the_builtin_plugins_import():
    """Each name the built-ins import from stochshape is in the SDK, as the same object."""
    used = set().union(*(_stochshape_imports(p) for p in PLUGINS.rglob("*.py")))
    assert used, "no built-in plugin imports stochshape: the scan is broken"
    outside = []
    for module, name in sorted(used):
        if module == "stochshape.plugin":
            continue
        obj = getattr(importlib.import_module(module), name)
        if name not in sdk.__all__ or getattr(sdk, name) is not obj:
            outside.append(f"{module}.{name}")
    assert not outside, f"built-in plugins use names the SDK does not give: {outside}"


class _Tiny(Basis):
    """The constant function alone, evaluated through the public input check."""

    name = "tiny-constant"

    @property
    def size(self):
        return 1

    @property
    def levels(self):
        return np.zeros(1, dtype=np.int64)

    def evaluate(self, points):
        return np.full((self.checked_points(points).shape[0], 1), 1.0 / np.sqrt(4 * np.pi))

    def quadrature(self):
        return sdk.gauss_legendre_grid(0)


def test_a_basis_checks_its_input_through_public_methods():
    b = _Tiny()
    pts = b.checked_points([[0.0, 0.0, 1.0]])
    assert pts.dtype == np.float64 and pts.shape == (1, 3)
    for bad in ([[0.0, 0.0, 2.0]], [[np.nan, 0.0, 1.0]], [[0.0, 1.0]]):
        with pytest.raises(InputError):
            b.checked_points(bad)
    assert b.checked_coefficients([2.0]).shape == (1,)
    with pytest.raises(InputError):
        b.checked_coefficients([1.0, 2.0])
    sdk.check_component(_Tiny)  # the kit's bad-input check passes with no private helper


class _Careless(_Tiny):
    """The same basis, evaluating points it never checks."""

    name = "careless-constant"

    def evaluate(self, points):
        return np.full((np.shape(points)[0], 1), 1.0 / np.sqrt(4 * np.pi))


def test_the_kit_names_the_public_check_when_a_basis_skips_it():
    with pytest.raises(AssertionError) as info:
        sdk.check_component(_Careless)
    msg = str(info.value)
    assert "check_basis_bad_input" in msg and "self.checked_points(points)" in msg
