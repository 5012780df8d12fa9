"""Peak memory of a run streamed to disk, against the size of what it writes.

Writes the 655 362-vertex icosphere (``builtin`` subdivision 8) to an OBJ file and runs
``stochshape simulate`` on it in a child process at degree 31 (``K = 1024``) for 200 steps
(201 frames): the vertices alone are 3.2 GB in float64, the ``(K, V)`` basis 5.4 GB. The
child's peak resident memory (``getrusage``) must stay within 2 GiB (the default memory
budget is 1 GiB). Also a smaller job for comparison. Run::

    .venv/bin/python benchmarks/bench_streaming.py [--subdivisions 8] [--steps 200] [--degree 31]
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import table, write_json

from stochshape.export import write_obj
from stochshape.shapes import sphere


def streamed(mesh: Path, out: Path, steps: int, degree: int) -> dict:
    """Run ``stochshape simulate`` in a child; its wall time, peak RSS and output size."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "stochshape.cli", "simulate", str(mesh), "--steps", str(steps), "--set",
         f"basis.max_degree={degree}", "--parameterisation", "radial", "--no-render", "--quiet", "--out", str(out)],
        check=True, capture_output=True, text=True,
    )
    wall = time.perf_counter() - start
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"peak_rss_GiB": peak_kib / 2**20, "wall_s": wall, "disk_GB": size / 1e9, "_before": before}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subdivisions", type=int, default=8)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--degree", type=int, default=31)
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for subdivisions, steps, degree in ((6, 50, 15), (args.subdivisions, args.steps, args.degree)):
            v, f = sphere(subdivisions) if subdivisions <= 7 else _fine_sphere(subdivisions)
            mesh = Path(tmp) / f"sphere{subdivisions}.obj"
            write_obj(mesh, v, f)
            out = Path(tmp) / f"run{subdivisions}"
            result = streamed(mesh, out, steps, degree)
            result.pop("_before")
            rows.append({"vertices": len(v), "degree": degree, "frames": steps + 1,
                         "vertices_GB": len(v) * (steps + 1) * 3 * 8 / 1e9,
                         "basis_GB": (degree + 1) ** 2 * len(v) * 8 / 1e9, **result})
            shutil.rmtree(out)
    print(table(rows, ["vertices", "degree", "frames", "vertices_GB", "basis_GB", "peak_rss_GiB", "disk_GB", "wall_s"]))
    print("\n(peak RSS is the largest of the child runs so far: read the last row for the large job)")
    print(f"\nwrote {write_json('streaming', {'runs': rows})}")


def _fine_sphere(subdivisions: int):
    """The icosphere beyond the built-in shapes' limit, by the same subdivision."""
    from stochshape.shapes import _subdivide

    v, f = sphere(7)
    for _ in range(subdivisions - 7):
        v, f = _subdivide(v, f)
    return v, f


if __name__ == "__main__":
    main()
