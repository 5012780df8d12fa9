"""``import stochshape`` stays light, and the import graph of ``src/`` has no cycle.

The graph is read from the source with :mod:`ast` (every ``import`` statement counts,
inside functions and ``TYPE_CHECKING`` blocks too): a cycle is a pair of modules that
cannot be read one after the other, whatever Python's import order makes work today.
The core (everything but the applications built on it: rendering, the comparison,
fitting and the command line) imports none of those applications and not matplotlib.
"""

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
#: Modules and packages of ``stochshape`` that are applications, not core.
APPLICATIONS = ("render", "compare", "inference", "cli", "commands", "tree_commands")

HEAVY = ("trimesh", "matplotlib", "igl", "scipy", "PIL", "pywt", "tqdm")


def loaded_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(m for m in {HEAVY!r} if m in sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_import_loads_no_heavy_dependency():
    assert loaded_after("import stochshape") == set()


def test_a_builtin_shape_needs_no_mesh_library():
    assert loaded_after("from stochshape.meshio import load_shape; load_shape('builtin:blob')") == set()


def test_reading_a_mesh_file_loads_the_mesh_checks(tmp_path):
    path = tmp_path / "tet.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    assert "scipy" in loaded_after(f"from stochshape.meshio import load_mesh; load_mesh({str(path)!r})")


def _modules() -> dict[str, tuple[Path, bool]]:
    """``{dotted name: (path, is a package)}`` of every module under ``src/``."""
    out = {}
    for path in SRC.rglob("*.py"):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        package = parts[-1] == "__init__"
        if package:
            parts = parts[:-1]
        out[".".join(parts)] = (path, package)
    return out


def _imports(name: str, path: Path, package: bool, known) -> set[str]:
    """The modules of ``known`` that the module ``name`` imports anywhere in its source."""
    base = name.split(".") if package else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                module = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            subs = {f"{module}.{a.name}" for a in node.names if f"{module}.{a.name}" in known}
            found.update(subs)
            if len(subs) < len(node.names):
                found.add(module)
    return found


def import_graph() -> dict[str, set[str]]:
    """``{module: the modules of src/ it imports}``, read with ast."""
    mods = _modules()
    return {name: {m for m in _imports(name, *mods[name], mods) if m in mods and m != name} for name in mods}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _application(module: str) -> bool:
    parts = module.split(".")
    if parts[0] != "stochshape" or len(parts) < 2:
        return False
    return parts[1] in APPLICATIONS


def test_the_graph_sees_imports_of_every_form():
    graph = import_graph()
    assert "stochshape.law" in graph["stochshape.process"]  # from .law import ...
    assert "stochshape.toeplitz" in graph["stochshape.inference"]  # from ..toeplitz import ...
    assert "stochshape.compare.report" in graph["stochshape.compare"]  # inside a function
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle_in_src():
    found = cycles(import_graph())
    assert not found, f"import cycles in src/: {found}; move what both sides need into a module of its own"


def test_the_core_imports_no_application_and_no_matplotlib():
    mods = _modules()
    offending = []
    for name, (path, package) in mods.items():
        if _application(name):
            continue
        for module in _imports(name, path, package, mods):
            if module.split(".")[0] == "matplotlib" or _application(module):
                offending.append(f"{name} imports {module}")
    assert not offending, f"the core imports an application: {offending}"
