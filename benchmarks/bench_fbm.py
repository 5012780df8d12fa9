"""Batched Davies–Harte fBM against the same work done path by path.

Generates fractional Brownian motion for ``3 x K`` coefficient paths (default 3 x 256)
of ``T`` steps (default 1000), three ways:

* **batched**: the ``fbm`` process, one batched inverse FFT over all ``3K`` paths
  (:meth:`FractionalBrownianMotion.simulate_paths` with one generator), including the
  normal draws; also the transform alone (:meth:`drive` on pre-drawn normals);
* **loop**: a Python loop over the ``3K`` paths, each drawing its ``2T`` normals and
  calling the single-path Davies–Harte (:func:`stochshape_plugins.fbm.davies_harte` on a
  1-d array, with the same cached eigenvalues);
* **fbm package** (if installed): ``fbm.FBM(T, hurst).fbm()`` once per path, as a
  path-by-path user of that package would.

Run on demand, not part of the test suite::

    .venv/bin/python benchmarks/bench_fbm.py [--hurst 0.7] [--coefficients 256] [--steps 1000] [--repeats 5]

Timings are wall-clock, best and median of ``--repeats`` runs, single-threaded numpy
FFTs; on a shared machine they are indicative only.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from stochshape_plugins.fbm import FractionalBrownianMotion, davies_harte


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Best and median wall-clock seconds of ``repeats`` calls (after one warm-up call)."""
    fn()
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - start)
    return min(runs), statistics.median(runs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hurst", type=float, default=0.7)
    parser.add_argument("--coefficients", type=int, default=256, help="K; 3K paths are generated")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    K, n, hurst = args.coefficients, args.steps, args.hurst

    proc = FractionalBrownianMotion(hurst=hurst)
    times = np.linspace(0.0, 1.0, n + 1)
    lam = np.ones(K)
    x0 = np.zeros((K, 3))
    h = 1.0 / n

    def batched() -> np.ndarray:
        return proc.simulate_paths(x0, times, lam, [np.random.default_rng(1)])

    noise = np.random.default_rng(1).standard_normal((1, *proc.noise_shape(times, K)))

    def batched_transform() -> np.ndarray:
        return proc.drive(x0, times, lam, noise)

    def loop() -> np.ndarray:
        rng = np.random.default_rng(1)
        out = np.empty((3 * K, n + 1))
        out[:, 0] = 0.0
        for p in range(3 * K):
            fgn = davies_harte(rng.standard_normal(2 * n), hurst, axis=0)
            np.cumsum(fgn * h**hurst, out=out[p, 1:])
        return out

    rows = [
        ("batched (one FFT), draws included", timed(batched, args.repeats)),
        ("batched, transform only", timed(batched_transform, args.repeats)),
        (f"loop over {3 * K} paths, single-path Davies-Harte", timed(loop, args.repeats)),
    ]
    try:
        from fbm import FBM
    except ImportError:
        print("(the fbm package is not installed: `pip install fbm` to compare with it)")
    else:
        np.random.seed(1)

        def package() -> list[np.ndarray]:
            return [FBM(n, hurst, length=1.0).fbm() for _ in range(3 * K)]

        rows.append((f"fbm package FBM(n, hurst).fbm(), {3 * K} calls", timed(package, max(1, args.repeats // 2))))

    base = rows[0][1][0]
    print(f"fBM, H = {hurst}: {3 * K} coefficient paths x {n} steps ({3 * K * n:,} values)")
    print(f"{'method':58s} {'best s':>9s} {'median s':>9s} {'x batched':>10s}")
    for label, (best, med) in rows:
        print(f"{label:58s} {best:9.4f} {med:9.4f} {best / base:10.1f}")


if __name__ == "__main__":
    main()
