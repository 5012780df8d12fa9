"""Inputs that once crashed or misled: each is one line naming the problem and the fix, never a traceback."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from stochshape import (
    ConfigError,
    InputError,
    InvalidParameterError,
    ResourceError,
    Simulator,
    TruncationWarning,
)
from stochshape.cli import main
from stochshape.config import load_config, merge_config
from stochshape.shapes import blob, sphere
from stochshape_plugins.fbm import FractionalBrownianMotion

SMALL = {"basis": {"name": "spherical-harmonics", "max_degree": 3}}


def cli(capsys, *args: str) -> tuple[int, str]:
    status = main(list(args))
    return status, capsys.readouterr().err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(
    "setting, shown", [("basis.name={a=1}", "{'a': 1}"), ('basis.name=["a"]', "['a']")]
)
def test_a_component_name_that_is_not_a_string(tmp_path, capsys, setting, shown):
    status, err = cli(capsys, "simulate", "--set", setting, "--no-render", "--out", str(tmp_path))
    assert status == 1
    assert "the basis name must be a string, one of: " in one_line(err) and shown in err


def test_a_toml_name_that_is_a_list(tmp_path, capsys):
    conf = tmp_path / "run.toml"
    conf.write_text('[basis]\nname = ["a"]\n')
    status, err = cli(capsys, "simulate", "--config", str(conf), "--no-render", "--out", str(tmp_path / "o"))
    assert status == 1 and "the basis name must be a string" in one_line(err)


def test_a_config_that_is_not_utf8(tmp_path, capsys):
    conf = tmp_path / "run.toml"
    conf.write_bytes(b"[run]\nshape = '\xff\xfe'\n")
    status, err = cli(capsys, "simulate", "--config", str(conf), "--out", str(tmp_path / "o"))
    assert status == 1 and "is not UTF-8 text (byte 15); save it as UTF-8 TOML" in one_line(err)


def test_a_huge_step_count_is_refused_before_any_work(tmp_path, capsys):
    conf = tmp_path / "run.toml"
    conf.write_text("[run]\nsteps = 99999999999999999999\n")
    status, err = cli(capsys, "simulate", "--config", str(conf), "--out", str(tmp_path / "o"))
    assert status == 1
    assert "needs" in one_line(err) and "more than the" in err and "take fewer steps" in err
    assert not (tmp_path / "o").exists()


def test_an_ito_drift_with_the_wrong_signature():
    with pytest.raises(InvalidParameterError, match=r"drift='math:sqrt' must be a function drift\(t, x\).*signature is sqrt\(x, /\)"):
        Simulator.from_config({**SMALL, "process": {"name": "ito", "drift": "math:sqrt"}}, allow_code=True)


def test_a_config_that_is_not_a_mapping():
    with pytest.raises(ConfigError, match="a config must be a mapping of tables .* or the path of a TOML file, got list"):
        Simulator.from_config([1, 2])


@pytest.mark.parametrize("path", ["folder", "/dev/null"])
def test_a_folder_or_a_device_as_the_mesh(tmp_path, capsys, path):
    target = str(tmp_path) if path == "folder" else path
    status, err = cli(capsys, "simulate", target, "--no-render", "--out", str(tmp_path / "o"))
    message = "is a folder, not a mesh file" if path == "folder" else "is not a regular file"
    assert status == 1 and message in one_line(err)


def test_ply_bytes_in_an_obj_file(tmp_path, capsys):
    fake = tmp_path / "mesh.obj"
    fake.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n\x00\x00")
    status, err = cli(capsys, "simulate", str(fake), "--out", str(tmp_path / "o"))
    assert status == 1 and "is named .obj but holds PLY data; rename it" in one_line(err)


def test_zero_frames_is_refused_before_any_work(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "stochshape.cli", "simulate", "--frames", "0", "--out", str(tmp_path / "o")],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2
    assert one_line(proc.stderr) == (
        "stochshape: error: argument --frames: must be a positive integer, got 0 (see stochshape simulate --help)"
    )
    assert not (tmp_path / "o").exists()


def test_an_empty_shape(tmp_path, capsys):
    conf = tmp_path / "run.toml"
    conf.write_text('[run]\nshape = ""\n')
    status, err = cli(capsys, "simulate", "--config", str(conf), "--out", str(tmp_path / "o"))
    assert status == 1 and "the shape must be 'builtin:NAME' or the path of a mesh file, got ''" in one_line(err)


def test_steps_replace_a_config_grid():
    conf = load_config({"run": {"times": [0.0, 0.5, 1.0]}})
    assert "steps" not in conf["run"] and "t_end" not in conf["run"]
    again = merge_config(conf, {"run": {"steps": 7}})
    assert again["run"]["steps"] == 7 and "times" not in again["run"]
    with pytest.raises(ConfigError, match="holds both times and steps"):
        load_config({"run": {"times": [0.0, 1.0], "steps": 3}})


def test_an_fbm_grid_far_from_zero_is_even():
    proc = FractionalBrownianMotion(hurst=0.7)
    proc.check_times(np.linspace(1e4, 1e4 + 1, 1001))
    with pytest.raises(InputError, match="even time grid only"):
        proc.check_times(np.array([1e4, 1e4 + 0.1, 1e4 + 0.3]))


def test_a_covariance_that_is_not_trace_class_warns_once_in_one_line():
    with pytest.warns(TruncationWarning, match=r"is not trace class untruncated \(regularity 0 <= 0\)") as record:
        Simulator.from_config({**SMALL, "covariance": {"name": "bessel", "s": 1.0}})
    assert len(record) == 1 and "\n" not in str(record[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error", TruncationWarning)
        Simulator.from_config({**SMALL, "covariance": {"name": "bessel", "s": 2.0}})


def test_the_cli_prints_a_warning_as_one_line(tmp_path, capsys):
    status, err = cli(capsys, "simulate", "--set", "covariance.s=1.0", "--steps", "2", "--no-render", "--out", str(tmp_path))
    assert status == 0
    assert one_line(err).startswith("stochshape: warning: covariance 'bessel' (s=1.0, scale=0.05) is not trace class")


def test_complex_vertices():
    v, f = sphere(1)
    with pytest.raises(InputError, match="must hold real numbers, got a complex array"):
        Simulator.from_config(SMALL).run(v + 0j, f, steps=2)


def test_a_basis_too_large_for_memory_is_refused(monkeypatch):
    import stochshape.resources

    monkeypatch.setattr(stochshape.resources, "available_memory", lambda: 10 * 2**20)  # a 10 MiB machine
    sim = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 40}})
    with pytest.raises(ResourceError, match=r"the 1681 elements of .* at 2562 vertices needs 32.9 MiB .*use fewer coefficients"):
        sim.run(*blob(), steps=2, synthesis="matrix")
