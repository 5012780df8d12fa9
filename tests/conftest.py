"""Shared fixtures: the registry and the test meshes.

Meshes come from ``tests/data`` (shipped with the repository: Spot, genus 0, and Bob,
genus 1) and from the larger shared set, the folder named by ``STOCHSHAPE_MESHES`` (by
default ``../shared/data/meshes`` beside the project). The ``mesh`` fixture loads either
by file name; a test that takes ``closed_mesh_name`` runs once per closed genus-0 mesh
available (the shipped one, plus the shared ones when the set is there), so a bare clone
runs the same tests on fewer meshes instead of skipping them; the shared ones are marked
``slow``, so ``pytest -m "not slow"`` runs these tests on the shipped mesh only. With
``STOCHSHAPE_REQUIRE_SHARED=1`` (as CI sets) a missing shared set is an error.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from stochshape import Registry
from stochshape.meshio import load_mesh

SHIPPED_DIR = Path(__file__).resolve().parent / "data"
SHARED_DIR = Path(
    os.environ.get("STOCHSHAPE_MESHES", Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes")
)
#: The closed genus-0 meshes, shipped first.
CLOSED_GENUS0 = (
    "spot.obj",
    "blub.obj",
    "bunny_closed.obj",
    "armadillo.obj",
    "hand_closed.obj",
    "goathead.obj",
    "human_man.obj",
    "scorpion.obj",
    "stuffedtoy.obj",
)


def mesh_path(name: str) -> Path | None:
    """Where the test mesh ``name`` is: shipped, in the shared set, or nowhere (``None``)."""
    for folder in (SHIPPED_DIR, SHARED_DIR):
        if (folder / name).is_file():
            return folder / name
    return None


def pytest_configure(config: pytest.Config) -> None:
    if os.environ.get("STOCHSHAPE_REQUIRE_SHARED") == "1" and not SHARED_DIR.is_dir():
        raise pytest.UsageError(
            f"STOCHSHAPE_REQUIRE_SHARED=1 but the shared meshes are not at {SHARED_DIR}; "
            "put the shared set there or point STOCHSHAPE_MESHES at it"
        )


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "closed_mesh_name" in metafunc.fixturenames:
        # The shipped mesh runs by default; the larger shared ones are slow (CI runs them all).
        names = [
            n if (SHIPPED_DIR / n).is_file() else pytest.param(n, marks=pytest.mark.slow, id=n)
            for n in CLOSED_GENUS0 if mesh_path(n) is not None
        ]
        metafunc.parametrize("closed_mesh_name", names)


#: Slow cases of parametrised tests, by file and a part of their id: the contract checks of
#: the area-preserving map (an iterative solve per check) and of degree-40 harmonics, and the
#: level-4 Haar basis's dense checks (3072 elements). CI runs them; ``-m "not slow"`` does not.
SLOW_CASES = {
    "test_contract.py": ("parameterisation:area-preserving", "max_degree=40"),
    "test_wavelets.py": ("[haar-4]",),
}


@pytest.hookimpl(tryfirst=True)  # before ``-m`` selects by marks
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        parts = SLOW_CASES.get(item.path.name, ())
        if any(part in item.name for part in parts):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def registry() -> Registry:
    return Registry()


@pytest.fixture(scope="session")
def mesh():
    """``mesh(name)``: the test mesh of that file name, loaded once (skips if it is nowhere)."""
    cache = {}

    def load(name: str):
        if name not in cache:
            path = mesh_path(name)
            if path is None:
                pytest.skip(f"test mesh {name} is neither in {SHIPPED_DIR} nor in {SHARED_DIR}")
            cache[name] = load_mesh(path)
        return cache[name]

    return load


@pytest.fixture(scope="session")
def mesh_file():
    """``mesh_file(name)``: the path of a test mesh (skips if it is nowhere)."""

    def find(name: str) -> Path:
        path = mesh_path(name)
        if path is None:
            pytest.skip(f"test mesh {name} is neither in {SHIPPED_DIR} nor in {SHARED_DIR}")
        return path

    return find

