"""Manifold harmonics: the spectrum of the sphere, the exact law, the sphere's covariance,
independence of the resolution, any topology, and the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from stochshape import Simulator, load
from stochshape.cli import main
from stochshape.errors import IncompatibleComponentsError, InputError, MeshError, NumericalError
from stochshape.shapes import sphere
from stochshape.testing.data import holed_sphere
from stochshape_plugins.harmonics import SphericalHarmonics
from stochshape_plugins.manifold import Intrinsic, ManifoldHarmonics


def _sim(n_modes=36, s=2.0, scale=0.05, **basis):
    return Simulator.from_config(
        {
            "basis": {"name": "manifold-harmonics", "n_modes": n_modes, **basis},
            "parameterisation": {"name": "intrinsic"},
            "covariance": {"name": "bessel", "s": s, "scale": scale},
            "process": {"name": "brownian"},
        }
    )


def _midpoint_subdivision(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each triangle split in four at its edge midpoints: the same surface, the old vertices first."""
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    unique, inverse = np.unique(np.sort(edges, axis=1), axis=0, return_inverse=True)
    mid = len(v) + inverse.reshape(3, len(f))
    a, b, c = f.T
    m01, m12, m20 = mid
    faces = np.concatenate(
        [np.stack(t, axis=1) for t in ((a, m01, m20), (b, m12, m01), (c, m20, m12), (m01, m12, m20))]
    )
    return np.vstack([v, 0.5 * (v[unique[:, 0]] + v[unique[:, 1]])]), faces


def _vertex_variance(sim: Simulator, v: np.ndarray, f: np.ndarray, t: float = 1.0) -> np.ndarray:
    """Exact per-coordinate variance of each vertex's displacement at time t of a Brownian run."""
    bound = sim.on_mesh(_mesh(v, f))
    frame = bound.measure(_mesh(v, f))
    phi = bound.basis.vectors
    return frame.scale**2 * t * (phi**2) @ bound.eigenvalues


def _mesh(v, f):
    from stochshape.mesh import Mesh

    return Mesh(v, f)


# -- the spectrum ------------------------------------------------------------------------------


def test_unit_icosphere_spectrum_is_l_l_plus_1_with_multiplicity_2l_plus_1():
    v, f = sphere(5)
    assert len(v) >= 10_000
    b = ManifoldHarmonics(n_modes=36).bind(v, f)
    lam = b.eigenvalues
    degree = np.repeat(np.arange(6), 2 * np.arange(6) + 1)  # l <= 5, 2l + 1 times each
    exact = degree * (degree + 1.0)
    assert abs(lam[0]) < 1e-9
    rel = np.abs(lam[1:] - exact[1:]) / exact[1:]
    assert rel.max() < 0.01, f"largest relative eigenvalue error {rel.max():.2e}"
    np.testing.assert_array_equal(b.levels, degree)
    # M-orthonormal, and the frequencies make the Bessel law (1 + lambda)^(-s)
    phi, m = b.vectors, b.masses
    assert np.abs(phi.T @ (phi * m[:, None]) - np.eye(36)).max() < 1e-9
    f_k = b.frequencies
    np.testing.assert_allclose(f_k * (f_k - 1.0), lam, rtol=1e-12, atol=1e-12)


def test_the_basis_and_law_do_not_depend_on_the_units_of_the_mesh():
    v, f = sphere(3)
    v = v * np.array([1.3, 1.0, 0.7])
    sim = _sim(n_modes=16)
    a = sim.run(v, f, steps=3, seed=5)
    b = sim.run(7.0 * v + 2.0, f, steps=3, seed=5)
    moved = np.abs(a.vertices - v).max()
    np.testing.assert_allclose(b.vertices, 7.0 * a.vertices + 2.0, rtol=0, atol=1e-7 * 7.0 * moved)
    np.testing.assert_allclose(sim.on_mesh(_mesh(7.0 * v, f)).eigenvalues, sim.on_mesh(_mesh(v, f)).eigenvalues,
                               rtol=1e-8)


# -- the exact law -----------------------------------------------------------------------------


def test_brownian_per_eigenvalue_variances_match_the_covariance():
    """Each coefficient's variance at t is lambda_k t (chi-square bound), and the vertices carry it."""
    v, f = sphere(4)
    sim = _sim(n_modes=25)
    P, t_end = 400, 2.0
    traj = sim.run(v, f, steps=2, t_end=t_end, seed=3, n_paths=P)
    bound = sim.on_mesh(_mesh(v, f))
    lam = bound.eigenvalues
    np.testing.assert_allclose(lam, 0.05 * (1.0 + bound.basis.eigenvalues) ** -2.0, rtol=1e-12)
    x = traj.increments[:, -1]  # (P, K, 3)
    n = 3 * P
    var = (x**2).sum(axis=(0, 2)) / n  # the mean is 0 exactly
    # n var / (lambda t) is chi-square with n degrees of freedom: two-sided 1e-4 bound, Bonferroni over K
    lo, hi = scipy.stats.chi2.ppf([1e-4 / (2 * len(lam)), 1 - 1e-4 / (2 * len(lam))], n) / n
    ratio = var / (lam * t_end)
    assert np.all((ratio > lo) & (ratio < hi)), f"variance ratios in [{ratio.min():.3f}, {ratio.max():.3f}]"
    # the vertices move by R Phi (c(t) - c(0)): projecting back with the mass gives the coefficients
    phi, m, R = bound.basis.vectors, bound.basis.masses, traj.frame.scale
    back = np.einsum("vk,v,pvc->pkc", phi, m, traj.vertices[:, -1] - v) / R
    np.testing.assert_allclose(back, x, atol=1e-9 * np.abs(x).max())


def test_the_contract_kit_accepts_both_components():
    from stochshape.testing import check_component

    assert check_component(ManifoldHarmonics).passed
    assert check_component(Intrinsic).passed


# -- the sphere's covariance, two ways ---------------------------------------------------------


def test_on_the_unit_sphere_the_vertex_covariance_matches_spherical_harmonics_under_radial():
    """Both are the Bessel law (1 - Delta)^(-s) on the sphere; they differ by the discretisation.

    Linear finite elements on a mesh of longest edge ``h`` have relative eigenvalue errors
    of about ``lambda h^2 / 12`` (the interpolation constant of linear elements), and the
    Bessel weight ``(1 + lambda)^(-s)`` turns a relative eigenvalue error ``e`` into at
    most ``s e`` relative error of the weight. The bound on the relative Frobenius error of
    the vertex covariance is therefore ``s lambda_L h^2 / 12`` with ``lambda_L = L (L + 1)``
    the highest eigenvalue kept (measured: 0.003 to 0.005 at 642 and 2562 vertices against
    bounds of 0.14 and 0.034).
    """
    L, s = 5, 2.0
    for sub in (3, 4):
        v, f = sphere(sub)
        h = max(np.linalg.norm(v[f[:, i]] - v[f[:, (i + 1) % 3]], axis=1).max() for i in range(3))
        mh = _sim(n_modes=(L + 1) ** 2, s=s, scale=1.0)
        phi = mh.on_mesh(_mesh(v, f)).basis.vectors
        R = mh.measure(_mesh(v, f)).scale
        c_mh = R**2 * (phi * mh.on_mesh(_mesh(v, f)).eigenvalues) @ phi.T
        sh = Simulator.from_config(
            {
                "basis": {"name": "spherical-harmonics", "max_degree": L},
                "parameterisation": {"name": "radial", "update": "radial"},
                "covariance": {"name": "bessel", "s": s, "scale": 1.0},
                "process": {"name": "brownian"},
            }
        )
        smap = sh.parameterisation.fit(v, f)
        Y = SphericalHarmonics(max_degree=L).evaluate(smap.points)
        r = smap.gains(v)
        c_sh = (r[:, None] * Y * sh.eigenvalues) @ (r[:, None] * Y).T
        err = np.linalg.norm(c_mh - c_sh) / np.linalg.norm(c_sh)
        bound = s * L * (L + 1) * h**2 / 12.0
        assert err < bound, (
            f"{len(v)} vertices: relative covariance error {err:.3g} above s L(L+1) h^2/12 = {bound:.3g}"
        )


# -- resolution independence -------------------------------------------------------------------


def test_a_mesh_and_its_midpoint_subdivision_give_the_same_vertex_standard_deviations(mesh):
    """Exact standard deviations at t = 1 at the shared vertices agree to 5 % (Spot, 2930 and 11 714 vertices)."""
    spot = mesh("spot.obj")
    v, f = spot.vertices, spot.faces
    v2, f2 = _midpoint_subdivision(v, f)
    assert len(v2) == len(v) + len(f) * 3 // 2
    sim = _sim(n_modes=48, s=2.0)
    sd1 = np.sqrt(_vertex_variance(sim, v, f))
    sd2 = np.sqrt(_vertex_variance(sim, v2, f2))[: len(v)]
    rel = np.abs(sd2 - sd1) / sd1
    assert rel.max() < 0.05, f"largest relative difference {rel.max():.3g} (median {np.median(rel):.3g})"


# -- any topology ------------------------------------------------------------------------------


def test_a_torus_and_an_open_mesh_run():
    from stochshape.shapes import torus

    for v, f, zeros in [(*torus(sections=24), 1), (*holed_sphere(3), 1)]:
        sim = _sim(n_modes=20)
        traj = sim.run(v, f, steps=4, seed=1)
        assert np.all(np.isfinite(traj.vertices)) and not np.array_equal(traj.vertices[-1], v)
        lam = sim.on_mesh(_mesh(v, f)).basis.eigenvalues
        assert np.count_nonzero(lam < 1e-8) == zeros and lam[zeros] > 1e-3


def test_several_components_are_supported_each_with_its_own_constant_mode():
    v, f = sphere(2)
    v2, f2 = np.vstack([v, v + [3.0, 0.0, 0.0]]), np.vstack([f, f + len(v)])
    b = ManifoldHarmonics(n_modes=8).bind(v2, f2)
    assert b.n_components == 2
    assert np.count_nonzero(b.eigenvalues < 1e-8) == 2 and b.eigenvalues[2] > 0.1
    traj = _sim(n_modes=8).run(v2, f2, steps=2, seed=0)
    assert np.all(np.isfinite(traj.vertices))


# -- refusals ------------------------------------------------------------------------------------


def test_bad_input_gets_one_line_each():
    v, f = sphere(1)  # 42 vertices
    with pytest.raises(MeshError, match="n_modes below 42") as exc:
        ManifoldHarmonics(n_modes=42).bind(v, f)
    assert "\n" not in str(exc.value)
    # three triangles on one edge
    nv = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], dtype=float)
    nf = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(MeshError, match="manifold mesh"):
        ManifoldHarmonics(n_modes=2).bind(nv, nf)
    with pytest.raises(MeshError, match="repair"):
        ManifoldHarmonics(n_modes=2).bind(np.vstack([v, [[5.0, 5.0, 5.0]]]), f)
    with pytest.raises(InputError, match="not bound to a mesh"):
        ManifoldHarmonics(n_modes=4).evaluate(v)
    with pytest.raises(IncompatibleComponentsError, match="intrinsic"):
        Simulator.from_config({"basis": {"name": "manifold-harmonics"}, "parameterisation": {"name": "radial"}})
    with pytest.raises(IncompatibleComponentsError, match="spherical-harmonics"):
        Simulator.from_config({"parameterisation": {"name": "intrinsic"}})


def test_an_eigen_solve_that_does_not_converge_says_what_to_change(monkeypatch):
    import scipy.sparse.linalg as spla

    def fail(*args, **kwargs):
        raise spla.ArpackNoConvergence("no convergence", np.zeros(1), np.zeros((3, 1)))

    monkeypatch.setattr(spla, "eigsh", fail)
    v, f = sphere(1)
    with pytest.raises(NumericalError, match="fewer modes") as exc:
        ManifoldHarmonics(n_modes=4).bind(v, f)
    assert "\n" not in str(exc.value)


# -- the command line ----------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", ["bob.obj", "bunny_holes.ply", "holed-sphere"])
def test_simulate_alone_implies_intrinsic_and_the_run_loads_exports_fits_and_renders(tmp_path, mesh_file, name,
                                                                                     capsys):
    """Genus 1 (Bob), an open scan with 5 holes (the shared bunny) and an open sphere with 3 holes made here."""
    if name == "holed-sphere":
        import trimesh

        path = tmp_path / "holed.ply"
        trimesh.Trimesh(*holed_sphere(3), process=False).export(path)
    else:
        path = mesh_file(name)
    out = tmp_path / "run"
    args = [
        "simulate", str(path), "--basis", "manifold-harmonics", "--set", "basis.n_modes=16", "--steps", "6",
        "--frames", "2", "--size", "64", "--out", str(out), "--quiet",
    ]
    if name == "bunny_holes.ply":
        args.append("--repair")  # the scan has 1113 vertices used by no face
    assert main(args) == 0
    said = capsys.readouterr().out
    assert "map (intrinsic): 0/" in said and "nan" not in said  # no spherical areas to report
    run = load(out)
    assert run.config["parameterisation"] == {"name": "intrinsic"}
    vertices = np.asarray(run.vertices[...])
    assert vertices.shape[0] == 7 and np.all(np.isfinite(vertices))
    assert (out / "trajectory.png").is_file()
    assert main(["export", str(out), "--format", "ply", "--quiet"]) == 0
    assert len(list((out / "meshes-ply").glob("*.ply"))) == 7
    assert main(["fit", str(out), "--process", "brownian", "--out", str(tmp_path / "fit"), "--quiet"]) == 0
    assert (tmp_path / "fit" / "fit.json").is_file()


# -- the operator of the current shape (update_every) ------------------------------------------


def _held_fixed(monkeypatch):
    """Binding a bound basis again gives it back: the operator of the start, held fixed."""
    bind = ManifoldHarmonics.bind
    monkeypatch.setattr(
        ManifoldHarmonics, "bind", lambda self, mesh, faces=None, **kw: self if self.bound else bind(self, mesh, faces)
    )


def test_with_the_operator_held_fixed_update_every_reproduces_the_fixed_run_bit_for_bit(monkeypatch, mesh):
    spot = mesh("spot.obj")
    fixed = _sim(n_modes=24).run(spot, t_end=5.0, steps=50, seed=4, n_paths=2)
    _held_fixed(monkeypatch)
    held = _sim(n_modes=24, update_every=10).run(spot, t_end=5.0, steps=50, seed=4, n_paths=2)
    assert np.array_equal(held.vertices, fixed.vertices)


def test_update_every_changes_the_path_only_after_the_first_update_and_not_with_the_chunking():
    from stochshape.shapes import blob

    v, f = blob(3)
    fixed = _sim(n_modes=20).run(v, f, steps=9, seed=2, n_paths=3)
    moving = _sim(n_modes=20, update_every=3).run(v, f, steps=9, seed=2, n_paths=3)
    assert np.array_equal(moving.vertices[:, :4], fixed.vertices[:, :4])
    assert not np.allclose(moving.vertices[:, 4:], fixed.vertices[:, 4:])
    alone = _sim(n_modes=20, update_every=3).run(v, f, steps=9, seed=2, n_paths=1, first_path=2)
    assert np.array_equal(alone.vertices[0], moving.vertices[2])


def test_a_shape_reached_that_no_mesh_may_be_is_one_line_naming_the_frame_and_the_fix(monkeypatch):
    """The checks of any Mesh apply to the shape an update binds to; their refusal says what to change in the run."""
    import stochshape.evolving as evolving
    from stochshape.meshdefects import DegenerateMeshError
    from stochshape.shapes import blob

    def refused(vertices, faces):
        raise DegenerateMeshError("the mesh arrays: 2 degenerate face(s) (first: face 7); make the mesh with repair")

    monkeypatch.setattr(evolving, "Mesh", refused)
    v, f = blob(3)
    with pytest.raises(MeshError, match=r"the shape reached at frame 3 is not a valid mesh \(the mesh arrays: 2 "
                       r"degenerate face\(s\) \(first: face 7\)\): lower the noise .* \(update_every\)$"):
        _sim(n_modes=20, update_every=3).run(v, f, steps=9, seed=2).frames(0, 10)


@pytest.mark.slow
def test_each_increment_has_the_covariance_of_the_operator_of_its_moment():
    """Step 2 of a run updated every step, whitened by a dense eigen-decomposition of the shape at t_1.

    Given the shape ``S`` at ``t_1``, the increment must lie in the span of the first ``K``
    eigenvectors of ``S``'s operator (a dense eigen-decomposition) and, whitened by
    ``R sqrt(lambda_k dt)``, be standard normal: pooled over paths, modes and coordinates,
    a chi-square bound on the variance and a KS test.
    """
    from threadpoolctl import threadpool_limits

    from stochshape.shapes import blob

    v, f = blob(2)
    K, P, dt, s, scale = 12, 100, 0.5, 2.0, 0.2
    traj = _sim(n_modes=K, s=s, scale=scale, update_every=1).run(v, f, steps=2, t_end=2 * dt, seed=9, n_paths=P)
    z = []
    for p in range(P):
        with threadpool_limits(1):  # small dense problems: threads only contend
            z.append(_whitened_step(traj.vertices[p], f, K, s, scale, dt))
    z = np.concatenate(z).ravel()
    n = z.size
    lo, hi = scipy.stats.chi2.ppf([5e-5, 1 - 5e-5], n) / n
    assert lo < np.mean(z**2) < hi, f"whitened variance {np.mean(z**2):.4f} outside [{lo:.4f}, {hi:.4f}]"
    assert scipy.stats.kstest(z, "norm").pvalue > 1e-4


def _whitened_step(frames, f, K, s, scale, dt):
    """The increment from frame 1 to 2 in the dense eigenbasis of frame 1, over its standard deviation."""
    from stochshape_plugins.manifold import mesh_operator

    shape, step = frames[1], frames[2] - frames[1]
    mesh = _mesh(shape, f)
    R = mesh.rms_radius
    L, m = mesh_operator((shape - mesh.centroid) / R, f)
    d = 1.0 / np.sqrt(m)  # M is diagonal: L phi = lambda M phi is D L D u = lambda u with D = M^(-1/2)
    lam, u = np.linalg.eigh(d[:, None] * L.toarray() * d[None, :])
    lam, phi = lam[:K], d[:, None] * u[:, :K]
    coef = phi.T @ (m[:, None] * step) / R
    residual = step - R * phi @ coef
    assert np.abs(residual).max() < 1e-8 * np.abs(step).max(), "the increment leaves the span of the operator"
    return coef / np.sqrt(scale * (1.0 + np.maximum(lam, 0.0)) ** -s * dt)[:, None]


def test_update_every_needs_a_process_with_state_free_increments():
    with pytest.raises(IncompatibleComponentsError, match="update_every=0"):
        Simulator.from_config(
            {
                "basis": {"name": "manifold-harmonics", "update_every": 5},
                "parameterisation": {"name": "intrinsic"},
                "process": {"name": "ou"},
            }
        )


@pytest.mark.slow
def test_compare_measures_the_basis_of_the_mesh_on_any_topology_and_skips_other_domains():
    from stochshape.compare import compare_reconstruction
    from stochshape.shapes import blob, torus

    meshes = {"torus": torus(sections=12), "blob": blob(subdivisions=2)}
    result = compare_reconstruction(meshes, None, budgets=(4, 16), reference_degree=31, surface_samples=300)
    rows = [r for r in result.rows if r.input == "torus"]
    assert {(r.parameterisation, r.basis) for r in rows} == {("intrinsic", "manifold-harmonics")}
    linear = sorted((r.K, r.rel_l2) for r in rows if r.mode == "linear")
    assert [k for k, _ in linear] == [4, 16] and linear[1][1] < linear[0][1] < 1.0
    other = [s for s in result.skipped if s.cause == "other-domain"]
    functions = {(s.input, s.basis) for s in other if s.kind == "function"}
    assert functions == {(f, "manifold-harmonics") for f in result.functions}
    sphere_maps = {p for p in result.parameterisations if p != "intrinsic"}
    sphere_bases = {b for b in result.bases if b != "manifold-harmonics"}
    pairs = {(s.parameterisation, s.basis) for s in other if s.input == "blob"}
    assert pairs == {(p, "manifold-harmonics") for p in sphere_maps} | {("intrinsic", b) for b in sphere_bases}
    assert {r.parameterisation for r in result.rows if r.input == "blob"} == sphere_maps | {"intrinsic"}


@pytest.mark.parametrize("process, t_end, truth_process", [
    ({"name": "brownian"}, 1.0, {}),
    ({"name": "ou", "theta": 2.0, "sigma": 1.0}, 5.0, {"process.theta": 2.0}),
])
@pytest.mark.slow
def test_fit_in_the_basis_of_the_mesh_has_calibrated_95_percent_intervals(process, t_end, truth_process):
    """R = 200 replicate paths on a 162-vertex blob; fit s, scale (and theta) in its manifold harmonics.

    Calibrated intervals cover the truth in Binomial(R, 0.95) replicates: the fraction must
    lie within 3 binomial standard errors of 0.95, [0.904, 0.996].
    """
    from stochshape.inference import fit
    from stochshape.shapes import blob

    v, f = blob(2)
    R, s, scale = 200, 1.5, 0.02
    sim = Simulator.from_config({
        "basis": {"name": "manifold-harmonics", "n_modes": 16}, "parameterisation": {"name": "intrinsic"},
        "covariance": {"name": "bessel", "s": s, "scale": scale}, "process": process,
    })
    traj = sim.run(v, f, steps=50, t_end=t_end, seed=2024, n_paths=R)
    basis = sim.on_mesh(_mesh(v, f)).basis
    truth = {**truth_process, "covariance.s": s, "covariance.scale": scale}
    hits = dict.fromkeys(truth, 0)
    for p in range(R):
        r = fit(traj.coefficients[p], traj.times, process=process["name"], covariance="bessel", basis=basis)
        assert set(r.params) == set(truth)
        for key, (lo, hi) in r.confint(0.95).items():
            hits[key] += lo <= truth[key] <= hi
    band = 3.0 * math.sqrt(0.95 * 0.05 / R)
    coverage = {k: h / R for k, h in hits.items()}
    assert all(abs(c - 0.95) <= band for c in coverage.values()), coverage


def test_another_shape_of_the_same_connectivity_is_encoded_vertex_by_vertex_and_the_sphere_is_refused():
    from stochshape.mesh import Mesh

    v, f = sphere(3)
    w = v * np.array([1.2, 1.0, 0.9])
    bound = _sim(n_modes=16).on_mesh(Mesh(v, f))
    frame = bound.measure(Mesh(v, f))
    coef, smap, rows = bound.encode(w, f, frame=frame)
    b = bound.basis
    np.testing.assert_array_equal(smap.points, v)  # the start's vertices: the shape is read at them
    expected = b.vectors.T @ (b.masses[:, None] * frame.to_shape(w))  # the M-projection
    np.testing.assert_allclose(coef, expected, rtol=1e-6, atol=1e-9)
    with pytest.raises(IncompatibleComponentsError, match="same connectivity"):
        bound.encode(*sphere(2), frame=frame)
    ou = Simulator.from_config({
        "basis": {"name": "manifold-harmonics", "n_modes": 16}, "parameterisation": {"name": "intrinsic"},
        "process": {"name": "ou", "mean": "sphere"},
    })
    with pytest.raises(IncompatibleComponentsError, match="mean='start'"):
        ou.run(v, f, steps=2)
    relaxed = Simulator.from_config({**ou.to_config(), "process": {"name": "ou", "mean": "builtin:sphere"}})
    v4, f4 = sphere(4)  # builtin:sphere is this mesh scaled: the same connectivity
    traj = relaxed.run(v4 * 1.3, f4, steps=2)
    assert np.all(np.isfinite(traj.vertices))
