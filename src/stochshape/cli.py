"""The ``stochshape`` command line.

``stochshape plugins [--json]`` lists the registered components;
``stochshape simulate [SHAPE] [options] --out DIR`` runs a simulation and writes
``DIR/trajectory.npz``, ``DIR/config.toml``, ``DIR/quality.json`` and rendered images;
``stochshape compare [INPUTS] --out DIR`` compares the reconstruction error of every basis
(:mod:`stochshape.compare`).

Errors print one line and exit with status 1 (``--debug`` shows the traceback); warnings
print one line each, ``stochshape: warning: ...``; an interrupt (Ctrl-C) prints one line
and exits with status 130.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .atomic import atomic_path
from .component import KINDS
from .config import DEFAULT_CONFIG, load_config, merge_config, write_config
from .errors import ConfigError, StochShapeError, StochShapeWarning
from .meshio import BUILTIN_PREFIX, load_shape
from .registry import Registry
from .simulator import run_config

__all__ = ["main", "build_parser"]

DEFAULT_OUT = "stochshape-out"
#: Exit status after an interrupt (128 + SIGINT), as shells report it.
INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"stochshape: error: {message} (see {self.prog} --help)\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    common = _Parser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks of errors")
    parser = _Parser(prog="stochshape", description="Stochastic evolutions of 3-D shapes.", parents=[common])
    parser.add_argument("--version", action="version", version=f"stochshape {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    plugins = sub.add_parser(
        "plugins",
        parents=[common],
        help="list the registered components",
        description="List the registered components (bases, parameterisations, covariances, processes) and the "
        "plugin and package that provide each.",
    )
    plugins.add_argument("--json", action="store_true", help="print {kind: [names]} as JSON")

    sim = sub.add_parser(
        "simulate",
        parents=[common],
        help="simulate a shape's stochastic evolution",
        description=(
            "Simulate a shape's stochastic evolution. With no shape and no options: a Q-Wiener process "
            f"with a Bessel covariance on {DEFAULT_CONFIG['run']['shape']}, spherical harmonics up to degree "
            f"{DEFAULT_CONFIG['basis']['max_degree']}, radial projection, "
            f"{DEFAULT_CONFIG['run']['steps']} steps to t = {DEFAULT_CONFIG['run']['t_end']}, seed 0."
        ),
    )
    sim.add_argument("shape", nargs="?", help="a mesh file, or builtin:NAME (sphere, ellipsoid, torus, blob)")
    sim.add_argument("--config", type=Path, help="a TOML config (tables [basis], [parameterisation], ...)")
    for kind in KINDS:
        sim.add_argument(f"--{kind}", metavar="NAME", help=f"the {kind} plugin to use")
    sim.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="TABLE.KEY=VALUE",
        help="set a parameter, e.g. basis.max_degree=20 or covariance.scale=0.1 (VALUE in TOML syntax)",
    )
    sim.add_argument("--steps", type=_positive_int, help="number of time steps (replaces a config's times)")
    sim.add_argument("--t-end", type=float, help="end time (replaces a config's times)")
    sim.add_argument("--seed", type=int, help="random seed (non-negative)")
    sim.add_argument("--n-paths", type=_positive_int, help="number of independent paths")
    sim.add_argument("--repair", action="store_true", help="repair the mesh file's defects, saying what changed")
    sim.add_argument(
        "--allow-folds", action="store_true", help="accept a map that folds triangles where the run inverts it"
    )
    sim.add_argument("--out", type=Path, default=Path(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    sim.add_argument("--no-render", action="store_true", help="write no images")
    sim.add_argument("--frames", type=_positive_int, default=6, help="frames in the rendered strip (default 6)")

    from .compare import BUDGETS

    cmp = sub.add_parser(
        "compare",
        parents=[common],
        help="reconstruction error of every basis at equal coefficient budgets",
        description=(
            "Encode each input in every registered basis (meshes: with every parameterisation that accepts "
            "them) and rebuild it from K coefficients, linearly and best-K; write results.csv, skipped.csv "
            "(every combination left out, with its reason), summary.md and summary.tex (a table per error "
            "measure) and figures (errors.*, figures/<input>.*). Analytic test functions on the sphere are "
            "included unless --no-functions."
        ),
    )
    cmp.add_argument("inputs", nargs="*", help="mesh files or builtin:NAME (default: the built-in shapes)")
    cmp.add_argument("--out", type=Path, default=Path("stochshape-compare"), help="output folder")
    cmp.add_argument("--budgets", default=",".join(map(str, BUDGETS)), help="comma-separated K values")
    cmp.add_argument("--reference-degree", type=int, default=191, help="degree of the reference grid for functions")
    cmp.add_argument("--no-functions", action="store_true", help="leave out the analytic test functions")
    cmp.add_argument("--repair", action="store_true", help="repair the mesh files' defects, saying what changed")
    cmp.add_argument("--allow-folds", action="store_true", help="also encode meshes through maps that fold")
    cmp.add_argument(
        "--samples", type=_positive_int, default=20000, help="surface samples for Chamfer and Hausdorff (default 20000)"
    )
    cmp.add_argument("--formats", default="png,pdf,svg", help="comma-separated figure formats (default png,pdf,svg)")
    return parser


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for kind in KINDS:
        name = getattr(args, kind)
        if name:
            out[kind] = {"name": name}
    for item in args.settings:
        key, sep, value = item.partition("=")
        table, dot, param = key.strip().partition(".")
        if not sep or not dot or not param:
            raise ConfigError(f"--set expects TABLE.KEY=VALUE (e.g. basis.max_degree=20), got {item!r}")
        out.setdefault(table, {})[param] = _parse_value(value.strip())
    run = {
        "shape": args.shape,
        "steps": args.steps,
        "t_end": args.t_end,
        "seed": args.seed,
        "n_paths": args.n_paths,
        "repair": args.repair or None,
        "allow_folds": args.allow_folds or None,
    }
    run = {k: v for k, v in run.items() if v is not None}
    if run:
        out.setdefault("run", {}).update(run)
    return out


def _plugins(args: argparse.Namespace) -> int:
    registry = Registry()
    listing = registry.as_dict()
    if args.json:
        print(json.dumps(listing, indent=2))
        return 0
    for kind, names in listing.items():
        print(f"{kind}:")
        for name in names:
            print(f"  {name:24s} {registry.provider(kind, name)}")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    base = load_config(args.config) if args.config else load_config({})
    config = merge_config(base, _overrides(args))
    start = time.perf_counter()
    traj = run_config(config)
    for change in traj.mesh.repairs:
        print(f"repaired {traj.mesh.source}: {change}", file=sys.stderr)
    vertices = traj.vertices
    elapsed = time.perf_counter() - start
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    traj.save(out / "trajectory.npz")
    write_config(out / "config.toml", traj.config)
    with atomic_path(out / "quality.json") as tmp:
        tmp.write_text(json.dumps(traj.map.quality.as_dict(), indent=2) + "\n")
    written = ["trajectory.npz", "config.toml", "quality.json"]
    if not args.no_render:
        from .render import render_gif, render_strip

        first = vertices if traj.n_paths is None else vertices[0]
        labels = [f"t = {t:.2f}" for t in traj.times]
        render_strip(first, traj.faces, out / "trajectory.png", n=min(args.frames, len(traj.times)), labels=labels)
        render_gif(first, traj.faces, out / "trajectory.gif", n=min(len(traj.times), 60))
        written += ["trajectory.png", "trajectory.gif"]
    c = traj.config
    print(
        f"simulated {c['run']['shape']}: {traj.start.shape[0]} vertices, {traj.basis_rows.shape[0]} coefficients "
        f"({c['basis']['name']}), {c['process']['name']} with {c['covariance']['name']} covariance, "
        f"{len(traj.times) - 1} steps to t = {traj.times[-1]:g}"
        + ("" if traj.n_paths is None else f", {traj.n_paths} paths")
        + f", in {elapsed:.2f} s"
    )
    print(f"map ({c['parameterisation']['name']}): {traj.map.quality.summary()}")
    print(f"wrote {', '.join(written)} to {out}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from .compare import compare_reconstruction
    from .compare_report import FIGURE_FORMATS, describe_outputs, write_results

    try:
        budgets = [int(k) for k in args.budgets.split(",") if k.strip()]
    except ValueError:
        raise ConfigError(f"--budgets must be comma-separated integers, got {args.budgets!r}") from None
    formats = [f.strip() for f in args.formats.split(",") if f.strip()]
    if not set(formats) <= set(FIGURE_FORMATS):  # before the comparison, which takes minutes
        raise ConfigError(f"--formats must be among {','.join(FIGURE_FORMATS)}, got {args.formats!r}")
    specs = args.inputs or [f"{BUILTIN_PREFIX}{name}" for name in ("ellipsoid", "blob", "torus")]
    meshes = {}
    for spec in specs:
        name = spec[len(BUILTIN_PREFIX) :] if spec.startswith(BUILTIN_PREFIX) else Path(spec).stem
        while name in meshes:  # two files of the same name in different folders
            name += "'"
        meshes[name] = load_shape(spec, repair=args.repair)
        for change in meshes[name].repairs:
            print(f"repaired {spec}: {change}", file=sys.stderr)
    result = compare_reconstruction(
        meshes,
        {} if args.no_functions else None,
        budgets=budgets,
        reference_degree=args.reference_degree,
        surface_samples=args.samples,
        allow_folds=args.allow_folds,
        progress=True,
    )
    paths = write_results(result, args.out, formats=formats)
    print(f"{len(result.rows)} measurements, {len(result.skipped)} skips (reasons in skipped.csv and summary.md)")
    print(f"wrote {describe_outputs(paths)} to {args.out}")
    return 0


COMMANDS = {"plugins": _plugins, "simulate": _simulate, "compare": _compare}


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Print a warning as one line, without Python's echo of the source line."""
    label = "" if issubclass(category, StochShapeWarning) else f"{category.__name__}: "
    print(f"stochshape: warning: {label}{message}", file=sys.stderr if file is None else file)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = getattr(args, "debug", False)
    shown = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return COMMANDS[args.command](args)
    except BrokenPipeError:  # output piped into a program that stopped reading
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        if debug:
            raise
        print("stochshape: interrupted", file=sys.stderr)
        return INTERRUPTED
    except (StochShapeError, OSError) as exc:
        if debug:
            raise
        print(f"stochshape: error: {exc}", file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = shown


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
