"""docs/compare_results.md: its counts are those of its own tables and of today's planning.

The page is ``summary.md`` of ``python examples/compare_reconstruction.py`` (the command it
names), which takes many minutes. The tests check what can be checked cheaply: that every
registered basis and parameterisation took part (a component registered since is a stale
page), that the counts it states are the counts of the tables below them and the number of
measurements today's planning gives, that every skip the planning makes (a basis with more
than ``V / 2`` elements at a budget, a basis and a map of different domains) is the one
listed for today's meshes and bases, that the radial map still folds as many triangles as
the page says, and that ``auto`` still chooses the map the page names.
"""

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import mesh_path

from stochshape import Registry
from stochshape.compare import _plan_basis
from stochshape.meshio import load_mesh

pytestmark = pytest.mark.slow  # reruns parts of the committed comparison: about 10 s of CPU

PAGE = Path(__file__).resolve().parents[1] / "docs" / "compare_results.md"
COMMAND = "python examples/compare_reconstruction.py"
DASH = "—"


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
            rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))])
    return rows


def _names(label: str) -> list[str]:
    """The comma-separated names after ``label:`` in the page's first paragraph."""
    return re.search(rf"{re.escape(label)}: (.*?)(?:\. |, which )", _text())[1].split(", ")


def _stated() -> tuple[int, int, list[int], list[str]]:
    text = _text()
    m = re.search(r"(\d+) measurements; (\d+) skips", text)
    budgets = [int(k) for k in re.search(r"Budgets K = ([\d, ]+)\.", text)[1].split(",")]
    meshes = re.search(r"\d+ meshes \(([^)]*)\)", text)[1].split(", ")
    return int(m[1]), int(m[2]), budgets, meshes


def _meshes(meshes: list[str]):
    """``(name, vertices, faces)`` of the page's meshes that are here."""
    for name in meshes:
        path = mesh_path(f"{name}.obj")
        if path is not None:
            m = load_mesh(path)
            yield name, m.vertices, m.faces


def test_the_page_names_the_command_that_writes_it():
    assert COMMAND in _text().splitlines()[2]


def test_every_registered_basis_and_parameterisation_took_part():
    registry = Registry()
    assert sorted(_names("Bases")) == sorted(registry.names("basis"))
    params = registry.names("parameterisation")
    maps = [n for n in params if not registry.get("parameterisation", n).selector]
    selectors = [n for n in params if registry.get("parameterisation", n).selector]
    assert sorted(_names("Maps (meshes)")) == sorted(maps)
    assert sorted(_names("Selectors (meshes)")) == sorted(selectors)
    rows = _table("Relative L2 error")
    for basis in registry.names("basis"):
        assert any(r[2] == basis for r in rows), f"{basis!r} has no row"
    for param in maps:
        assert any(r[1] == param for r in rows) or any(r[1] == param for r in _table("Skipped")), param
    chosen = _table("Chosen maps")
    _, _, _, meshes = _stated()
    assert sorted((r[0], r[1]) for r in chosen) == sorted((m, s) for m in meshes for s in selectors)


def test_the_stated_counts_are_those_of_the_tables():
    measurements, skips, budgets, _ = _stated()
    rel_l2 = _table("Relative L2 error")
    assert all(len(row) == 4 + len(budgets) for row in rel_l2)
    assert sum(cell != DASH for row in rel_l2 for cell in row[4:]) == measurements
    assert len(_table("Skipped")) == skips


def _domains(registry: Registry, kind: str) -> dict[str, str]:
    return {n: registry.get(kind, n).domain for n in registry.names(kind)}


def test_the_stated_measurements_are_those_of_today_s_planning():
    """Functions: the bases of the sphere; each mesh and map the page measured: the bases of the map's domain.

    Each takes part at the budgets its plan keeps, in both modes, less the fits the page lists as singular.
    """
    measurements, _, budgets, meshes = _stated()
    registry = Registry()
    bases, maps = _domains(registry, "basis"), _domains(registry, "parameterisation")
    skipped = _table("Skipped")
    whole_map = {(r[0], r[1]) for r in skipped if r[2] == "all"}
    singular = [r for r in skipped if r[5] in ("fit-singular", "map-refused") and r[2] != "all"]
    functions = len(re.search(r"analytic functions on the sphere \(([^)]*)\)", _text())[1].split(", "))
    expected = functions * sum(2 * len(_plan_basis(registry.get("basis", b), budgets, None).budgets)
                               for b, d in bases.items() if d == "sphere")
    checked = 0
    for name, vertices, _ in _meshes(meshes):
        for param, domain in maps.items():
            if registry.get("parameterisation", param).selector or (name, param) in whole_map:
                continue
            for b, d in bases.items():
                if d != domain:
                    continue
                usable = _plan_basis(registry.get("basis", b), budgets, len(vertices)).budgets
                lost = [r for r in singular if (r[0], r[1], r[2]) == (name, param, b)]
                expected += 0 if any(r[3] == "all" for r in lost) else 2 * len(usable) - len(lost)
        checked += 1
    if checked < len(meshes):
        pytest.skip("some of the page's meshes are not here")
    assert measurements == expected


def test_the_planned_skips_are_today_s():
    _, _, budgets, meshes = _stated()
    registry = Registry()
    bases, maps = _domains(registry, "basis"), _domains(registry, "parameterisation")
    listed = {(r[0], r[1], r[2], r[3]) for r in _table("Skipped") if r[5] == "too-few-vertices"}
    other = {(r[0], r[1], r[2]) for r in _table("Skipped") if r[5] == "other-domain"}
    assert other >= {(f, "-", b) for f in re.search(r"sphere \(([^)]*)\)", _text())[1].split(", ")
                     for b, d in bases.items() if d != "sphere"}
    mapped = {(r[0], r[1]) for r in _table("Relative L2 error") if r[1] != "-"}
    checked = 0
    for mesh, vertices, _ in _meshes(meshes):
        for param in sorted({p for m, p in mapped if m == mesh}):
            same = [registry.get("basis", b) for b, d in bases.items() if d == maps[param]]
            planned = {(mesh, param, cls.name, str(K)) for cls in same
                       for K, cause, _ in _plan_basis(cls, budgets, len(vertices)).missing
                       if cause == "too-few-vertices"}
            assert planned == {s for s in listed if s[:2] == (mesh, param)}, (mesh, param)
            assert {s[2] for s in other if s[:2] == (mesh, param)} == {b for b, d in bases.items() if d != maps[param]}
            checked += 1
    if not checked:
        pytest.skip("none of the page's meshes is here")


def test_the_radial_folds_are_today_s():
    _, _, _, meshes = _stated()
    radial = Registry().create("parameterisation", "radial")
    folds = {r[0]: r[6] for r in _table("Skipped") if r[1] == "radial" and r[5] == "map-folds"}
    checked = 0
    for mesh, vertices, faces in _meshes(list(folds)):
        smap = radial.fit(vertices, faces)
        assert smap.folding is not None
        count = re.search(r"folds (\d+ of \d+) triangles", folds[mesh])[1]
        assert f"folds {count} triangles" in smap.folding, (mesh, smap.folding)
        checked += 1
    if not checked:
        pytest.skip("none of the page's meshes is here")


def test_the_chosen_maps_are_today_s():
    """Each selector gives, bit for bit, the points of the map the page says it chose."""
    _, _, _, meshes = _stated()
    registry = Registry()
    chosen = {(r[0], r[1]): r[2] for r in _table("Chosen maps")}
    checked = 0
    for mesh, vertices, faces in _meshes(meshes):
        for (name, selector), param in chosen.items():
            if name != mesh:
                continue
            assert param != DASH, (mesh, selector)
            points = registry.create("parameterisation", selector).fit(vertices, faces).points
            expected = registry.create("parameterisation", param).fit(vertices, faces).points
            assert np.array_equal(points, expected), (mesh, selector, param)
            checked += 1
    if not checked:
        pytest.skip("none of the page's meshes is here")


def test_the_pages_that_quote_the_run_quote_its_command_counts_and_time():
    """docs/compare.md and the README name the command, the counts and the time the page states."""
    measurements, skips, budgets, _ = _stated()
    header = _text().splitlines()[2]
    command = re.search(r"Written by `([^`]+)`", header)[1]
    if "--budgets" in command:
        assert f"--budgets {','.join(map(str, budgets))}" in command
    minutes = re.search(r"(\d+ min(?: \d+ s)?)", header)
    assert minutes, "the page says how long its command took"
    root = PAGE.parents[1]
    compare = re.sub(r"\s+", " ", (root / "docs" / "compare.md").read_text())
    assert f"`{command}` ran in {minutes[1]}" in compare
    assert f"{measurements} measurements and {skips} skips" in compare
    readme = re.sub(r"\s+", " ", (root / "README.md").read_text())
    assert f"`{command}`" in readme and minutes[1] in readme


def test_the_pages_that_quote_the_run_quote_its_cpu_time():
    """The CPU time the page states for its command is the one docs/compare.md and the README quote."""
    cpu = re.search(r"(\d+ min(?: \d+ s)?) of CPU", _text().splitlines()[2])
    assert cpu, "the page says how much CPU time its command took"
    root = PAGE.parents[1]
    for page in (root / "docs" / "compare.md", root / "README.md"):
        assert f"{cpu[1]} of CPU" in re.sub(r"\s+", " ", page.read_text()), page.name
