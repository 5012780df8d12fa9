"""The reconstruction comparison on a small built-in shape: outputs and the orderings it can be sure of."""

import csv

import numpy as np
import pytest

from stochshape.cli import main
from stochshape.compare import compare_reconstruction, sphere_functions, write_results
from stochshape.shapes import blob

BUDGETS = (4, 16, 64)


@pytest.fixture(scope="module")
def rows():
    return compare_reconstruction({"blob": blob(subdivisions=3)}, budgets=BUDGETS, reference_degree=63)


def by(rows, **keys):
    return [r for r in rows if all(getattr(r, k) == v for k, v in keys.items())]


def test_every_input_basis_budget_and_mode_has_a_row(rows, registry):
    functions = set(sphere_functions())
    assert {r.input for r in rows} == functions | {"blob"}
    assert {r.mode for r in rows} == {"linear", "best"}
    assert {r.K for r in rows} == set(BUDGETS)
    assert "radial" in {r.parameterisation for r in by(rows, input="blob")}
    assert "spherical-harmonics" in {r.basis for r in rows}


def test_harmonic_error_decreases_with_k_for_smooth_inputs(rows):
    for inp in ("smooth", "blob"):
        for mode in ("linear", "best"):
            sel = sorted(by(rows, input=inp, basis="spherical-harmonics", mode=mode, parameterisation=
                            "-" if inp == "smooth" else "radial"), key=lambda r: r.K)
            err = [r.rel_l2 for r in sel]
            assert all(b < a for a, b in zip(err, err[1:])), (inp, mode, err)
    smooth = by(rows, input="smooth", basis="spherical-harmonics", mode="linear", K=64)[0]
    assert smooth.rel_l2 < 0.05


def test_best_k_is_never_worse_than_linear_for_functions_in_harmonics(rows):
    """Harmonics are orthonormal on the reference grid, so keeping the largest K coefficients is optimal."""
    for r in by(rows, kind="function", basis="spherical-harmonics", mode="best"):
        lin = by(rows, input=r.input, basis=r.basis, mode="linear", K=r.K)[0]
        assert r.rel_l2 <= lin.rel_l2 * (1 + 1e-9), (r.input, r.K)


def test_band_limited_function_is_exact(registry):
    """A degree-3 polynomial on the sphere is reproduced exactly by 16 harmonics."""
    rows = compare_reconstruction({}, {"cubic": lambda p: p[:, 0] ** 3 - p[:, 1] * p[:, 2]},
                                  budgets=(16,), reference_degree=31)
    r = by(rows, basis="spherical-harmonics", mode="linear")[0]
    assert r.rel_l2 < 1e-13


def test_mesh_errors_are_consistent(rows):
    for r in by(rows, input="blob"):
        assert 0 <= r.rms <= r.chamfer * 10 + 1e-3 and np.isfinite(r.chamfer)
        assert r.encode_s >= 0 and r.decode_s >= 0


def test_outputs_are_written(tmp_path, rows):
    paths = write_results(rows, tmp_path)
    with open(paths["csv"]) as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(rows)
    assert {"input", "parameterisation", "basis", "K", "mode", "rel_l2", "rms", "chamfer"} <= set(table[0])
    assert "## blob (radial)" in paths["table"].read_text()
    assert paths["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_compare(tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", "builtin:sphere", "--budgets", "4,9", "--reference-degree", "15", "--out", str(out)]) == 0
    assert (out / "results.csv").is_file() and (out / "errors.png").is_file()
