"""docs/compare_results.md: its counts are those of its own tables, and the planned skips are today's.

The page is ``summary.md`` of ``python examples/compare_reconstruction.py`` (the command it
names), which takes many minutes. The tests check what can be checked cheaply: that the
counts it states are the counts of the tables below them, that every skip the planning makes
(a basis with more than ``V / 2`` elements at a budget) is the one listed for today's meshes
and bases, and that the radial map still folds as many triangles as the page says.
"""

import re
from pathlib import Path

import pytest
from conftest import mesh_path

from stochshape import Registry
from stochshape.compare import _plan_basis
from stochshape.meshio import load_mesh

pytestmark = pytest.mark.slow  # reruns parts of the committed comparison: about 4 s of CPU

PAGE = Path(__file__).resolve().parents[1] / "docs" / "compare_results.md"
COMMAND = "python examples/compare_reconstruction.py"


def _text() -> str:
    return PAGE.read_text()


def _table(section: str) -> list[list[str]]:
    """The body rows of the first table under ``## section``, as lists of cells."""
    text = _text().split(f"## {section}\n", 1)[1]
    rows = []
    for line in text.splitlines():
        if line.startswith("## "):
            break
        if line.startswith("| ") and not line.startswith("| input |"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def _stated() -> tuple[int, int, list[int], list[str]]:
    text = _text()
    m = re.search(r"(\d+) measurements; (\d+) skips", text)
    budgets = [int(k) for k in re.search(r"Budgets K = ([\d, ]+)\.", text)[1].split(",")]
    meshes = re.search(r"\d+ meshes \(([^)]*)\)", text)[1].split(", ")
    return int(m[1]), int(m[2]), budgets, meshes


def test_the_page_names_the_command_that_writes_it():
    assert COMMAND in _text().splitlines()[2]


def test_the_stated_counts_are_those_of_the_tables():
    measurements, skips, budgets, _ = _stated()
    rel_l2 = _table("Relative L2 error")
    assert all(len(row) == 4 + len(budgets) for row in rel_l2)
    assert sum(cell != "—" for row in rel_l2 for cell in row[4:]) == measurements
    assert len(_table("Skipped")) == skips


def test_the_planned_skips_are_today_s():
    _, _, budgets, meshes = _stated()
    registry = Registry()
    on_page = {r[2] for r in _table("Relative L2 error")}  # the bases the page was written with
    classes = [registry.get("basis", n) for n in registry.names("basis") if n in on_page]
    listed = {(r[0], r[1], r[2], r[3]) for r in _table("Skipped") if r[5] == "too-few-vertices"}
    mapped = {(r[0], r[1]) for r in _table("Relative L2 error") if r[1] != "-"}
    checked = 0
    for mesh in meshes:
        path = mesh_path(f"{mesh}.obj")
        if path is None:
            continue
        vertices = len(load_mesh(path).vertices)
        for param in sorted({p for m, p in mapped if m == mesh}):
            planned = {(mesh, param, cls.name, str(K)) for cls in classes
                       for K, cause, _ in _plan_basis(cls, budgets, vertices).missing if cause == "too-few-vertices"}
            assert planned == {s for s in listed if s[:2] == (mesh, param)}, (mesh, param)
            checked += 1
    if not checked:
        pytest.skip("none of the page's meshes is here")


def test_the_radial_folds_are_today_s():
    _, _, _, meshes = _stated()
    radial = Registry().create("parameterisation", "radial")
    folds = {r[0]: r[6] for r in _table("Skipped") if r[1] == "radial" and r[5] == "map-folds"}
    checked = 0
    for mesh, reason in folds.items():
        path = mesh_path(f"{mesh}.obj")
        if path is None:
            continue
        m = load_mesh(path)
        smap = radial.fit(m.vertices, m.faces)
        assert smap.folding is not None
        count = re.search(r"folds (\d+ of \d+) triangles", reason)[1]
        assert f"folds {count} triangles" in smap.folding, (mesh, smap.folding)
        checked += 1
    if not checked:
        pytest.skip("none of the page's meshes is here")
