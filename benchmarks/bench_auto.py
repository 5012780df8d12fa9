"""The default map, ``auto``, on every closed genus-0 shared mesh: what it chose, why, and how long it took.

For each mesh, :class:`~stochshape_plugins.auto.Auto` with its defaults (``radial``, then
``conformal``, then ``area-preserving``, the first that maps the mesh bijectively): the
map chosen, its folds, the reason it reports, and the wall and CPU seconds of the whole
choice (every map tried included), as a Markdown table; ``docs/parameterisations.md`` shows
it as printed. Run::

    .venv/bin/python benchmarks/bench_auto.py
"""

from __future__ import annotations

import time
import warnings

from common import MESH_DIR, table, write_json

from stochshape import Registry
from stochshape.meshio import load_mesh

#: The columns of the printed table (docs/parameterisations.md shows it as printed).
COLUMNS = ["mesh", "V", "map chosen", "folds", "why", "wall s", "CPU s"]
MESHES = ("spot", "blub", "bunny_closed", "armadillo", "hand_closed", "goathead", "human_man", "scorpion", "stuffedtoy")


def main() -> None:
    registry = Registry()
    rows = []
    for name in MESHES:
        path = MESH_DIR / f"{name}.obj"
        if not path.is_file():
            print(f"{name}: not in {MESH_DIR}, left out")
            continue
        mesh = load_mesh(path)
        started, cpu = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            smap = registry.create("parameterisation", "auto").fit(mesh)
        rows.append({"mesh": name, "V": mesh.n_vertices, "map chosen": smap.chosen, "folds": smap.folds,
                     "why": smap.quality.choice, "wall s": time.perf_counter() - started,
                     "CPU s": time.process_time() - cpu})
    print(table(rows, COLUMNS))
    print(write_json("auto", {"rows": rows}))


if __name__ == "__main__":
    main()
