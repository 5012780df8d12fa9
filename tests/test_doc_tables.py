"""The measured tables of the docs: each names the command that prints it, and a cheap row of it is today's.

Each table below is the output of a benchmark or example script that its page names in a
``bash`` block. The tests rerun the function behind the script on one small mesh (Spot, the
goat's head, Bob: 2-3k vertices) and compare what it gives with the committed row: counts
(flips, vertices) exactly, computed figures that do not depend on chance to the digits the
page shows (or, for maps found by iterative optimisation, within round-off that another CPU
could change: half a degree of angle, 0.003 of mean ``|log area ratio|``), never seconds.

* docs/parameterisations.md, *Results* and *Area against angles*: ``benchmarks/bench_area_preserving.py``;
  *The default map*: ``benchmarks/bench_auto.py``; *The default run on real meshes*:
  ``benchmarks/bench_default_run.py``;
* docs/wavelets.md, *Contrast*: ``benchmarks/bench_localised_contrast.py``;
* docs/compare.md, *The area-preserving map on the hard meshes*: ``benchmarks/bench_hard_meshes.py``;
* docs/model.md, *Representation independence, measured*: ``examples/correlation_distance.py``.
"""

from __future__ import annotations

import importlib.util
import re
import sys
import warnings
from functools import cache
from pathlib import Path
from types import ModuleType

import pytest
from test_docs import BLOCK, commands

from stochshape import Registry

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
ANGLE, AREA = 0.5, 0.003  #: degrees; mean |log area ratio|


@cache
def script(relative: str) -> ModuleType:
    """The benchmark or example script at ``relative`` (from the repository root), loaded as a module."""
    path = ROOT / relative
    if str(path.parent) not in sys.path:
        sys.path.insert(0, str(path.parent))  # the benchmarks import their ``common`` helpers
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def section(page: str, heading: str) -> str:
    """The text of the section of ``docs/page`` under the heading ``heading`` (to the next heading)."""
    text = (DOCS / page).read_text()
    m = re.search(rf"^#+ {re.escape(heading)}\n(.*?)(?=^#+ |\Z)", text, re.S | re.M)
    assert m, f"{page} has no section {heading!r}"
    return m[1]


def table(text: str, header: str) -> dict[str, list[str]]:
    """``{first cell: cells}`` of the body rows of the table in ``text`` whose header line starts ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = {}
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows[cells[0]] = cells
    return rows


def header_of(text: str, header: str) -> str:
    """The header and rule lines of the table in ``text`` whose header starts ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    return "\n".join(lines[start:start + 2])


def names_command(text: str, command: str) -> bool:
    """Whether a ``bash`` block of ``text`` runs ``command`` (possibly with more arguments)."""
    return any(line.startswith(command) for line in bash_lines(text))


def bash_lines(text: str) -> list[str]:
    """The commands of the ``bash`` blocks of ``text`` (run or not: the docs name them either way)."""
    return [line for m in BLOCK.finditer(text) if m["lang"] == "bash" for line in commands(m["body"])]


def close(committed: str, value: float, tol: float) -> bool:
    return abs(float(committed) - value) <= tol


# -- docs/parameterisations.md: the area-preserving map ---------------------------------------------


RESULTS = ("parameterisations.md", "Results")
WEIGHTS = ("parameterisations.md", "Area against angles: `conformal_weight`")


def test_the_area_preserving_tables_name_their_commands_and_print_their_headers():
    bench = script("benchmarks/bench_area_preserving.py")
    results, weights = section(*RESULTS), section(*WEIGHTS)
    assert names_command(results, "python benchmarks/bench_area_preserving.py")
    assert header_of(results, "| mesh | V | area-preserving flips") == bench.MAPS_HEADER
    assert names_command(weights, "python benchmarks/bench_area_preserving.py --conformal-weights")
    command = next(line for line in bash_lines(weights) if "--conformal-weights" in line)
    listed = [float(w) for w in re.search(r"--conformal-weights ([\d.,]+)", command)[1].split(",")]
    assert header_of(weights, "| mesh | V | w=") == bench.weights_header(listed)
    assert len(table(results, "| mesh | V | area-preserving flips")) == len(bench.CLOSED_GENUS0)
    assert len(table(weights, "| mesh | V | w=")) == len(bench.CLOSED_GENUS0)


@pytest.mark.slow  # the area-preserving map of the goat's head: about 2 s
def test_a_row_of_the_area_preserving_results_is_today_s(mesh):
    bench = script("benchmarks/bench_area_preserving.py")
    v, f = mesh("goathead.obj")
    row = table(section(*RESULTS), "| mesh | V | area-preserving flips")["goathead"]
    fits = bench.fit_maps(Registry(), v, f, 1)
    today = bench.maps_row("goathead", len(v), fits).strip("| ").split(" | ")
    assert row[1] == today[1] == str(len(v))
    # area-preserving: flips, angle, chord, spherical, CPU s; conformal: flips, angle, chord, CPU s; radial: flips,
    # angle, chord
    flips, angles, areas = (2, 7, 11), (3, 8, 12), (4, 5, 9, 13)
    assert [row[i] for i in flips] == [today[i] for i in flips]
    for i in angles:
        assert close(row[i], float(today[i]), ANGLE), (i, row[i], today[i])
    for i in areas:
        assert close(row[i], float(today[i]), AREA), (i, row[i], today[i])


@pytest.mark.slow  # three area-preserving maps of the goat's head: about 5 s
def test_a_row_of_the_conformal_weight_table_is_today_s(mesh):
    bench = script("benchmarks/bench_area_preserving.py")
    v, f = mesh("goathead.obj")
    text = section(*WEIGHTS)
    weights = [float(w) for w in re.findall(r"w=([\d.]+):", header_of(text, "| mesh | V | w="))]
    row = table(text, "| mesh | V | w=")["goathead"]
    assert row[1] == str(len(v))
    registry = Registry()
    fits = [bench.timed_fit(registry.create("parameterisation", "area-preserving", conformal_weight=w), v, f)
            for w in weights]
    today = bench.weights_row("goathead", len(v), fits).strip("| ").split(" | ")
    for w, old, new in zip(weights, row[2:], today[2:], strict=True):
        (flips, *figures, _), (new_flips, *new_figures, _) = old.split(", "), new.split(", ")
        assert flips == new_flips, (w, old, new)
        assert close(figures[0], float(new_figures[0]), ANGLE), (w, old, new)
        for x, y in zip(figures[1:], new_figures[1:], strict=True):
            assert close(x, float(y), AREA), (w, old, new)


@pytest.mark.slow  # the area-preserving map of the goat's head: about 2 s
def test_a_row_of_the_finest_level_table_is_today_s(mesh):
    bench = script("benchmarks/bench_area_preserving.py")
    text = section(*RESULTS)
    assert names_command(text, "python benchmarks/bench_area_preserving.py --cycles")
    assert header_of(text, "| mesh | V | finest-level cycles") == bench.CYCLES_HEADER
    _, n, cycles, start = table(text, "| mesh | V | finest-level cycles")["goathead"]
    v, f = mesh("goathead.obj")
    today, first = bench.finest_level(Registry().create("parameterisation", "area-preserving"), v, f)
    assert n == str(len(v)) and first is not None
    assert abs(int(cycles) - today) <= 1 and close(start, first, AREA), (cycles, start, today, first)


@pytest.mark.slow  # two area-preserving maps of the built-in blob: about 3 s
def test_the_blob_s_angles_are_today_s():
    """The built-in blob's mean angle error at conformal_weight 0 and 0.1, as the Results prose quotes them."""
    bench = script("benchmarks/bench_area_preserving.py")
    text = re.sub(r"\s+", " ", section(*RESULTS))
    assert ("`python benchmarks/bench_area_preserving.py --meshes builtin:blob --conformal-weights 0,0.1 "
            "--repeats 1`") in text
    v, f = bench.load("builtin:blob")
    registry = Registry()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        maps = [registry.create("parameterisation", "area-preserving", conformal_weight=w) for w in (0.0, 0.1)]
        angles = [p.fit(v, f).quality.angle_mean for p in maps]
    stated = re.search(rf"built-in blob of {len(v)} vertices: ([\d.]+) against ([\d.]+)", text)
    assert stated, "the Results prose quotes the blob's angles"
    assert all(close(x, y, ANGLE) for x, y in zip(stated.groups(), angles, strict=True)), (stated.groups(), angles)


# -- docs/parameterisations.md: auto and the default run ---------------------------------------------


def test_a_row_of_the_auto_table_is_today_s(mesh):
    text = section("parameterisations.md", "The default map: `auto`")
    assert names_command(text, "python benchmarks/bench_auto.py")
    row = table(text, "| mesh | V | map chosen")["goathead"]
    v, f = mesh("goathead.obj")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        smap = Registry().create("parameterisation", "auto").fit(v, f)
    assert row[1:5] == [str(len(v)), smap.chosen, str(smap.folds), smap.quality.choice]


DEFAULT_RUN = ("parameterisations.md", "The default run on real meshes")


@pytest.mark.parametrize("name", ["spot", "bob"])
def test_a_row_of_the_default_run_table_is_today_s(mesh, name):
    """Diagonal, RMS radius and the exact expected displacement (computed, not sampled) as the page shows them."""
    bench = script("benchmarks/bench_default_run.py")
    text = section(*DEFAULT_RUN)
    assert names_command(text, "python benchmarks/bench_default_run.py")
    assert header_of(text, "| mesh | diagonal") == bench.HEADER
    m = mesh(f"{name}.obj")
    committed = table(text, "| mesh | diagonal")[bench.LABELS.get(name, name)]
    today = bench.row(name, m).strip("| ").split(" | ")
    assert committed[:4] == today[:4]


# -- docs/wavelets.md: the contrast of localised noise -----------------------------------------------


def test_the_localised_contrast_is_today_s():
    bench = script("benchmarks/bench_localised_contrast.py")
    text = section("wavelets.md", "`localised`")
    text = text[text.index("**Contrast.**"):]
    assert names_command(text, "python benchmarks/bench_localised_contrast.py")
    text = re.sub(r"\s+", " ", text)
    base = bench.ratios()
    assert (f"region = the {base['head']} head vertices covered by {base['discs']} discs of radius "
            f"{base['radius']:.3f} rad, `falloff` {base['falloff']:.3f}") in text
    assert f"on the {base['beyond']} vertices beyond the fall-off: exact {base['exact']:.3g}," in text
    assert f"with `inside = outside` the ratio is {bench.ratios(inside=0.1)['exact']:#.3g} exactly" in text
    assert f"Raising `min_level` to 2 gives {bench.ratios(min_level=2)['exact']:#.3g}" in text
    assert f"to 3 (at level 4) {bench.ratios(level=4, min_level=3)['exact']:#.3g}" in text


# -- docs/compare.md: harmonics through each map on the hard meshes ----------------------------------


HARD = ("compare.md", "The area-preserving map on the hard meshes")


@pytest.mark.slow  # spot through three maps in harmonics to degree 31: about 8 s
def test_the_spot_rows_of_the_hard_mesh_table_are_today_s(mesh):
    bench = script("benchmarks/bench_hard_meshes.py")
    text = section(*HARD)
    assert names_command(text, "python benchmarks/bench_hard_meshes.py")
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| mesh | K |"))
    committed = [line for line in lines[start + 2:] if line.startswith("| spot |")]
    result = bench.compare({"spot": mesh("spot.obj")}, budgets=bench.SHOWN, samples=100)
    today = bench.table_rows(result, ["spot"])
    assert len(committed) == len(today) == len(bench.SHOWN)
    number = re.compile(r"[\d.]+")
    for old, new in zip(committed, today, strict=True):
        old_cells, new_cells = old.strip("| ").split(" | "), new.strip("| ").split(" | ")
        assert old_cells[:2] == new_cells[:2]
        for a, b in zip(old_cells[2:], new_cells[2:], strict=True):
            assert ("**" in a) == ("**" in b), (old, new)  # the same map is best
            assert a.startswith("refuses") == b.startswith("refuses"), (old, new)
            for x, y in zip(number.findall(a), number.findall(b), strict=True):
                assert close(x, float(y), AREA), (old, new)


def test_the_fold_contrast_names_its_command():
    """Point 6 of compare.md (4096 harmonics on the armadillo, a minute of CPU): only its command is checked."""
    text = re.sub(r"\s+", " ", section("compare.md", "Results"))
    point = text[text.index("6. **The map matters as much as the basis.**"):text.index("7. **Cost.**")]
    assert "`python benchmarks/bench_hard_meshes.py --folds`" in point
    assert "--folds" in script("benchmarks/bench_hard_meshes.py").__doc__


# -- docs/model.md: displacement correlation against geodesic distance ------------------------------


@pytest.mark.slow  # geodesics from 24 sources and two maps of the goat's head: about 5 s
def test_the_goat_s_row_of_the_correlation_table_is_today_s(mesh):
    example = script("examples/correlation_distance.py")
    text = section("model.md", "Representation independence, measured")
    assert names_command(text, "python examples/correlation_distance.py")
    assert header_of(text, "| mesh | manifold-harmonics").startswith("| mesh | " + " | ".join(example.LABELS) + " |")
    committed = table(text, "| mesh | manifold-harmonics")["goathead"]
    labels = ("SH, radial", "SH, area-preserving")
    _, laws = example.mesh_curves(mesh("goathead.obj"), 15, 24, labels=labels)
    for label in labels:
        cell = committed[1 + example.LABELS.index(label)]
        old = [float(x) for x in re.findall(r"[\d.]+", cell)]
        new = [float(x) for x in re.findall(r"[\d.]+", example.at_distance(laws[label]))]
        assert old == pytest.approx(new, abs=0.01), (label, cell)
