"""The reconstruction comparison on small built-in shapes: rows, skips, tables, figures and the CLI.

The main case holds the three analytic functions, a blob small enough that the wavelet
bases exceed ``V / 2`` elements at the largest budget, and a torus, which the conformal
map refuses (genus 1) and the radial map folds: every kind of skip a mesh can cause.
"""

import csv
import itertools
import math
import re
import types

import pytest

import stochshape.compare as compare_module
from stochshape import Registry, hookimpl
from stochshape.cli import main
from stochshape.compare import (
    ALL,
    MEASURES,
    MODES,
    SKIP_CAUSES,
    compare_reconstruction,
    sphere_functions,
    write_results,
)
from stochshape.compare.figures import FUNCTIONS_FIGURE, MODE_STYLES, figure_inputs, input_figure, overview_figure
from stochshape.compare.report import table_lines
from stochshape.errors import InvalidParameterError, NumericalError
from stochshape.shapes import blob, torus
from stochshape_plugins.harmonics import SphericalHarmonics

pytestmark = pytest.mark.slow  # the module's comparison fixture and the CLI run take about 28 s of CPU

BUDGETS = (4, 16, 64)
BLOB = "small_blob"  # an underscore, to be escaped in LaTeX
FORMATS = ("png", "pdf")
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-"}


@pytest.fixture(scope="module", autouse=True)
def _maps_to_the_sphere_only():
    """These tests are about bases on the sphere and their maps; tests/test_manifold.py compares a basis of the mesh."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("STOCHSHAPE_BLOCK_PLUGINS", "manifold")
        yield


def compared_maps(registry: Registry) -> list[str]:
    """The maps a comparison measures: every registered one but those that only choose among the others (auto)."""
    names = registry.names("parameterisation")
    return [n for n in names if not registry.get("parameterisation", n).selector]


@pytest.fixture(scope="module")
def registry(_maps_to_the_sphere_only):
    return Registry()


@pytest.fixture(scope="module")
def result():
    meshes = {BLOB: blob(subdivisions=2), "torus": torus(sections=12)}  # 162 and 72 vertices
    return compare_reconstruction(meshes, budgets=BUDGETS, reference_degree=63, surface_samples=2000)


@pytest.fixture(scope="module")
def written(result, tmp_path_factory):
    folder = tmp_path_factory.mktemp("compare")
    return folder, write_results(result, folder, formats=FORMATS)


def by(rows, **keys):
    return [r for r in rows if all(getattr(r, k) == v for k, v in keys.items())]


def grid(inputs, params, bases, budgets):
    """Every (input, map, basis, K, mode) a comparison must account for."""
    return set(itertools.product(inputs, params, bases, budgets, MODES))


# -- rows and skips -----------------------------------------------------------------------------


def test_every_combination_is_a_row_or_a_skip_with_a_reason(result, registry):
    bases, params = registry.names("basis"), compared_maps(registry)
    expected = grid(sphere_functions(), ["-"], bases, BUDGETS) | grid([BLOB, "torus"], params, bases, BUDGETS)
    measured = [(r.input, r.parameterisation, r.basis, r.K, r.mode) for r in result.rows]
    assert len(measured) == len(set(measured)), "a combination is measured twice"
    assert set(measured) <= expected
    for combo in expected:
        skips = [s for s in result.skipped if s.covers(*combo)]
        assert len(skips) <= 1, (combo, skips)
        assert (combo in measured) != bool(skips), (combo, "neither measured nor skipped, or both")
    for s in result.skipped:
        assert s.cause in SKIP_CAUSES and len(s.reason) > 20, s
    assert result.budgets == BUDGETS and set(result.bases) == set(bases)


def test_each_kind_of_mesh_skip_is_recorded(result):
    refused = by(result.skipped, input="torus", parameterisation="conformal")
    assert [(s.basis, s.K, s.mode, s.cause) for s in refused] == [(ALL, ALL, ALL, "map-refused")]
    assert "genus 1" in refused[0].reason
    folds = by(result.skipped, input="torus", parameterisation="radial")
    assert [(s.basis, s.K, s.mode, s.cause) for s in folds] == [(ALL, ALL, ALL, "map-folds")]
    assert re.search(r"folds \d+ of \d+ triangles", folds[0].reason)
    assert not by(result.rows, input="torus")
    # 162 vertices: the wavelet bases for K = 64 have 192 elements, more than V/2 = 81.
    for param in ("conformal", "radial"):
        for basis in ("healpix-haar", "wavelet"):
            (skip,) = by(result.skipped, input=BLOB, parameterisation=param, basis=basis)
            assert (skip.K, skip.mode, skip.cause) == (64, ALL, "too-few-vertices")
            assert "192 elements" in skip.reason and "V/2 = 81" in skip.reason
            assert {r.K for r in by(result.rows, input=BLOB, parameterisation=param, basis=basis)} == {4, 16}
    assert {r.K for r in by(result.rows, input=BLOB, basis="spherical-harmonics")} == set(BUDGETS)


def test_a_folding_map_is_measured_when_folds_are_allowed():
    result = compare_reconstruction({"torus": torus(sections=12)}, {}, budgets=(4,), allow_folds=True,
                                    surface_samples=200)
    assert by(result.rows, parameterisation="radial", K=4)
    assert not by(result.skipped, parameterisation="radial")
    # the maps of closed genus-0 surfaces refuse the torus: every other registered map but auto, which only
    # chooses among them
    reg = Registry()
    maps = {n for n in reg.names("parameterisation") if not reg.get("parameterisation", n).selector}
    assert "auto" in reg.names("parameterisation") and "auto" not in maps
    refusing = sorted(maps - {"radial"})
    assert sorted(s.parameterisation for s in result.skipped) == refusing
    assert {s.cause for s in result.skipped} == {"map-refused"}


class _Sizeless(SphericalHarmonics):
    name = "sizeless"

    @classmethod
    def with_size(cls, size):
        raise NotImplementedError("no size parameter")


class _SmallHarmonics(SphericalHarmonics):
    name = "small-harmonics"

    @classmethod
    def with_size(cls, size):
        if size > 16:
            raise InvalidParameterError(f"at most 16 elements, not {size}")
        return super().with_size(size)


def _registry_with(*classes) -> Registry:
    plugin = types.ModuleType("compare_test_bases")
    plugin.register_bases = hookimpl(lambda: list(classes))
    plugin.register_bases.__name__ = "register_bases"
    return Registry([plugin])


def test_budgets_a_basis_cannot_be_built_at_are_recorded():
    reg = _registry_with(_Sizeless, _SmallHarmonics)
    result = compare_reconstruction({}, {"cubic": lambda p: p[:, 0] ** 3}, budgets=BUDGETS, registry=reg,
                                    reference_degree=15)
    assert [(s.basis, s.K, s.cause) for s in by(result.skipped, basis="sizeless")] == [("sizeless", ALL, "no-size")]
    (small,) = by(result.skipped, basis="small-harmonics")
    assert (small.input, small.K, small.mode, small.cause) == ("cubic", 64, ALL, "no-size")
    assert "at most 16" in small.reason
    # Truncating an orthonormal basis does not depend on its size: the same errors as the full harmonics.
    for r in by(result.rows, basis="small-harmonics"):
        (full,) = by(result.rows, basis="spherical-harmonics", K=r.K, mode=r.mode)
        assert r.rel_l2 == pytest.approx(full.rel_l2, rel=1e-9, abs=1e-14)
    assert {r.K for r in by(result.rows, basis="small-harmonics")} == {4, 16}


def test_a_singular_fit_is_recorded_for_its_budget_or_for_every_budget(monkeypatch):
    solve = compare_module.solve_normal_equations

    def refuse_4_and_16(gram, rhs, *, what):
        if gram.shape[0] in (4, 16):
            raise NumericalError(f"the Gram matrix is singular; {what}")
        return solve(gram, rhs, what=what)

    monkeypatch.setattr(compare_module, "solve_normal_equations", refuse_4_and_16)
    # 42 vertices: harmonics at K = 16 (16 elements, its full fit), the wavelet bases at K = 4 (12).
    result = compare_reconstruction({"tiny": blob(subdivisions=1)}, {}, budgets=(4, 16), surface_samples=200)
    singular = {(s.parameterisation, s.basis, s.K, s.mode) for s in result.skipped if s.cause == "fit-singular"}
    for param in result.parameterisations:
        assert (param, "spherical-harmonics", ALL, ALL) in singular
        for basis, mode in itertools.product(("healpix-haar", "wavelet"), MODES):
            assert (param, basis, 4, mode) in singular
    assert not by(result.rows, basis="spherical-harmonics") and not by(result.rows, K=4)
    assert all("determine the" in s.reason for s in result.skipped if s.cause == "fit-singular")


# -- errors -------------------------------------------------------------------------------------


def test_harmonic_error_decreases_with_k_for_smooth_inputs(result):
    for inp, param in (("smooth", "-"), (BLOB, "conformal"), (BLOB, "radial")):
        for mode in MODES:
            sel = sorted(by(result.rows, input=inp, basis="spherical-harmonics", mode=mode, parameterisation=param),
                         key=lambda r: r.K)
            err = [r.rel_l2 for r in sel]
            assert len(err) == len(BUDGETS) and all(b < a for a, b in zip(err, err[1:])), (inp, mode, err)
    (smooth,) = by(result.rows, input="smooth", basis="spherical-harmonics", mode="linear", K=64)
    assert smooth.rel_l2 < 0.05


def test_best_k_is_never_worse_than_linear_for_functions_in_harmonics(result):
    """Harmonics are orthonormal on the reference grid, so keeping the largest K coefficients is optimal."""
    best = by(result.rows, kind="function", basis="spherical-harmonics", mode="best")
    assert len(best) == len(sphere_functions()) * len(BUDGETS)
    for r in best:
        (lin,) = by(result.rows, input=r.input, basis=r.basis, mode="linear", K=r.K)
        assert r.rel_l2 <= lin.rel_l2 * (1 + 1e-9), (r.input, r.K)


def test_band_limited_function_is_exact():
    """A degree-3 polynomial on the sphere is reproduced exactly by 16 harmonics."""
    result = compare_reconstruction({}, {"cubic": lambda p: p[:, 0] ** 3 - p[:, 1] * p[:, 2]},
                                    budgets=(16,), reference_degree=31)
    (r,) = by(result.rows, basis="spherical-harmonics", mode="linear")
    assert r.rel_l2 < 1e-13


def test_mesh_errors_are_consistent(result):
    mesh_rows = by(result.rows, kind="mesh")
    assert mesh_rows
    for r in mesh_rows:
        assert all(math.isfinite(getattr(r, m)) and getattr(r, m) >= 0 for m in MEASURES), r
        assert r.rms <= r.chamfer * 10 + 1e-3
        assert r.chamfer <= r.hausdorff, "the largest distance is at least the mean one"
        # the times are recorded (positive, finite seconds); how long they are is not a test's business
        assert all(math.isfinite(t) and t > 0 for t in (r.encode_s, r.decode_s)), (r.encode_s, r.decode_s)
    for r in by(result.rows, kind="function"):
        assert math.isfinite(r.rel_l2) and all(math.isnan(getattr(r, m)) for m in ("rms", "chamfer", "hausdorff"))


# -- tables -------------------------------------------------------------------------------------


def markdown_sections(text):
    """``{title: lines}`` of the ``## `` sections."""
    sections, current = {}, None
    for line in text.splitlines():
        if line.startswith("## "):
            current = sections.setdefault(line[3:], [])
        elif current is not None:
            current.append(line)
    return sections


def markdown_table(lines):
    """``(header, rows)`` of the one table in ``lines``, cells stripped."""
    table = [[c.strip() for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])] for line in lines if line.startswith("|")]
    assert table and all(re.fullmatch(r"-+:?", c) for c in table[1]), lines
    return table[0], table[2:]


TITLES = {"rel_l2": "Relative L2 error", "rms": "RMS vertex distance", "chamfer": "Chamfer distance",
          "hausdorff": "Hausdorff distance"}


def test_summary_has_a_table_per_measure_with_every_measurement(result, written):
    folder, _ = written
    sections = markdown_sections((folder / "summary.md").read_text())
    assert list(sections) == [*TITLES.values(), "Chosen maps", "Skipped"]
    for measure, title in TITLES.items():
        header, rows = markdown_table(sections[title])
        assert header == ["input", "map", "basis", "mode"] + [f"K = {k}" for k in BUDGETS]
        selected = [r for r in result.rows if measure == "rel_l2" or r.kind == "mesh"]
        assert {tuple(row[:4]) for row in rows} == {(r.input, r.parameterisation, r.basis, r.mode) for r in selected}
        assert len(rows) == len({tuple(row[:4]) for row in rows}), "a line appears twice"
        for row in rows:
            for K, cell in zip(BUDGETS, row[4:]):
                found = by(selected, input=row[0], parameterisation=row[1], basis=row[2], mode=row[3], K=K)
                if found:
                    assert cell.strip("*") == f"{getattr(found[0], measure):.3g}", (measure, row, K)
                else:
                    assert cell == "—" and result.skip_for(row[0], row[1], row[2], K, row[3]) is not None
        if measure != "rel_l2":
            assert "Meshes only" in " ".join(sections[title]) and not {row[0] for row in rows} & set(sphere_functions())


def test_a_selector_names_the_map_it_chose_and_adds_no_rows(result, written, registry):
    """auto gives the blob radial projection (star-shaped) and refuses the torus; neither adds a row."""
    selectors = [n for n in registry.names("parameterisation") if registry.get("parameterisation", n).selector]
    assert selectors == ["auto"] and "auto" not in result.parameterisations
    assert not by(result.rows, parameterisation="auto") and not by(result.skipped, parameterisation="auto")
    choices = {(c.input, c.parameterisation): c for c in result.choices}
    assert set(choices) == {(BLOB, "auto"), ("torus", "auto")}
    assert choices[BLOB, "auto"].chosen == "radial" and "radial chosen" in choices[BLOB, "auto"].reason
    assert choices["torus", "auto"].chosen == "" and "manifold-harmonics" in choices["torus", "auto"].reason
    folder, _ = written
    section = markdown_sections((folder / "summary.md").read_text())["Chosen maps"]
    header, rows = markdown_table(section)
    assert header == ["input", "map", "chosen", "measured", "reason"]
    assert [row[:4] for row in rows] == [[BLOB, "auto", "radial", "yes"], ["torus", "auto", "—", "no"]]


def test_the_smallest_error_of_each_input_and_map_is_bold(result, written):
    folder, _ = written
    _, rows = markdown_table(markdown_sections((folder / "summary.md").read_text())["Chamfer distance"])
    for key, group in itertools.groupby(rows, key=lambda row: tuple(row[:2])):
        group = list(group)
        for j, K in enumerate(BUDGETS):
            values = [float(row[4 + j].strip("*")) for row in group if row[4 + j] != "—"]
            bold = [float(row[4 + j].strip("*")) for row in group if row[4 + j].startswith("**")]
            assert bold and set(bold) == {min(values)}, (key, K)


def test_summary_lists_every_skip_with_its_reason(result, written):
    folder, _ = written
    header, rows = markdown_table(markdown_sections((folder / "summary.md").read_text())["Skipped"])
    assert header == ["input", "map", "basis", "K", "mode", "cause", "reason"]
    assert [tuple(row) for row in rows] == [
        (s.input, s.parameterisation, s.basis, str(s.K), s.mode, s.cause, s.reason) for s in result.skipped
    ]
    assert {row[5] for row in rows} == {"map-refused", "map-folds", "too-few-vertices"}


def test_latex_tables_are_booktabs_with_a_line_per_table_line(result, written):
    folder, _ = written
    tex = (folder / "summary.tex").read_text()
    tables = re.findall(r"\\begin\{tabular\}.*?\\end\{tabular\}", tex, flags=re.S)
    assert len(tables) == len(MEASURES) == tex.count("\\begin{table}")
    for measure, table in zip(MEASURES, tables):
        assert f"\\label{{tab:compare-{measure.replace('_', '-')}}}" in tex
        assert table.count("\\toprule") == table.count("\\bottomrule") == 1
        body = table.split("\\midrule", 1)[1].split("\\bottomrule")[0]
        lines = [ln for ln in body.splitlines() if ln.endswith("\\\\")]
        assert len(lines) == len(table_lines(result, measure))
        assert all(ln.count("&") == 3 + len(BUDGETS) for ln in lines)
    assert "small\\_blob" in tex and "small_blob" not in tex.replace("small\\_blob", "")
    assert "\\hline" not in tex


# -- figures ------------------------------------------------------------------------------------


def test_figures_have_one_legend_and_one_colour_per_basis(result):
    figures = [input_figure(result, name) for name in figure_inputs(result)] + [overview_figure(result)]
    assert figure_inputs(result) == [FUNCTIONS_FIGURE, BLOB]  # the torus has no measurement
    colours, styles = {}, {}
    for fig in figures:
        assert len(fig.legends) == 1
        assert all(ax.get_legend() is None for ax in fig.axes)
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert len(labels) == len(set(labels))
        for ax in fig.axes:
            for line in ax.get_lines():
                basis, mode = re.fullmatch(r"(.+) \((\w+)\)", line.get_label()).groups()
                assert basis in labels
                colours.setdefault(basis, set()).add(line.get_color())
                styles.setdefault(mode, set()).add(line.get_linestyle())
    assert set(colours) == set(result.bases)
    assert all(len(c) == 1 for c in colours.values()), colours
    assert len({next(iter(c)) for c in colours.values()}) == len(colours), "two bases share a colour"
    assert styles == {mode: {MODE_STYLES[mode]} for mode in MODES} and MODE_STYLES["linear"] != MODE_STYLES["best"]


def test_mesh_figure_has_a_row_per_map_and_a_column_per_measure(result):
    fig = input_figure(result, BLOB)
    maps = sorted({r.parameterisation for r in by(result.rows, input=BLOB)})
    assert [ax.get_title() for ax in fig.axes] == list(MEASURES.values()) * len(maps)
    assert [ax.get_ylabel().split("\n")[0] for ax in fig.axes[::4]] == [f"{m} map" for m in maps]
    assert all(ax.get_xscale() == ax.get_yscale() == "log" for ax in fig.axes)
    with pytest.raises(InvalidParameterError, match="torus"):
        input_figure(result, "torus")


def test_figure_files_have_distinct_safe_names():
    from stochshape.compare.figures import _slugs

    assert _slugs([FUNCTIONS_FIGURE, "functions", "a b", "a_b", "A_B", "../x"]) == [
        "functions", "functions-2", "a_b", "a_b-2", "A_B-3", "x"]


def test_every_output_is_written(result, written):
    folder, paths = written
    figures = [f"errors.{f}" for f in FORMATS] + [f"figures/{n}.{f}" for n in (FUNCTIONS_FIGURE, BLOB) for f in FORMATS]
    assert list(paths) == ["results.csv", "skipped.csv", "summary.md", "summary.tex", *figures]
    for name in figures:
        assert (folder / name).read_bytes().startswith(MAGIC[name.rsplit(".", 1)[1]]), name
    with open(folder / "results.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(result.rows)
    assert {"input", "parameterisation", "basis", "K", "mode", "rel_l2", "rms", "chamfer", "hausdorff"} <= set(table[0])
    with open(folder / "skipped.csv") as fh:
        skipped = list(csv.DictReader(fh))
    assert [(s["input"], s["parameterisation"], s["basis"], s["K"], s["cause"], s["reason"]) for s in skipped] == [
        (s.input, s.parameterisation, s.basis, str(s.K), s.cause, s.reason) for s in result.skipped
    ]
    assert not [p for p in folder.rglob("*") if p.name.startswith(".")], "a temporary file was left behind"


def test_unknown_figure_format_is_refused(result, tmp_path):
    with pytest.raises(InvalidParameterError, match="jpg"):
        write_results(result, tmp_path, formats=("jpg",))


# -- command line -------------------------------------------------------------------------------


def test_cli_compare_writes_and_names_every_output(tmp_path, capsys):
    out = tmp_path / "cmp"
    args = ["compare", "builtin:blob", "builtin:torus", "--no-functions", "--budgets", "4,16", "--samples", "200",
            "--formats", "png", "--out", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "skips" in printed and "skipped.csv" in printed and "figures/blob.png" in printed
    assert (out / "errors.png").is_file() and (out / "figures" / "blob.png").is_file()
    assert not (out / "errors.pdf").exists() and not (out / "figures" / "torus.png").exists()
    with open(out / "skipped.csv") as fh:
        causes = {(s["input"], s["parameterisation"]): s["cause"] for s in csv.DictReader(fh)}
    expected = {("torus", name): "map-refused" for name in compared_maps(Registry())}
    expected[("torus", "radial")] = "map-folds"
    assert causes == expected


def test_cli_compare_refuses_an_unknown_format_before_comparing(tmp_path, capsys):
    assert main(["compare", "builtin:blob", "--formats", "png,gif", "--out", str(tmp_path)]) == 1
    assert "--formats" in capsys.readouterr().err and not any(tmp_path.iterdir())
