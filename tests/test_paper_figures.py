"""The paper-figure example: every figure at reduced size, every config, and the figures' claims.

The figures are drawn once (module fixture, ``--small``); the geometric checks rerun the
configs' own simulations, which ``--small`` does not change.
"""

from __future__ import annotations

import importlib.util
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from stochshape import Simulator
from stochshape.config import load_config
from stochshape.errors import FoldWarning, TruncationWarning

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "paper_figures.py"
CONFIGS = sorted((ROOT / "examples" / "configs").glob("*.toml"))


def _load_example():
    spec = importlib.util.spec_from_file_location("paper_figures", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["paper_figures"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


pf = _load_example()


def _quiet():
    """The figures use non-trace-class covariances and folding radial maps on purpose."""
    warnings.simplefilter("ignore", TruncationWarning)
    warnings.simplefilter("ignore", FoldWarning)


def _available(name: str) -> bool:
    try:
        pf.figure_config(name)
    except pf.MissingMesh:
        return False
    return True


def _expected_figures() -> list[str]:
    """Figures whose meshes are all there (the meshes figure needs only one of its rows)."""
    out = []
    for name in pf.FIGURES:
        if name == "meshes_bessel_25":
            ok = any(_available(f"meshes_bessel_25_{m}") for m in pf.MESH_ROWS)
        elif name.startswith("bridge_sphere_to_"):
            ok = _available(name)
        else:
            ok = True
        if ok:
            out.append(name)
    return out


#: The panel size the tests draw at (smaller than ``--small``'s, which is for looking at).
TEST_SIZE = 64


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    with warnings.catch_warnings():
        _quiet()
        written = pf.make_figures(out, small=True, size=TEST_SIZE)
    return out, written


# --------------------------------------------------------------------------- images


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as image:
        assert image.format == "PNG"
        return np.asarray(image.convert("RGB"), dtype=np.float64)


def _panels(pixels: np.ndarray, columns: int, rows: int) -> list[list[np.ndarray]]:
    """The image cut into ``rows x columns`` equal panels."""
    h, w = pixels.shape[0] // rows, pixels.shape[1] // columns
    assert h * rows == pixels.shape[0] and w * columns == pixels.shape[1], (pixels.shape, rows, columns)
    return [[pixels[r * h : (r + 1) * h, c * w : (c + 1) * w] for c in range(columns)] for r in range(rows)]


#: Panels per row and rows of each figure's main picture at the small size.
LAYOUT = {
    "qwiener_sphere": (pf.SMALL.panels, len(pf.SPHERE_ROWS)),
    "radial_projection_framework": (4, 1),
    "torus_identity_49": (pf.SMALL.panels, 1),
    "ou_relax_to_sphere": (pf.SMALL.panels, 1),
    "fbm_hurst": (pf.SMALL.panels, len(pf.FBM_HURSTS)),
    "reconstruction": (3, 1),
    **{f"bridge_sphere_to_{t}": (pf.SMALL.panels, 1) for t in pf.BRIDGE_TARGETS},
}


@pytest.mark.slow
def test_every_paper_figure_is_written(figures):
    out, written = figures
    assert list(written) == _expected_figures()
    for name, paths in written.items():
        assert paths, name
        for path in paths:
            assert path.parent == out and path.is_file() and path.stat().st_size > 0, path
            pixels = _pixels(path)
            assert pixels.std() > 1.0, f"{path.name} is blank"  # not one uniform colour


#: Rows of pixels at the top of a panel that hold its label, left out of the comparisons.
LABEL_ROWS = 14


def _difference(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute difference of two panels below their labels (0 to 255)."""
    return float(np.abs(a[LABEL_ROWS:] - b[LABEL_ROWS:]).mean())


@pytest.mark.slow
def test_panels_of_every_figure_differ(figures):
    """Every panel of a row differs from the row's first (the shape moves), and is not blank."""
    _, written = figures
    for name, paths in written.items():
        if name == "meshes_bessel_25":
            columns, rows = pf.SMALL.panels, sum(_available(f"meshes_bessel_25_{m}") for m in pf.MESH_ROWS)
        else:
            columns, rows = LAYOUT[name]
        grid = _panels(_pixels(paths[0]), columns, rows)
        for r, row in enumerate(grid):
            for c, panel in enumerate(row):
                assert panel[LABEL_ROWS:].std() > 1.0, f"{name}: panel ({r}, {c}) is blank"
                if c and name != "reconstruction":
                    diff = _difference(panel, row[0])
                    assert diff > 2.0, f"{name}: panel ({r}, {c}) is the same as the row's first ({diff:.3f})"


@pytest.mark.slow
def test_fbm_figure_labels_its_times(figures):
    """The top row names the time of every panel, not only the row's Hurst index."""
    _, written = figures
    top = _panels(_pixels(written["fbm_hurst"][0]), pf.SMALL.panels, len(pf.FBM_HURSTS))[0]
    for c, panel in enumerate(top):
        label = panel[:LABEL_ROWS]
        grey = (label[..., 0] == label[..., 1]) & (label[..., 1] == label[..., 2]) & (label[..., 0] < 160)
        assert grey.sum() > 10, f"panel {c} of the top row has no label"  # the ink is grey, the shape bluish


def test_small_figures_are_big_enough_to_read():
    assert pf.SMALL.size >= 128 and pf.FULL.size >= pf.SMALL.size


@pytest.mark.slow
def test_reconstruction_panels_show_the_claim(figures):
    """In pixels: the harmonic panel differs from the signal's, the wavelet panel much less."""
    _, written = figures
    signal, harmonics, wavelets = _panels(_pixels(written["reconstruction"][0]), 3, 1)[0]
    assert _difference(harmonics, signal) > 2.0
    assert _difference(wavelets, signal) < 0.5 * _difference(harmonics, signal)


@pytest.mark.slow
def test_rows_of_the_sphere_figure_differ(figures):
    _, written = figures
    grid = _panels(_pixels(written["qwiener_sphere"][0]), pf.SMALL.panels, len(pf.SPHERE_ROWS))
    last = [row[-1] for row in grid]
    for i in range(len(last)):
        for j in range(i):
            assert _difference(last[i], last[j]) > 2.0, (i, j)


def test_only_and_list(tmp_path, capsys):
    with warnings.catch_warnings():
        _quiet()
        written = pf.main([str(tmp_path), "--small", "--only", "torus_identity_49", "--colors", "16"])
    assert list(written) == ["torus_identity_49"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["torus_identity_49.png"]
    with Image.open(tmp_path / "torus_identity_49.png") as image:
        assert image.mode == "P"  # the palette of --colors
    capsys.readouterr()
    pf.main(["--list"])
    assert capsys.readouterr().out.split() == list(pf.FIGURES)
    with pytest.raises(SystemExit, match="unknown figure"):
        pf.make_figures(tmp_path, only=["no_such_figure"])


# --------------------------------------------------------------------------- configs


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_config_loads_builds_and_says_its_lambda_mapping(path):
    conf = load_config(path)
    with warnings.catch_warnings():
        _quiet()
        sim = Simulator.from_config(path)
    assert sim.basis.name == conf["basis"]["name"]
    assert sim.eigenvalues.shape == (sim.basis.size,)
    text = path.read_text(encoding="utf-8")
    assert "Lambda mapping" in text, f"{path.name} must say how the paper's lambda maps to the eigenvalues"
    assert re.search(r"paper", text, re.IGNORECASE), f"{path.name} must name the figure it reproduces"


def test_every_config_is_used_by_a_figure():
    assert sorted(pf.config_names()) == sorted(p.stem for p in CONFIGS)


def test_relative_target_is_resolved_against_the_config():
    conf = pf.figure_config("bridge_sphere_to_spot")
    target = Path(conf["process"]["target"])
    assert target.is_absolute() and target.resolve() == (ROOT / "tests" / "data" / "spot.obj").resolve()


# --------------------------------------------------------------------------- the figures' claims


def _normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = (vertices[..., faces[:, i], :] for i in range(3))
    n = np.cross(b - a, c - a)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _edge_pairs(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two faces on each edge of a closed mesh."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(len(faces)), 3)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    edges, owner = edges[order], owner[order]
    assert np.array_equal(edges[0::2], edges[1::2]), "every edge must have two faces"
    return owner[0::2], owner[1::2]


def roughness(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean angle, in degrees, between the normals of faces that share an edge."""
    n = _normals(vertices, faces)
    p, q = _edge_pairs(faces)
    return float(np.degrees(np.arccos(np.clip((n[p] * n[q]).sum(axis=1), -1.0, 1.0))).mean())


def _sides_in_order(frames: np.ndarray, start: np.ndarray) -> np.ndarray:
    """For each ray from the torus' centre through its outer and inner equator: the gap between the
    two sides along the start's outward direction, at every frame ``(T, n_rays)``.

    A positive gap means the outer side is still outside the inner one: the sides have not
    crossed. The pairs are found on the start mesh: vertices on the equator (``z = 0``),
    beyond and within the tube's centre circle, at the same azimuth.
    """
    rho = np.hypot(start[:, 0], start[:, 1])
    azimuth = np.round(np.arctan2(start[:, 1], start[:, 0]), 9)
    equator = np.abs(start[:, 2]) < 1e-12
    middle = 0.5 * (rho[equator].max() + rho[equator].min())
    outer = {a: i for i, a in enumerate(azimuth) if equator[i] and rho[i] > middle}
    inner = {a: i for i, a in enumerate(azimuth) if equator[i] and rho[i] < middle}
    pairs = np.array([(outer[a], inner[a]) for a in sorted(outer) if a in inner])
    assert len(pairs) >= 12, "the torus must have vertices on its outer and inner equator"
    direction = start[pairs[:, 0]] - start[pairs[:, 1]]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return ((frames[:, pairs[:, 0]] - frames[:, pairs[:, 1]]) * direction).sum(axis=-1)


def test_torus_sides_do_not_cross():
    """The torus figure's claim, on the mesh itself: no triangle turns over and the sides stay apart."""
    with warnings.catch_warnings():
        _quiet()
        traj = pf.simulate("torus_identity_49")
    frames, faces = traj.vertices, traj.faces
    assert np.abs(frames[-1] - frames[0]).max() > 0.1  # it does move
    n0 = _normals(frames[0], faces)
    turned = (np.einsum("tfi,fi->tf", _normals(frames, faces), n0) <= 0).sum(axis=1)
    assert turned.max() == 0, f"triangles turn over at frames {np.flatnonzero(turned).tolist()}"
    gap = _sides_in_order(frames, frames[0])
    assert gap.min() > 0.25 * gap[0].min(), f"the sides come within {gap.min():.3f} of each other"


def test_the_side_check_sees_crossing_sides():
    """The check above is not vacuous: pushing the inner equator past the outer one fails it."""
    from stochshape.shapes import torus

    v, _ = torus()
    crossed = v.copy()
    rho = np.hypot(v[:, 0], v[:, 1])
    inner = (np.abs(v[:, 2]) < 1e-12) & (rho < 1.0)
    crossed[inner, :2] *= 3.0  # radius 0.6 -> 1.8: the inner side now lies beyond the outer one (1.4)
    gap = _sides_in_order(np.stack([v, crossed]), v)
    assert gap[0].min() > 0 and gap[1].max() < 0


def test_no_decay_225_is_rougher_than_inverse_l2():
    """The sphere figure's claim: the last row (no decay, 225 coefficients) loses regularity.

    At equal displacement (the configs equalise it), the slope of the noise relative to its
    size grows like ``sqrt(sum_k lambda_k (l(l+1))^2 / sum_k lambda_k)``, about 34 times
    larger for the identity to degree 14 than for ``(l+1)^-4`` to degree 4 (computed below
    from the configs' eigenvalues). The mean angle between neighbouring normals grows with
    it (sub-linearly once large), so asking for 3 times the added roughness is generous.
    """
    with warnings.catch_warnings():
        _quiet()
        rough = pf.simulate("qwiener_sphere_no_decay_225")
        smooth = pf.simulate("qwiener_sphere_inverse_l2")
        sims = {name: pf.simulator(name) for name in ("qwiener_sphere_no_decay_225", "qwiener_sphere_inverse_l2")}

    def bending(name: str) -> float:
        sim = sims[name]
        l = sim.basis.levels.astype(float)
        lam = sim.eigenvalues
        return float(np.sqrt((lam * (l * (l + 1)) ** 2).sum() / lam.sum()))

    assert bending("qwiener_sphere_no_decay_225") > 10 * bending("qwiener_sphere_inverse_l2")
    start = roughness(smooth.vertices[0], smooth.faces)
    assert roughness(rough.vertices[0], rough.faces) == pytest.approx(start)
    r_rough = roughness(rough.vertices[-1], rough.faces)
    r_smooth = roughness(smooth.vertices[-1], smooth.faces)
    assert r_rough - start > 3.0 * (r_smooth - start), (r_rough, r_smooth, start)
    assert r_rough > 2.0 * r_smooth


def test_wavelets_reconstruct_the_signal_better_than_harmonics():
    """The reconstruction figure's claim, measured: the relative L2 error of the two projections."""
    rec = pf.reconstruct(pf.SMALL)
    assert rec.harmonics_size == 36 and rec.wavelets_size == 12 * 4**5
    assert rec.wavelets_error < 0.5 * rec.harmonics_error
    assert rec.harmonics_error > 0.4  # "hardly reconstructed"


def test_docs_page_shows_every_figure_and_config():
    """docs/paper_figures.md shows each committed picture of each figure and names every config."""
    page = (ROOT / "docs" / "paper_figures.md").read_text(encoding="utf-8")
    pictures = sorted((ROOT / "docs" / "figures").glob("*.png"))
    shown = set(re.findall(r"\]\(figures/([^)]+\.png)\)", page))
    elsewhere = {  # pictures of other pages (the model's correlation figure)
        name for other in (ROOT / "docs").glob("*.md") if other.name != "paper_figures.md"
        for name in re.findall(r"\]\(figures/([^)]+\.png)\)", other.read_text(encoding="utf-8"))
    }
    assert shown == {p.name for p in pictures} - elsewhere
    for name in pf.FIGURES:
        assert f"figures/{name}.png" in page, name
    for config in pf.config_names():
        assert f"`{config}`" in page, config
    assert sum(p.stat().st_size for p in pictures) < 600_000, "keep the committed pictures small"
