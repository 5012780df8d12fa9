"""What a newcomer meets in a first session: the small things the commands print and return."""

import numpy as np
import pytest

from stochshape import Simulator, load
from stochshape.cli import main


@pytest.mark.slow
def test_fit_compare_prints_the_ranking(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["simulate", "--steps", "60", "--n-paths", "2", "--set", "basis.max_degree=3", "--process", "ou",
            "--set", "process.theta=2.0", "--no-render", "--quiet", "--out", str(out)]
    assert main(args) == 0
    capsys.readouterr()
    assert main(["fit", str(out), "--compare", "--quiet", "--out", str(tmp_path / "fit")]) == 0
    printed = capsys.readouterr().out.splitlines()
    start = next(i for i, line in enumerate(printed) if line.startswith("ranking by AIC"))
    ranked = printed[start + 1 : start + 4]
    assert [line.split()[0] for line in ranked] == ["1.", "2.", "3."]
    assert {line.split()[1] for line in ranked} == {"brownian", "ou", "fbm"}
    aic = [float(line.split("AIC ")[1].split()[0]) for line in ranked]
    assert aic == sorted(aic)


def test_trajectory_save_returns_its_folder(tmp_path):
    sim = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 2}})
    from stochshape.shapes import sphere

    vertices, faces = sphere(2)
    traj = sim.run(vertices, faces, steps=3, seed=0)
    folder = traj.save(tmp_path / "saved")
    assert folder == tmp_path / "saved"
    np.testing.assert_array_equal(load(folder).vertices[...], traj.vertices)
