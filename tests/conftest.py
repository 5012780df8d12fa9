"""Shared fixtures: the registry and the shared test meshes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from stochshape import Registry

#: The real test meshes: the folder named by ``STOCHSHAPE_MESHES``, by default the shared set
#: beside the project (``../shared/data/meshes``). Tests that need them skip without them.
MESH_DIR = Path(os.environ.get("STOCHSHAPE_MESHES", Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"))


@pytest.fixture(scope="session")
def registry() -> Registry:
    return Registry()


@pytest.fixture(scope="session")
def mesh_dir() -> Path:
    if not MESH_DIR.is_dir():
        pytest.skip(f"shared meshes not found at {MESH_DIR}")
    return MESH_DIR
