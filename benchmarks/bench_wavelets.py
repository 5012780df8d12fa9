"""Timing of the HEALPix wavelet bases: point location, evaluation and synthesis at many points.

Run on demand::

    .venv/bin/python benchmarks/bench_wavelets.py                 # 100 000 points, Haar level 4 (K = 3072)
    .venv/bin/python benchmarks/bench_wavelets.py --wavelet db4   # the smooth basis
    .venv/bin/python benchmarks/bench_wavelets.py --dense         # also the dense (n, K) array (2.5 GB here)

Each figure is the best of ``--repeat`` runs, in seconds, after a warm-up call
(``common.best_of``); the first call, which builds the basis' cached tables, is timed
separately.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from common import best_of

from stochshape_plugins import healpix
from stochshape_plugins.wavelets import HealpixHaar, HealpixWavelet


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=100_000, help="number of evaluation points (default 100000)")
    parser.add_argument("--level", type=int, default=4, help="finest level; K = 12 * 4**level (default 4)")
    parser.add_argument("--wavelet", default="haar", help="'haar' for healpix-haar, or a pywt filter such as db4")
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per figure (default 5)")
    parser.add_argument("--dense", action="store_true", help="also time the dense evaluate() (n * K * 8 bytes)")
    args = parser.parse_args(argv)

    if args.wavelet == "haar":
        basis = HealpixHaar(level=args.level)
    else:
        basis = HealpixWavelet(wavelet=args.wavelet, level=args.level)
    rng = np.random.default_rng(0)
    pts = rng.standard_normal((args.points, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    coef = rng.standard_normal((basis.size, 3))

    start = time.perf_counter()
    basis.evaluate_sparse(pts[:10])
    first = time.perf_counter() - start

    times = {
        "first call (tables)": first,
        "point location": best_of(lambda: healpix.point_to_pixel(pts, basis.nside), args.repeat),
        "evaluate_sparse": best_of(lambda: basis.evaluate_sparse(pts), args.repeat),
        "synthesise (K, 3)": best_of(lambda: basis.synthesise(coef, pts), args.repeat),
        "grid_values (pywt)": best_of(lambda: basis.grid_values(coef), args.repeat),
        "analyse (pywt)": best_of(lambda: basis.analyse(basis.grid_values(coef)), args.repeat),
    }
    if args.dense:
        times["evaluate (dense)"] = best_of(lambda: basis.evaluate(pts), max(1, min(args.repeat, 2)))

    nnz = basis.evaluate_sparse(pts).nnz
    print(f"{basis!r}: K = {basis.size}, {args.points} points, {nnz / args.points:.1f} non-zeros per point")
    for label, seconds in times.items():
        print(f"  {label:<22s} {seconds:8.4f} s")
    return times


if __name__ == "__main__":
    main()
