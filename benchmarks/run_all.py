"""Run every benchmark, one after the other; each prints its table and writes its JSON.

    .venv/bin/python benchmarks/run_all.py [--quick]

The JSON files go to ``out/benchmarks/`` (or the folder named by ``STOCHSHAPE_BENCHMARKS``).
``--quick`` leaves out the slow ones (streaming the 655 362-vertex sphere, the ensemble,
the conformal maps). Run on an otherwise idle machine: the figures are ratios measured
side by side, but other work on the machine still moves them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
QUICK = ["bench_harmonics.py", "bench_simulation.py", "bench_fbm.py", "bench_wavelets.py", "bench_render.py"]
SLOW = ["bench_streaming.py", "bench_ensemble.py", "bench_conformal.py", "bench_manifold.py", "bench_auto.py"]


def main() -> int:
    quick = "--quick" in sys.argv[1:]
    failed = []
    for name in QUICK + ([] if quick else SLOW):
        if not (HERE / name).is_file():
            continue
        print(f"\n=== {name}", flush=True)
        if subprocess.run([sys.executable, str(HERE / name)], cwd=HERE).returncode != 0:
            failed.append(name)
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
