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
import signal
import sys
import threading
import tomllib
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import interrupts
from .component import KINDS
from .config import DEFAULT_CONFIG, load_config, merge_config, parse_value
from .ensemble import DEFAULT_MEMORY
from .errors import ConfigError, StochShapeError, StochShapeWarning
from .export import FORMATS
from .meshio import BUILTIN_PREFIX, load_shape
from .options import positive_int
from .registry import Registry
from .resources import format_bytes
from .synthesis import METHODS, PRECISIONS, TRANSFORM_DEGREE
from .validation import allow_code

__all__ = ["main", "build_parser"]

DEFAULT_OUT = "stochshape-out"
#: Exit status after an interrupt (128 + SIGINT) and after SIGTERM (128 + 15), as shells report them.
INTERRUPTED = 130
TERMINATED = 143


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"stochshape: error: {message} (see {self.prog} --help)\n")


def _size(text: str) -> float:
    """A size in bytes from ``"512M"``, ``"4G"``, ``"1.5G"`` or a plain number of bytes."""
    units = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
    body = text.strip().upper().removesuffix("B").removesuffix("I")
    unit = body[-1:] if body[-1:] in units else ""
    try:
        value = float(body[: len(body) - len(unit)]) * units[unit]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a size such as 512M or 4G, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite size such as 512M or 4G, got {text!r}")
    return value


def _out(text: str) -> Path:
    """An output folder: any path but the empty one (which would name the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty path")
    return Path(text)


def _code_options(parser: argparse.ArgumentParser) -> None:
    """``--allow-code`` and ``--trust-module``: whether a config's ``"module:function"`` references may run."""
    parser.add_argument(
        "--allow-code", action="store_true", default=argparse.SUPPRESS,
        help="let the config's 'module:function' references (an ito drift, a localised weight) import and run "
        "that code; only for configs and run folders whose origin you trust",
    )
    parser.add_argument(
        "--trust-module", action="append", default=argparse.SUPPRESS, metavar="MODULE",
        help="let the config name functions of this module (and its submodules) only; repeatable",
    )


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    common = _Parser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks of errors")
    common.add_argument(
        "--quiet", action="store_true", default=argparse.SUPPRESS, help="no progress bars (none off a terminal either)"
    )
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
            f"{DEFAULT_CONFIG['basis']['max_degree']}, the map auto (the first bijective map; radial here), "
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
    sim.add_argument("--steps", type=positive_int, help="number of time steps (replaces a config's times)")
    sim.add_argument("--t-end", type=float, help="end time (replaces a config's times)")
    sim.add_argument("--seed", type=int, help="random seed (non-negative)")
    sim.add_argument("--n-paths", type=positive_int, help="number of independent paths")
    sim.add_argument("--repair", action="store_true", help="repair the mesh file's defects, saying what changed")
    sim.add_argument(
        "--allow-folds", action="store_true", help="accept a map that folds triangles where the run inverts it"
    )
    sim.add_argument("--precision", choices=PRECISIONS, help="synthesis precision (default float64)")
    sim.add_argument(
        "--synthesis", choices=METHODS, help="matrix product, fast transform, or auto (default: transform from degree "
        f"{TRANSFORM_DEGREE} when available)",
    )
    sim.add_argument(
        "--condition", action="append", metavar="MESH@TIME[~NOISE]",
        help="condition the run on a shape observed at a time of its grid, exactly or with noise of this size "
        "(mesh units); repeatable",
    )
    sim.add_argument("--tree", type=Path, metavar="TREE.nwk", help="run along a rooted tree (Newick, branch lengths)")
    sim.add_argument("--out", type=_out, default=Path(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    sim.add_argument(
        "--overwrite", action="store_true",
        help=(
            "replace an earlier run in --out (only the files stochshape simulate wrote there; "
            "anything else is refused)"
        ),
    )
    _code_options(sim)
    from .render.redraw import add_picture_arguments, add_tree_picture_arguments

    pictures = sim.add_argument_group("pictures")
    pictures.add_argument("--no-render", action="store_true", help="write no images")
    add_picture_arguments(pictures)
    sim.add_argument("--export", choices=FORMATS, help="also write one mesh per frame (of path 0) in this format")
    big = sim.add_argument_group("large runs and ensembles")
    big.add_argument(
        "--memory", type=_size, default=DEFAULT_MEMORY, metavar="SIZE",
        help=f"memory budget, e.g. 512M or 4G (default {format_bytes(DEFAULT_MEMORY)}); the run streams to disk "
        "within it",
    )
    big.add_argument("--first-path", type=int, help="index of the first path (to split an ensemble across jobs)")
    big.add_argument(
        "--summary-only", action="store_true", help="keep per-frame mean, variance and per-level energy, not the paths"
    )
    big.add_argument("--workers", type=positive_int, help="run the paths on a local Dask cluster of this many workers")
    big.add_argument("--scheduler", metavar="ADDRESS", help="run the paths on an existing Dask cluster")

    exp = sub.add_parser(
        "export",
        parents=[common],
        help="write the frames of a finished run as mesh files",
        description="Write every frame of a finished run (one path) as a mesh file with its time: PLY, OBJ, or VTK "
        "with a ParaView series.pvd time series; frames.csv lists the files and times. A run along a tree "
        "(simulate --tree) writes each node's shape instead, as NAME.FORMAT named as the node, and nodes.csv "
        "(node,parent,depth,leaf,file); for VTK also nodes.pvd, every node one named block for ParaView.",
    )
    exp.add_argument("run", type=Path, help="the run's folder (the --out of stochshape simulate)")
    exp.add_argument("--format", choices=FORMATS, default="ply", help="mesh format (default ply)")
    exp.add_argument("--path", type=int, help="which path of an ensemble")
    exp.add_argument("--out", type=_out, help="output folder (default RUN/meshes-FORMAT)")
    exp.add_argument("--overwrite", action="store_true", help="replace an earlier export in --out (never a run)")

    fit = sub.add_parser(
        "fit",
        parents=[common],
        help="fit a process to a run's coefficient paths: estimates, standard errors, AIC/BIC",
        description="Fit a process, with the covariance family of the run's config, to the run's coefficient "
        "paths by maximum likelihood; write fit.json (params, stderr, loglik, aic, bic), fit.md and a plot.",
    )
    fit.add_argument(
        "run", type=Path,
        help="a run's folder (the --out of stochshape simulate), or a folder of meshes of one connectivity listed "
        "with their times in frames.csv (frame,time,file)",
    )
    fit.add_argument("--config", type=Path, help="for a folder of meshes: the basis, map and covariance family")
    fit.add_argument("--allow-folds", action="store_true", help="encode meshes through a map that folds")
    fit.add_argument("--process", default="ou", help="the process to fit: brownian, ou or fbm (default ou)")
    fit.add_argument("--compare", action="store_true", help="also fit brownian, ou and fbm and rank them by AIC/BIC")
    fit.add_argument("--out", type=_out, default=Path("stochshape-fit"), help="output folder")
    fit.add_argument("--overwrite", action="store_true", help="replace an earlier fit in --out (never a run)")
    _code_options(fit)
    _tree_options(fit)

    rec = sub.add_parser(
        "reconstruct",
        parents=[common],
        help="ancestral shapes: posterior mean and sd at every internal node of a tree",
        description="Reconstruct the shapes at the internal nodes of a tree from the leaf shapes (a folder of "
        "meshes named as the leaves, or a tree run), with the process fitted unless its parameters are given "
        "with --set; write reconstruction.npz, nodes/NAME.ply, reconstruction.json, tree.png and tree_shapes.png "
        "(the tree with the leaves' shapes and the posterior mean shapes, coloured by their sd).",
    )
    rec.add_argument("run", type=Path, help="a folder of meshes named as the leaves, or a tree run's folder")
    rec.add_argument("--config", type=Path, help="for a folder of meshes: the basis, map and covariance")
    rec.add_argument("--allow-folds", action="store_true", help="encode meshes through a map that folds")
    rec.add_argument("--process", default="brownian", help="the process on the tree (default brownian)")
    rec.add_argument("--out", type=_out, default=Path("stochshape-reconstruct"), help="output folder")
    rec.add_argument("--overwrite", action="store_true", help="replace a reconstruction already in --out")
    _tree_options(rec, required=True)
    pictures = rec.add_argument_group("pictures")
    pictures.add_argument("--no-render", action="store_true", help="write no images (tree.png, tree_shapes.png)")
    add_tree_picture_arguments(pictures)

    ren = sub.add_parser(
        "render",
        parents=[common],
        help="redraw the pictures of a finished run, without simulating",
        description="Redraw the strip, the animation and (for an ensemble) the grid of paths of a finished run with "
        "other picture options; a --summary-only run shows its mean shape, coloured by the standard deviation. "
        "A run along a tree gets tree.png, nodes.png and tree_shapes.png (the tree with each node's shape).",
    )
    ren.add_argument("run", type=Path, help="the run's folder (the --out of stochshape simulate)")
    ren.add_argument(
        "--out", type=_out,
        help="a new folder for the pictures (default: the run's folder, replacing the run's own pictures)",
    )
    ren.add_argument("--overwrite", action="store_true", help="replace an earlier render in --out (never a run)")
    add_picture_arguments(ren)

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
    cmp.add_argument("--out", type=_out, default=Path("stochshape-compare"), help="output folder")
    cmp.add_argument("--overwrite", action="store_true", help="replace an earlier comparison in --out")
    cmp.add_argument("--budgets", default=",".join(map(str, BUDGETS)), help="comma-separated K values")
    cmp.add_argument("--reference-degree", type=int, default=191, help="degree of the reference grid for functions")
    cmp.add_argument("--no-functions", action="store_true", help="leave out the analytic test functions")
    cmp.add_argument("--repair", action="store_true", help="repair the mesh files' defects, saying what changed")
    cmp.add_argument("--allow-folds", action="store_true", help="also encode meshes through maps that fold")
    cmp.add_argument(
        "--samples", type=positive_int, default=20000, help="surface samples for Chamfer and Hausdorff (default 20000)"
    )
    cmp.add_argument("--formats", default="png,pdf,svg", help="comma-separated figure formats (default png,pdf,svg)")
    return parser


def _tree_options(parser: argparse.ArgumentParser, required: bool = False) -> None:
    """The options of a fit or a reconstruction on a tree."""
    parser.add_argument("--tree", type=Path, required=required, metavar="TREE.nwk",
                        help=("fit on this tree (Newick): the leaves are a folder of meshes named as them, "
                              "or a tree run"))
    parser.add_argument("--set", dest="settings", action="append", default=[], metavar="process.KEY=VALUE",
                        help="with --tree: a process parameter (fixed in a reconstruction, a start in a fit)")
    parser.add_argument("--path", type=int, help="with --tree on a tree run of several paths: which path (default 0)")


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
        out.setdefault(table, {})[param] = parse_value(value.strip())
    run = {
        "shape": args.shape,
        "steps": args.steps,
        "t_end": args.t_end,
        "seed": args.seed,
        "n_paths": args.n_paths,
        "repair": args.repair or None,
        "allow_folds": args.allow_folds or None,
        "first_path": args.first_path,
        "precision": args.precision,
        "synthesis": args.synthesis,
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
    from .commands import simulate_command

    if args.export and args.summary_only:  # both keep nothing to export
        raise ConfigError("--export writes the frames of path 0, which --summary-only does not keep; drop one of them")
    if args.workers and args.scheduler:
        raise ConfigError("--workers starts a local cluster and --scheduler names an existing one; give one of them")

    base = load_config(args.config) if args.config else load_config({})
    config = merge_config(base, _overrides(args))
    config = _implied_parameterisation(config, args)
    if not args.no_render:  # every picture option, before any work
        from .render.redraw import PictureOptions

        PictureOptions.from_args(args).check(n_paths=config["run"].get("n_paths"), summary_only=args.summary_only)
    if args.tree is not None or "tree" in config:
        from .tree_commands import simulate_tree_command

        if not args.no_render:
            _needs_plots("the figure of the tree (--no-render draws none)")
        return simulate_tree_command(config, args)
    if args.condition or config.get("condition"):
        from .tree_commands import simulate_conditioned_command

        return simulate_conditioned_command(config, args)
    return simulate_command(config, args)


def _implied_parameterisation(config: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """A basis on the mesh itself (``--basis manifold-harmonics``) implies the map-free ``intrinsic``.

    Only when no parameterisation was named (by ``--parameterisation``, ``--set
    parameterisation.*`` or a ``[parameterisation]`` table of ``--config``).
    """
    named = args.parameterisation or any(s.strip().startswith("parameterisation.") for s in args.settings)
    if named or (args.config and "parameterisation" in tomllib.loads(Path(args.config).read_text("utf-8"))):
        return config
    from .registry import Registry

    basis = Registry().get("basis", config["basis"]["name"])
    if basis.domain == "mesh":
        config["parameterisation"] = {"name": "intrinsic"}
    return config


def _export(args: argparse.Namespace) -> int:
    from .commands import export_command

    return export_command(args)


def _needs_plots(purpose: str) -> None:
    """Refuse, before any work, a command whose figures need matplotlib when it is not installed."""
    from .resources import optional_package

    optional_package("matplotlib", "plots", purpose)


def _fit(args: argparse.Namespace) -> int:
    from .commands import fit_command

    _needs_plots("the fit report's plot")
    if args.tree is not None:
        from .tree_commands import fit_tree_command

        return fit_tree_command(args)
    return fit_command(args)


def _render(args: argparse.Namespace) -> int:
    from .render.redraw import render_command

    return render_command(args)


def _compare(args: argparse.Namespace) -> int:
    from .compare.report import FIGURE_FORMATS

    try:
        budgets = [int(k) for k in args.budgets.split(",") if k.strip()]
    except ValueError:
        raise ConfigError(f"--budgets must be comma-separated integers, got {args.budgets!r}") from None
    formats = [f.strip() for f in args.formats.split(",") if f.strip()]
    if not set(formats) <= set(FIGURE_FORMATS):  # before the comparison, which takes minutes
        raise ConfigError(f"--formats must be among {','.join(FIGURE_FORMATS)}, got {args.formats!r}")
    if formats:
        _needs_plots("the comparison's figures (--formats '' writes none)")
    from .runfolder import RunFolder

    specs = args.inputs or [f"{BUILTIN_PREFIX}{name}" for name in ("ellipsoid", "blob", "torus")]
    files = [Path(spec) for spec in specs if not spec.startswith(BUILTIN_PREFIX)]
    with RunFolder(args.out, overwrite=args.overwrite, command="compare", inputs=files) as folder:
        said = _compare_into(folder.path, args, budgets, formats, specs)
    print(said)  # once the folder is in place
    return 0


def _compare_into(folder: Path, args: argparse.Namespace, budgets: list[int], formats: list[str],
                  specs: list[str]) -> str:
    """The comparison of ``stochshape compare``, written into ``folder`` (moved to ``--out`` when it succeeds).

    Returns what the command prints when the folder is in place.
    """
    from .compare import compare_reconstruction
    from .compare.report import describe_outputs, write_results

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
        progress=not getattr(args, "quiet", False) and sys.stderr.isatty(),
    )
    paths = write_results(result, folder, formats=formats)
    return (f"{len(result.rows)} measurements, {len(result.skipped)} skips (reasons in skipped.csv and summary.md)\n"
            f"wrote {describe_outputs(paths)} to {args.out}")


def _reconstruct(args: argparse.Namespace) -> int:
    from .tree_commands import reconstruct_command

    if not args.no_render:  # the picture options, before any work
        from .render.redraw import PictureOptions

        _needs_plots("the figure of the tree (--no-render draws none)")
        PictureOptions(view=args.view, up=args.up, size=args.size).check()
    return reconstruct_command(args)


COMMANDS = {"plugins": _plugins, "simulate": _simulate, "compare": _compare, "export": _export, "fit": _fit,
            "reconstruct": _reconstruct, "render": _render}


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Print a warning as one line, without Python's echo of the source line."""
    label = "" if issubclass(category, StochShapeWarning) else f"{category.__name__}: "
    print(f"stochshape: warning: {label}{message}", file=sys.stderr if file is None else file)


class Stopped(BaseException):
    """A signal that ends the command: the run's files are removed on the way out.

    Not a ``KeyboardInterrupt``, so that neither library code catching those nor the
    interpreter's handling of an interrupted program changes how the command ends.
    """

    status = INTERRUPTED
    message = "interrupted"


class Terminated(Stopped):
    """SIGTERM."""

    status = TERMINATED
    message = "terminated"


def _stop(signum: int, frame: object) -> None:
    raise interrupts.request(Terminated() if signum == signal.SIGTERM else Stopped())


def _handle_signals() -> None:
    """Ctrl-C and SIGTERM become :class:`Stopped`, so a run cleans up (whatever the parent left ignored)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _stop)
        signal.signal(signal.SIGTERM, _stop)


def _restore_signals() -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = getattr(args, "debug", False)
    _handle_signals()
    shown = warnings.showwarning
    warnings.showwarning = _show_warning
    if getattr(args, "allow_code", False):
        policy: Any = allow_code(True)
    else:
        policy = allow_code(getattr(args, "trust_module", []))
    try:
        with policy:
            return COMMANDS[args.command](args)
    except BrokenPipeError:  # output piped into a program that stopped reading
        sys.stderr.close()
        return 0
    except (Stopped, KeyboardInterrupt) as exc:
        if debug:
            raise
        print(f"stochshape: {getattr(exc, 'message', 'interrupted')}", file=sys.stderr)
        return getattr(exc, "status", INTERRUPTED)
    except (StochShapeError, OSError) as exc:
        if debug:
            raise
        print(f"stochshape: error: {exc}", file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = shown
        _restore_signals()
        interrupts.clear()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
