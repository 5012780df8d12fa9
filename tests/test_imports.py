"""``import stochshape`` stays light: heavy dependencies load when they are first used."""

import subprocess
import sys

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
