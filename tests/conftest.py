"""Shared fixtures: the registry and the shared test meshes."""

from __future__ import annotations

from pathlib import Path

import pytest

from stochshape import Registry

#: The shared real meshes (``../shared/data/meshes`` beside the project).
MESH_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"


@pytest.fixture(scope="session")
def registry() -> Registry:
    return Registry()


@pytest.fixture(scope="session")
def mesh_dir() -> Path:
    if not MESH_DIR.is_dir():
        pytest.skip(f"shared meshes not found at {MESH_DIR}")
    return MESH_DIR
