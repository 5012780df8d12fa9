"""The simulator: composition checks, configs, reproducibility, chunking and the law of vertices."""

import itertools
import warnings

import numpy as np
import pytest

from stochshape import (
    Covariance,
    IncompatibleComponentsError,
    InputError,
    InvalidParameterError,
    Mesh,
    Simulator,
    run_config,
)
from stochshape.config import load_config
from stochshape.shapes import blob, sphere
from stochshape.synthesis import BLOCK_MULTIPLE, OPERATOR_BYTES, BlockLayout

SMALL = {
    "basis": {"name": "spherical-harmonics", "max_degree": 6},
    "covariance": {"name": "power-law", "alpha": 3.0, "scale": 0.1},
    "process": {"name": "brownian"},
}


@pytest.fixture(scope="module")
def sim():
    return Simulator.from_config(SMALL)


@pytest.fixture(scope="module")
def mesh():
    return blob(subdivisions=3)


def test_run_shapes_and_start(sim, mesh):
    v, f = mesh
    traj = sim.run(v, f, steps=10, t_end=2.0, seed=3)
    assert traj.vertices.shape == (11, len(v), 3)
    assert traj.coefficients.shape == (11, 49, 3)
    np.testing.assert_array_equal(traj.times, np.linspace(0, 2, 11))
    np.testing.assert_array_equal(traj.vertices[0], v)
    np.testing.assert_array_equal(traj.faces, f)
    assert traj.config["run"] == {
        "steps": 10, "t_end": 2.0, "seed": 3, "scale": "rms-radius", "precision": "float64", "synthesis": "matrix"
    }
    assert traj.config["basis"] == {"name": "spherical-harmonics", "max_degree": 6}


def test_same_seed_same_trajectory_other_seed_other(sim, mesh):
    a = sim.run(*mesh, steps=5, seed=1).vertices
    np.testing.assert_array_equal(a, sim.run(*mesh, steps=5, seed=1).vertices)
    assert not np.array_equal(a, sim.run(*mesh, steps=5, seed=2).vertices)


def test_chunked_frames_are_bit_identical(sim, mesh):
    traj = sim.run(*mesh, steps=100, seed=0)
    whole = traj.vertices
    for size in (1, 7, 32, 45):
        parts = np.concatenate([traj.frames(a, min(a + size, 101)) for a in range(0, 101, size)])
        assert np.array_equal(parts, whole), size


@pytest.mark.parametrize("n_vertices,size", [(100, 25), (34834, 25), (163842, 1024), (1005362, 1024)])
def test_block_layout_covers_the_mesh_in_blocks_that_threads_share_evenly(n_vertices, size):
    for method in ("matrix", "transform"):
        layout = BlockLayout.for_run(101, n_vertices, size, method)
        ranges = layout.vertex_ranges()
        assert ranges[0][0] == 0 and ranges[-1][1] == n_vertices
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:]))
        assert len(ranges) == 1 or len(ranges) % BLOCK_MULTIPLE == 0
        assert max(b - a for a, b in ranges) - min(b - a for a, b in ranges) <= layout.vertex_block // 2
        if method == "matrix":
            assert layout.vertex_block <= max(1024, OPERATOR_BYTES // (8 * (size + 3)))


def test_vertex_blocks_give_the_same_bits_on_any_number_of_threads(sim):
    v, f = sphere(6)
    traj = sim.run(v, f, steps=20, seed=4)
    assert len(traj.synthesis.layout.vertex_ranges()) > 1
    whole = traj.vertices
    for threads in (1, 3):
        traj.synthesis.threads = threads
        np.testing.assert_array_equal(traj.frames(0, 21), whole)
        np.testing.assert_array_equal(traj.frames(5, 9), whole[5:9])


def test_path_is_the_same_in_any_batch(sim, mesh):
    one = sim.run(*mesh, steps=4, seed=9)
    few = sim.run(*mesh, steps=4, seed=9, n_paths=3)
    many = sim.run(*mesh, steps=4, seed=9, n_paths=300)  # crosses a path block
    assert few.vertices.shape == (3, 5, len(mesh[0]), 3)
    np.testing.assert_array_equal(one.vertices, few.vertices[0])
    np.testing.assert_array_equal(few.coefficients, many.coefficients[:3])
    np.testing.assert_array_equal(few.vertices[2], many.frames(0, 5)[2])


@pytest.mark.parametrize("update", ["additive", "radial"])
def test_vertex_variance_matches_the_q_wiener_law(update):
    """Var v_i(t) = g_i^2 t sum_k lambda_k E_ik^2 per coordinate (g_i the scale, or r_i for the radial rule)."""
    sim = Simulator.from_config({**SMALL, "parameterisation": {"name": "radial", "update": update}})
    v, f = blob(subdivisions=2)
    n = 4000
    traj = sim.run(v, f, times=[0.0, 0.5, 2.0], seed=5, n_paths=n)
    E = traj.basis_rows.T  # (V, K)
    gain = np.full(len(v), traj.frame.scale) if update == "additive" else np.linalg.norm(v - traj.map.centre, axis=1)
    theory = gain[:, None] ** 2 * (E**2 @ sim.eigenvalues)[:, None] * np.array([0.5, 2.0])  # (V, 2)
    disp = traj.vertices[:, 1:] - v  # (n, 2, V, 3)
    emp = (disp**2).mean(axis=(0, 3)).T  # (V, 2); mean zero, 3n samples
    rel_se = np.sqrt(2 / (3 * n))  # each vertex's estimate pools 3n independent samples
    assert np.abs(emp / theory - 1).max() < 5 * rel_se


def test_encoding_reproduces_the_mesh(mesh):
    sim = Simulator.from_config({**SMALL, "basis": {"name": "spherical-harmonics", "max_degree": 10}})
    v, f = mesh
    x0, smap, rows = sim.encode(v, f)
    assert x0.shape == (121, 3)
    frame = sim.measure(Mesh(v, f))
    err = np.abs(frame.centre + frame.scale * (rows.T @ x0) - v).max()
    assert err < 0.05 * np.abs(v).max()  # the blob is smooth but not band-limited at degree 10


def test_state_independent_process_encodes_the_start_on_demand(sim, mesh):
    """Brownian motion moves the mesh without the start coefficients; they are computed when asked for."""
    v, f = mesh
    traj = sim.run(v, f, steps=3, seed=2)
    vertices = traj.vertices
    assert "start_coefficients" not in vars(traj)  # not computed yet
    x0 = sim.encode(v, f)[0]
    np.testing.assert_array_equal(traj.start_coefficients, x0)
    np.testing.assert_array_equal(traj.coefficients[0], x0)
    np.testing.assert_allclose(traj.coefficients - x0, traj.increments, atol=1e-12)
    np.testing.assert_array_equal(traj.vertices, vertices)


def test_sphere_coefficients_are_degree_one(sim):
    c = sim.sphere_coefficients()
    expected = np.zeros_like(c)
    s = np.sqrt(4 * np.pi / 3)
    expected[3, 0], expected[1, 1], expected[2, 2] = s, s, s  # x = s Y_{1,1}, y = s Y_{1,-1}, z = s Y_{1,0}
    np.testing.assert_allclose(c, expected, atol=1e-13)


def test_explicit_and_bad_grids(sim, mesh):
    traj = sim.run(*mesh, times=[0.0, 0.1, 0.5, 0.55])
    assert traj.vertices.shape[0] == 4
    with pytest.raises(InvalidParameterError, match="either"):
        sim.run(*mesh, steps=3, times=[0, 1])
    with pytest.raises(InputError, match="increasing"):
        sim.run(*mesh, times=[0.0, 0.5, 0.5])
    with pytest.raises(InvalidParameterError, match="steps"):
        sim.run(*mesh, steps=0)
    with pytest.raises(InvalidParameterError, match="seed"):
        sim.run(*mesh, steps=2, seed=-1)


def test_bad_meshes(sim):
    v, f = sphere(1)
    bad = v.copy()
    bad[3, 0] = np.inf
    with pytest.raises(InputError, match="NaN or infinite"):
        sim.run(bad, f, steps=2)
    with pytest.raises(InputError, match="out of range"):
        sim.run(v, f + 1, steps=2)


class WrongSize(Covariance):
    name = "wrong-size"

    def eigenvalues(self, basis):
        return np.ones(basis.size - 1)

    def regularity(self, basis=None):
        return 1.0


def test_incompatible_components_are_named(registry):
    parts = [registry.create(k, n) for k, n in [("basis", "spherical-harmonics"), ("parameterisation", "radial")]]
    with pytest.raises(IncompatibleComponentsError, match="wrong-size.*spherical-harmonics"):
        Simulator(parts[0], parts[1], WrongSize(), registry.create("process", "brownian"))
    with pytest.raises(IncompatibleComponentsError, match="must be a Process"):
        Simulator(parts[0], parts[1], registry.create("covariance", "identity"), parts[0])


def test_config_roundtrip_through_toml(tmp_path, sim):
    from stochshape.config import write_config

    path = tmp_path / "run.toml"
    write_config(path, {**sim.to_config(), "run": {"shape": "builtin:sphere", "steps": 3, "seed": 4}})
    again = Simulator.from_config(path)
    assert again.to_config() == sim.to_config()
    traj = run_config(path)
    assert traj.vertices.shape == (4, 2562, 3)
    assert traj.config["run"]["shape"] == "builtin:sphere"
    np.testing.assert_array_equal(traj.vertices, run_config(path).vertices)


def test_default_config_is_complete():
    conf = load_config({})
    assert set(conf) == {"basis", "parameterisation", "covariance", "process", "run"}
    Simulator.from_config(conf)


KINDS = ("basis", "parameterisation", "covariance", "process")
#: The pairs of kinds (indices into :data:`KINDS`) whose components act on each other.
INTERACTING = ((0, 1), (0, 2), (0, 3), (1, 3), (2, 3))


def _pairwise_cover(registry):
    """Combinations of the registered components in which every pair that can run together appears.

    Each component is built with its first check parameters. A pair is two components of
    kinds that interact (:data:`INTERACTING`) that some compatible combination holds; the
    combinations are picked greedily, the cheaper maps first among equals, until every
    such pair is in one of them: each component and each interaction (the covariance's
    eigenvalues in the basis, the process driven by them, the basis at the mapped points,
    the map's update rule with a process that needs the start's coefficients) is run, in
    about 30 runs instead of all 270. A parameterisation and a covariance do not meet: the
    map sees only the mesh, the covariance only the basis. Returns the cover and the
    combinations refused as incompatible.
    """
    parts = [[registry.get(k, n)(**dict(registry.get(k, n).check_params[0])) for n in registry.names(k)]
             for k in KINDS]
    compatible, refused = [], []
    for combo in itertools.product(*parts):
        try:
            compatible.append((combo, Simulator(*combo)))
        except IncompatibleComponentsError as exc:
            refused.append((combo, exc))

    def pairs(combo):
        return {(i, combo[i].name, j, combo[j].name) for i, j in INTERACTING}

    cost = {"radial": 0, "conformal": 1}  # the area-preserving map (and any other) costs most
    compatible.sort(key=lambda cs: cost.get(cs[0][1].name, 2))

    uncovered = set().union(*(pairs(c) for c, _ in compatible))
    cover = []
    while uncovered:
        best = max(compatible, key=lambda cs: len(pairs(cs[0]) & uncovered))
        cover.append(best)
        uncovered -= pairs(best[0])
    return cover, refused


def _whitened(law, paths):
    """Paths ``(P, T+1, K, 3)`` in the coordinates where ``law`` is standard normal.

    Per coefficient, the residuals from the mean on the eigenvectors of the covariance in
    time; those of zero variance (a fixed start, a bridge's end) are returned apart, and
    must be 0. Returns ``(z, pinned)``: ``z`` of shape ``(K, P * 3 * rank)`` (the ranks are
    the same for every coefficient of positive eigenvalue) and the largest pinned residual.
    """
    r = paths - law.mean[None]
    zs, pinned = [], 0.0
    for k in range(paths.shape[2]):
        w, u = np.linalg.eigh(law.covariance[k])
        keep = w > 1e-12 * max(w.max(), 1e-300)
        proj = np.einsum("ptc,tr->prc", r[:, :, k], u)
        pinned = max(pinned, float(np.abs(proj[:, ~keep]).max(initial=0.0)))
        if keep.any():
            zs.append((proj[:, keep] / np.sqrt(w[keep])[None, :, None]).ravel())
    return np.array(zs), pinned


@pytest.mark.slow
def test_every_registered_component_runs_in_a_pairwise_cover_with_its_law(registry):
    """Every component, and every pair of components of two kinds that can run together, runs.

    Each run (a pairwise cover, :func:`_pairwise_cover`) moves a small sphere (162 vertices) by
    200 paths of 4 steps. Checked: the frames' shape and finiteness; the start frame reproduced
    exactly (the mesh's own vertices: a path's first coefficients are its start, and the
    vertices move by the increments); and, for a process that states its law, the paths
    against that law with the covariance's eigenvalues in the run's basis: the residuals
    whitened by the law's covariance in time must be standard normal, so per coefficient
    the sum of ``m`` squares is chi-square with ``m`` degrees of freedom. Each
    coefficient's sum must lie between the chi-square quantiles of probability
    ``1e-6 / (2 K)`` and ``1 - 1e-6 / (2 K)`` (so a correct law fails one run with
    probability below ``1e-6``): with ``m = 2400`` that is a ratio within about 0.85-1.17, so
    a variance 30% high or 25% low in one coefficient fails; the sum over all coefficients
    (probability ``1e-7`` each side) catches every variance 5% off. An incompatible pair is refused naming both.
    """
    from scipy.stats import chi2

    v, f = sphere(2)
    grid = np.linspace(0.0, 1.0, 5)  # fractional Brownian motion needs an even grid
    P = 200
    cover, refused = _pairwise_cover(registry)
    for combo, exc in refused:
        assert combo[0].name in str(exc) and (combo[2].name in str(exc) or combo[1].name in str(exc)), str(exc)
    assert len(cover) < 60, len(cover)
    laws = 0
    for combo, sim in cover:
        label = " + ".join(f"{c.kind}:{c.name}" for c in combo)
        try:
            prepared = sim.prepare(v, f, times=grid, seed=0, n_paths=P)
            paths = prepared.paths(0, P)
            traj = prepared.trajectory(paths)
            vertices = traj.vertices
        except Exception as exc:  # noqa: BLE001
            raise AssertionError(f"{label} failed: {type(exc).__name__}: {exc}") from exc
        assert vertices.shape == (P, len(grid), len(v), 3), label
        assert np.all(np.isfinite(vertices)), label
        np.testing.assert_array_equal(paths[:, 0], np.broadcast_to(prepared.x0, paths[:, 0].shape), label)
        np.testing.assert_array_equal(vertices[:, 0], np.broadcast_to(v, vertices[:, 0].shape), label)
        eigenvalues = prepared.simulator.eigenvalues  # of the basis bound to the mesh, for a basis on the mesh
        law = prepared.process.law(prepared.x0, prepared.times, eigenvalues)
        if law is None:
            continue
        laws += 1
        z, pinned = _whitened(law, paths)
        assert pinned <= 1e-9 * max(1.0, float(np.abs(paths).max())), (label, pinned)
        K, m = z.shape
        assert K == int(np.count_nonzero(eigenvalues > 0)) and m >= 3 * P, (label, z.shape)
        sums = np.sum(z * z, axis=1)
        low, high = chi2.ppf([1e-6 / (2 * K), 1 - 1e-6 / (2 * K)], m)
        bad = np.flatnonzero((sums < low) | (sums > high))
        assert bad.size == 0, f"{label}: coefficients {bad[:5]} have variance ratios {sums[bad[:5]] / m}"
        total = float(np.sum(sums))
        assert chi2.ppf(1e-7, K * m) < total < chi2.isf(1e-7, K * m), (label, total / (K * m))
    names = {(c.kind, c.name) for combo, _ in cover for c in combo}
    assert names == {(k, n) for k in KINDS for n in registry.names(k)}
    assert laws >= len(cover) // 2, laws


def test_explicit_times_are_written_to_the_config_and_rerun(tmp_path):
    from stochshape.config import write_config

    conf = {**SMALL, "run": {"shape": "builtin:sphere", "times": [0.5, 0.6, 1.0, 2.5], "seed": 1}}
    traj = run_config(conf)
    np.testing.assert_array_equal(traj.times, [0.5, 0.6, 1.0, 2.5])
    assert traj.config["run"]["times"] == [0.5, 0.6, 1.0, 2.5] and "steps" not in traj.config["run"]
    path = tmp_path / "again.toml"
    write_config(path, traj.config)
    np.testing.assert_array_equal(run_config(path).vertices, traj.vertices)


def test_mesh_paths_in_a_config_file_are_relative_to_it(tmp_path, mesh_file):
    import shutil

    from stochshape.config import write_config

    (tmp_path / "meshes").mkdir()
    shutil.copy(mesh_file("spot.obj"), tmp_path / "meshes" / "goat.obj")
    (tmp_path / "configs").mkdir()
    write_config(tmp_path / "configs" / "run.toml", {**SMALL, "run": {"shape": "../meshes/goat.obj", "steps": 2}})
    traj = run_config(tmp_path / "configs" / "run.toml")
    assert traj.vertices.shape == (3, 2930, 3)
    assert traj.config["run"]["shape"] == str((tmp_path / "meshes" / "goat.obj").resolve())


def test_missing_required_parameter_is_named(registry):
    with pytest.raises(InvalidParameterError, match="needs the parameter.*'target'.*--set process.target"):
        registry.create("process", "bridge")


@pytest.mark.parametrize("factor", [658.0, 2.0**-20])
def test_scaling_the_mesh_scales_the_trajectory(mesh, factor):
    """The noise acts on the shape in its own units: a mesh c times larger moves c times as far."""
    v, f = mesh
    sim = Simulator.from_config({**SMALL, "process": {"name": "ou", "theta": 2.0, "mean": "sphere"}})
    a = sim.run(v, f, steps=6, seed=4).vertices
    b = sim.run(factor * v, f, steps=6, seed=4).vertices
    np.testing.assert_allclose(b, factor * a, rtol=1e-12, atol=1e-12 * factor * np.abs(a).max())
    exact = sim.run(v * 2.0**5, f, steps=6, seed=4).vertices  # a power of two scales every float exactly
    np.testing.assert_array_equal(exact, a * 2.0**5)


def test_an_absolute_scale_makes_the_noise_absolute(mesh):
    v, f = mesh
    sim = Simulator.from_config(SMALL)
    unit = sim.run(v, f, steps=3, seed=1, scale=1.0)
    own = sim.run(v, f, steps=3, seed=1)
    assert unit.frame.scale == 1.0 and own.frame.scale == pytest.approx(Mesh(v, f).rms_radius)
    np.testing.assert_allclose(unit.vertices - v, (own.vertices - v) / own.frame.scale, rtol=1e-10, atol=1e-14)
    with pytest.raises(InvalidParameterError, match="scale must be 'rms-radius' or a positive length"):
        sim.run(v, f, steps=3, scale="diagonal")


def test_folds_are_refused_where_the_map_is_inverted_and_reported_elsewhere():
    from stochshape import FoldedMapError, FoldWarning
    from stochshape.testing.data import holed_sphere

    v, f = sphere(3)
    v = v.copy()
    v[: len(v) // 2] *= -0.2  # push half the sphere through the centre: radial projection folds it
    radial = {**SMALL, "parameterisation": {"name": "radial"}}  # auto, the default, would map it bijectively
    ou = Simulator.from_config({**radial, "process": {"name": "ou"}})
    with pytest.raises(FoldedMapError, match=r"the 'radial' map folds \d+ of 1280 triangles.*--allow-folds"):
        ou.run(v, f, steps=2)
    with pytest.warns(FoldWarning, match="encoded through it as allowed"):
        ou.run(v, f, steps=2, allow_folds=True)
    bm = Simulator.from_config(radial)
    with pytest.warns(FoldWarning, match="folded parts move with the noise of other parts"):
        traj = bm.run(v, f, steps=2)
    with pytest.raises(FoldedMapError):
        _ = traj.coefficients  # the start's encoding inverts the map
    with warnings.catch_warnings():
        warnings.simplefilter("error", FoldWarning)
        bm.run(*holed_sphere(2), steps=2)  # an open mesh that radial projection maps bijectively onto its image


def test_the_fast_transform_equals_the_matrix_product_to_its_tolerance():
    from stochshape.synthesis import TRANSFORM_TOLERANCE

    v, f = blob(subdivisions=3)
    sim = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 24}, "process": {"name": "ou"}})
    matrix = sim.run(v, f, steps=20, seed=6, n_paths=2, synthesis="matrix")
    transform = sim.run(v, f, steps=20, seed=6, n_paths=2, synthesis="transform")
    assert transform.config["run"]["synthesis"] == "transform"
    err = np.abs(transform.vertices - matrix.vertices).max() / matrix.frame.scale
    assert 0 < err < TRANSFORM_TOLERANCE, err
    np.testing.assert_array_equal(transform.frames(4, 17), transform.vertices[:, 4:17])  # chunked: the same bits
    high = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 48}})
    assert high.run(v, f, steps=1).config["run"]["synthesis"] == "transform"  # auto, from degree 40
    with pytest.raises(InvalidParameterError, match="has none: use synthesis='matrix'"):
        Simulator.from_config({"basis": {"name": "healpix-haar", "level": 1}}).run(v, f, steps=1, synthesis="transform")


def test_tasks_started_from_the_synthesis_pool_run_there_without_waiting_on_it():
    import threading

    from stochshape.speed import default_threads, run_tasks

    n = max(2, default_threads())  # as many nested calls as the pool has threads: each would wait on a full pool
    results = []

    def inner(i: int) -> None:
        run_tasks(n, [lambda j=j: results.append((i, j)) for j in range(8)])

    caller = threading.Thread(target=lambda: run_tasks(n, [lambda i=i: inner(i) for i in range(n)]), daemon=True)
    caller.start()
    caller.join(60)
    assert not caller.is_alive(), "nested tasks wait for ever on the synthesis pool"
    assert sorted(results) == [(i, j) for i in range(n) for j in range(8)]


def test_an_output_prefetched_while_the_mesh_is_mapped_gives_the_same_bits(sim, mesh, monkeypatch):
    from stochshape import speed

    v, f = mesh
    with_prefetch = sim.run(v, f, steps=5, seed=3, n_paths=2).vertices
    monkeypatch.setattr(speed, "PREFETCH_BYTES", 0)  # nothing is allocated ahead
    without = sim.run(v, f, steps=5, seed=3, n_paths=2).vertices
    np.testing.assert_array_equal(with_prefetch, without)


def test_a_prefetched_array_is_taken_once_by_its_own_shape_and_one_is_held_at_a_time(monkeypatch):
    from stochshape import speed

    monkeypatch.setattr(speed, "default_threads", lambda: 2)  # a pool thread touches it, also on one CPU
    speed.prefetch((2, 3, 4), "float64")
    ahead = speed._SPARE[1].result()
    other = speed.take_prefetched((2, 3, 5), np.dtype("float64"))  # another shape: a new array
    first = speed.take_prefetched((2, 3, 4), np.dtype("float64"))
    again = speed.take_prefetched((2, 3, 4), np.dtype("float64"))  # taken already: a new array
    assert other.shape == (2, 3, 5) and first is ahead and again is not ahead and again.shape == (2, 3, 4)
    speed.prefetch((6,), "float32")
    speed.prefetch((7,), "float32")  # replaces the one before
    ahead = speed._SPARE[1].result()
    assert speed.take_prefetched((6,), np.dtype("float32")) is not ahead
    assert speed.take_prefetched((7,), np.dtype("float32")) is ahead
    assert speed._SPARE == [None, None]
    from concurrent.futures import Future

    touching = Future()  # still being touched: a new array, and the slot keeps it for later
    monkeypatch.setattr(speed, "_SPARE", [((3,), np.dtype("float64")), touching])
    assert speed.take_prefetched((3,), np.dtype("float64")).shape == (3,)
    touching.set_result(ready := np.zeros(3))
    assert speed.take_prefetched((3,), np.dtype("float64")) is ready
    failed = Future()  # could not be allocated ahead: a new array now
    failed.set_exception(MemoryError())
    monkeypatch.setattr(speed, "_SPARE", [((3,), np.dtype("float64")), failed])
    assert speed.take_prefetched((3,), np.dtype("float64")).shape == (3,)
    monkeypatch.setattr(speed, "PREFETCH_BYTES", 64)
    speed.prefetch((9,), "float64")  # 72 bytes: too large
    assert speed._SPARE == [None, None]


def test_a_mesh_holds_read_only_arrays_laid_out_by_column():
    m = Mesh(*sphere(1))
    for a in m:
        assert a.flags.f_contiguous and not a.flags.writeable
