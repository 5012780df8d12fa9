"""The documentation: the site builds, every command and snippet runs, every component and hook is documented.

Code blocks of ``README.md`` and ``docs/*.md`` are run in order, file by file, in a fresh
folder that holds ``tests/`` and ``examples/`` of the repository (so commands name the
shipped meshes, ``tests/data/spot.obj``): ``bash`` blocks line by line (``stochshape`` is
this installation's command line, ``python`` this interpreter), ``python`` blocks in one
namespace per file, ``toml`` blocks that hold component tables as configs. A block is
left out only with an HTML comment ``<!-- not run: REASON -->`` on the line before it.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from stochshape import FoldWarning, Registry, Simulator
from stochshape.config import load_config
from stochshape.hookspecs import HOOKS

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"(?:<!-- not run: (?P<reason>[^>]+?) -->\n)?```(?P<lang>\w*)\n(?P<body>.*?)```", re.S)


def blocks(page: Path) -> list[tuple[str, str, str | None]]:
    """``(language, body, reason not run)`` of every fenced block of a page."""
    return [(m["lang"], m["body"], m["reason"]) for m in BLOCK.finditer(page.read_text())]


def commands(body: str) -> list[str]:
    """The commands of a bash block: its lines, continuations joined, comments dropped."""
    text = body.replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = re.sub(r"\s+#.*$", "", line).strip()
        if line and not line.startswith("#"):
            out.append(line)
    return out


#: Documented example scripts that a test of their own runs (with smaller arguments and
#: checks of what they print and write): the page's command is not run again, but the test
#: must exist and load that script. ``{script: (test file, test function)}``.
RUN_ELSEWHERE = {
    "examples/paper_figures.py": ("test_paper_figures.py", "test_only_and_list"),
    "examples/localised_noise.py": ("test_local_covariances.py", "test_localised_noise_example_writes_its_pictures"),
    "examples/fit_sequence.py": ("test_inference.py", "test_example_fits_a_sequence"),
}


def run_elsewhere(line: str) -> bool:
    """Whether ``line`` runs an example that its own test runs (checked to be so)."""
    args = shlex.split(line)
    if len(args) < 2 or args[0] != "python" or args[1] not in RUN_ELSEWHERE:
        return False
    module, name = RUN_ELSEWHERE[args[1]]
    source = (ROOT / "tests" / module).read_text()
    assert f"def {name}(" in source, f"{line!r}: {module} has no {name} to run it"
    assert Path(args[1]).name in source, f"{line!r}: {module} does not load {args[1]}"
    return True


#: A count a page states for a command it shows and runs: "`COMMAND` ... 108 measurements"
#: (no other code span between them). The test checks it against what the command prints.
STATED_COUNT = re.compile(r"`((?:stochshape|python) [^`]+)`[^`]*?\b(\d+) (measurements|skips)\b")


def stated_counts(page: Path) -> list[tuple[str, str]]:
    """``(command, "N measurements")`` for every count the page states for a command."""
    text = re.sub(r"\s+", " ", page.read_text())
    return [(m[1], f"{m[2]} {m[3]}") for m in STATED_COUNT.finditer(text)]


def run_command(line: str, cwd: Path) -> subprocess.CompletedProcess:
    args = shlex.split(line)
    if args[0] == "stochshape":
        args = [sys.executable, "-m", "stochshape.cli", *args[1:], "--quiet"] if len(args) > 1 else args
    elif args[0] in ("python", ".venv/bin/python"):
        args = [sys.executable, *args[1:]]
    else:
        raise AssertionError(f"documented command {line!r} is neither stochshape nor python; mark it not run")
    proc = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{line!r} failed:\n{proc.stderr[-2000:]}"
    return proc


def fold_warnings(stderr: str) -> list[str]:
    """The lines of a command's standard error that warn of a map that folds."""
    return [line for line in stderr.splitlines() if "FoldWarning" in line or re.search(r"warning: .*\bfolds\b", line)]


@pytest.fixture
def workspace(tmp_path):
    for name in ("tests", "examples"):
        (tmp_path / name).symlink_to(ROOT / name)
    return tmp_path


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_command_and_snippet_runs(page, workspace, monkeypatch):
    monkeypatch.chdir(workspace)
    namespace: dict = {}
    first_page = page.name == "README.md"  # its commands run without a fold warning on the meshes they name
    counts = stated_counts(page)
    checked = set()
    for lang, body, reason in blocks(page):
        if reason is not None:
            assert len(reason.strip()) > 10, f"{page.name}: say why a block is not run"
            continue
        if lang == "bash":
            for line in commands(body):
                if not run_elsewhere(line):
                    proc = run_command(line, workspace)
                    stderr = proc.stderr
                    assert not (first_page and fold_warnings(stderr)), f"{line!r} warned: {fold_warnings(stderr)}"
                    for command, count in counts:
                        if line.startswith(command):
                            assert count in proc.stdout, f"{page.name} says {command!r} gives {count}: {proc.stdout}"
                            checked.add((command, count))
        elif lang == "python":
            with warnings.catch_warnings():
                if first_page:
                    warnings.simplefilter("error", FoldWarning)
                exec(compile(body, f"{page.name} snippet", "exec"), namespace)  # noqa: S102 - the docs' own code
        elif lang == "toml" and re.search(r"^\[(basis|parameterisation|covariance|process)\]", body, re.M):
            path = workspace / "snippet.toml"
            path.write_text(body)
            Simulator.from_config(load_config(path))
    shown = {line for _, body, reason in blocks(page) if reason is None for line in commands(body)}
    unchecked = [c for c in counts if c not in checked and any(line.startswith(c[0]) for line in shown)]
    assert not unchecked, f"{page.name}: counts of commands it shows were not checked: {unchecked}"


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "index.html").is_file()


def test_every_registered_component_and_hook_is_documented():
    text = "\n".join(p.read_text() for p in PAGES)
    registry = Registry()
    missing = [f"{kind} {name!r}" for kind, names in registry.as_dict().items() for name in names
               if f"`{name}`" not in text]
    assert not missing, f"not named in docs/: {', '.join(missing)}"
    hooks = [hook for hook in HOOKS.values() if f"`{hook}`" not in text]
    assert not hooks, f"hooks not named in docs/: {hooks}"


def test_the_index_links_every_page():
    index = (ROOT / "docs" / "index.md").read_text()
    linked = set(re.findall(r"\]\(([\w-]+\.md)(?:#[\w-]+)?\)", index))
    pages = {p.name for p in (ROOT / "docs").glob("*.md")} - {"index.md"}
    assert pages <= linked, f"docs/index.md does not link {sorted(pages - linked)}"
