"""Status lines and progress bars: on a terminal only, and never with --quiet."""

import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios

import pytest

from stochshape import progress
from stochshape.cli import main


def test_stage_writes_only_while_reporting_is_on(capsys):
    progress.stage("nothing to see")
    with progress.reporting(False):
        progress.stage("still nothing")
    assert capsys.readouterr().err == ""
    with progress.reporting(True):
        assert progress.enabled()
        progress.stage("mapping")
    err = capsys.readouterr().err
    assert "mapping..." in err and err.endswith("\r\x1b[K")  # the line is cleared at the end
    assert not progress.enabled()


def _on_a_terminal(args, cwd):
    """Standard error of ``stochshape ARGS`` run with standard error on a pseudo-terminal."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a width, for the bars
    proc = subprocess.Popen([sys.executable, "-m", "stochshape.cli", *args], cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=slave, stdin=subprocess.DEVNULL)
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], 0.1)
        if ready:
            try:
                data = os.read(master, 65536)
            except OSError:  # the other end closed
                break
            if not data:
                break
            chunks.append(data)
        elif proc.poll() is not None:
            break
    proc.wait()
    os.close(master)
    assert proc.returncode == 0
    return b"".join(chunks).decode(errors="replace")


@pytest.mark.slow
def test_simulate_names_its_stages_on_a_terminal_and_not_with_quiet(tmp_path):
    args = ["simulate", "--steps", "3", "--set", "basis.max_degree=3", "--size", "32"]
    shown = _on_a_terminal([*args, "--out", str(tmp_path / "a")], tmp_path)
    assert "mapping 2562 vertices to the sphere (auto)" in shown and "rendering" in shown
    quiet = _on_a_terminal([*args, "--quiet", "--out", str(tmp_path / "b")], tmp_path)
    assert "mapping" not in quiet and "rendering" not in quiet and "\r" not in quiet


def test_off_a_terminal_nothing_but_the_result(tmp_path, capsys):
    assert main(["simulate", "--steps", "3", "--set", "basis.max_degree=3", "--size", "32",
                 "--out", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and "mapping" not in err


@pytest.mark.slow
def test_a_fit_and_a_reconstruction_on_a_tree_name_their_stages_on_a_terminal(tmp_path):
    tree = tmp_path / "t.nwk"
    tree.write_text("((A:0.3,B:0.5):0.2,(C:0.4,D:0.4):0.3);\n")
    small = ["--set", "basis.max_degree=3", "--no-render", "--quiet"]
    assert main(["simulate", *small, "--tree", str(tree), "--out", str(tmp_path / "run")]) == 0
    shown = _on_a_terminal(["fit", str(tmp_path / "run"), "--tree", str(tree), "--process", "brownian",
                            "--out", str(tmp_path / "fit")], tmp_path)
    assert "reading the 4 leaves' shapes" in shown and "fitting brownian on the tree of 4 leaves" in shown
    shown = _on_a_terminal(["reconstruct", str(tmp_path / "run"), "--tree", str(tree), "--no-render",
                            "--out", str(tmp_path / "rec")], tmp_path)
    assert "fitting brownian on the tree" in shown and "the posterior of the 3 internal nodes" in shown
