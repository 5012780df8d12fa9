"""What the commands ``simulate``, ``export`` and ``fit`` do, once :mod:`stochshape.cli` has read their options.

``simulate`` checks its output folder first (:class:`~stochshape.runfolder.RunFolder`),
then builds the simulator, loads and maps the mesh, checks the memory and disk the run
needs, streams the paths into the run's Zarr arrays (or summaries) in bounded memory
(:mod:`stochshape.ensemble`), writes the config with its run record, the map's quality
report and the pictures, and moves the folder into place whole.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from . import progress as status
from .atomic import save_npz
from .config import shape_record
from .ensemble import estimate_disk, run_paths
from .errors import FoldedMapError, StochShapeError
from .meshio import load_shape
from .progress import bar as _bar
from .progress import wanted as _progress
from .record import check_record
from .registry import Registry
from .resources import optional_package, require_disk
from .runfolder import RunFolder
from .simulator import Simulator, fold_remedy, run_arguments
from .store import ARRAYS, SUMMARY, load

__all__ = ["simulate_command", "export_command", "fit_command"]

#: Frames in the rendered GIF, at most.
GIF_FRAMES = 60
#: The index of a folder of meshes: ``frame,time,file`` lines (what ``stochshape export`` writes).
FRAMES = "frames.csv"


@contextlib.contextmanager
def _cluster(args: argparse.Namespace) -> Iterator[Any]:
    """A Dask client for ``--workers`` or ``--scheduler``, or ``None``."""
    if not (args.workers or args.scheduler):
        yield None
        return
    import logging

    optional_package("distributed", "cluster", "--workers and --scheduler (a Dask cluster)")
    from distributed import Client, LocalCluster
    if args.scheduler:
        client = _connect(Client, args.scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(
        n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


#: Seconds a ``--scheduler`` has to answer before the run is refused.
CONNECT_TIMEOUT = 5.0


def _connect(client_type: Any, address: str) -> Any:
    """A Dask client of the scheduler at ``address``, or one line saying why there is none (within a few seconds)."""
    from distributed.comm import parse_address

    try:
        parse_address(address if "://" in address else f"tcp://{address}")
        host_port = address.split("://", 1)[-1]
        if address.startswith(("tcp://", "tls://")) or "://" not in address:
            _, sep, port = host_port.rpartition(":")
            if not sep or not port.isdigit():
                raise ValueError("no port")
    except (ValueError, TypeError) as exc:
        raise StochShapeError(
            f"--scheduler {address!r} is not a Dask scheduler address ({exc}); give HOST:PORT or tcp://HOST:PORT"
        ) from None
    try:
        return client_type(address, timeout=CONNECT_TIMEOUT)
    except Exception as exc:  # refused, timed out, or something that is not a scheduler answered
        if isinstance(exc, StochShapeError):
            raise
        raise StochShapeError(
            f"no Dask scheduler answered at --scheduler {address!r} within {CONNECT_TIMEOUT:g} s "
            f"({type(exc).__name__}); check the address and that the scheduler runs"
        ) from None


def simulate_command(config: dict[str, Any], args: argparse.Namespace) -> int:
    """Run ``stochshape simulate`` with a merged config; returns the exit status."""
    started = time.perf_counter()
    with (RunFolder(args.out, overwrite=args.overwrite, command="simulate", inputs=_inputs(config, args)) as folder,
          _cluster(args) as client,  # an unreachable scheduler is refused before the mesh is loaded
          status.reporting(_progress(args))):
        registry = Registry()
        sim = Simulator.from_config(config, registry)
        run = config["run"]
        status.stage(f"loading {run['shape']}")
        mesh = load_shape(run["shape"], repair=run.get("repair", False))
        for change in mesh.repairs:
            print(f"repaired {mesh.source}: {change}", file=sys.stderr)
        if "record" in config:
            check_record(config["record"], mesh)
        options = run_arguments(run)
        n_paths, first = options.pop("n_paths", None), options.pop("first_path", 0)
        status.stage(f"mapping {mesh.n_vertices} vertices to the sphere ({sim.parameterisation.name}), then the basis")
        prepared = sim.prepare(mesh, n_paths=n_paths, hold_basis=False, **options)
        _check_noise(sim, prepared)
        status.stage("simulating")
        P = 1 if n_paths is None else n_paths
        require_disk(
            estimate_disk(prepared, P, args.summary_only), folder.path,
            f"writing {P} path(s) of {len(prepared.times)} frames of {mesh.n_vertices} vertices",
            "free some space, choose another --out, take fewer paths or frames, or keep --summary-only",
        )
        store = None
        if not args.summary_only:
            prepared.create_store(folder.path, n_paths=n_paths, first_path=first)
            store = folder.path / ARRAYS
        summary = run_paths(
            prepared, n_paths=n_paths, first_path=first, store=store,
            summary_only=args.summary_only, memory=args.memory, client=client, progress=_progress(args),
        )
        record_config = dict(prepared.config)
        record_config["run"] = {"shape": shape_record(run["shape"]), **prepared.config["run"]}
        if first:
            record_config["run"]["first_path"] = first
        if run.get("repair"):
            record_config["run"]["repair"] = True
        status.stage("writing the run record")
        written = prepared.describe(folder.path, record_config, registry)
        if summary is not None:
            save_npz(folder.path / SUMMARY, **summary.arrays(mesh.vertices), times=prepared.times, faces=mesh.faces)
            written.append(SUMMARY)
            if not args.no_render:
                written += _render(load(folder.path), folder.path, args, n_paths)
        else:
            written.append(ARRAYS)
            if not args.no_render:
                written += _render(load(folder.path), folder.path, args, n_paths)
            if args.export:
                from .export import export_run

                bar = _bar(len(prepared.times), "exporting", _progress(args))
                export_run(load(folder.path), folder.path / f"meshes-{args.export}", args.export,
                           path=None if n_paths is None else 0, progress=bar.update)
                bar.close()
                written.append(f"meshes-{args.export}/")
    elapsed = time.perf_counter() - started
    c = record_config
    print(
        f"simulated {c['run']['shape']}: {mesh.n_vertices} vertices, {sim.basis.size} coefficients "
        f"({c['basis']['name']}), {c['process']['name']} with {c['covariance']['name']} covariance, "
        f"{len(prepared.times) - 1} steps to t = {prepared.times[-1]:g}"
        + ("" if n_paths is None else f", {n_paths} paths" + (f" from path {first}" if first else ""))
        + f", in {elapsed:.2f} s"
    )
    print(f"map ({c['parameterisation']['name']}): {prepared.map.quality.summary()}")
    print(f"wrote {', '.join(written)} to {args.out}")
    return 0


def _check_noise(sim: Simulator, prepared: Any) -> None:
    """Refuse, before simulating, noise whose paths would leave the coordinates a mesh may have.

    Six standard deviations of the noise at the last time (in the shape's units, times its
    size) must stay within :data:`~stochshape.validation.MAX_COORDINATE`, beyond which the
    frames' areas and volumes overflow.
    """
    from .validation import MAX_COORDINATE

    span = float(prepared.times[-1] - prepared.times[0])
    with np.errstate(over="ignore", invalid="ignore"):
        spread = 6.0 * np.sqrt(np.sum(np.asarray(sim.eigenvalues, dtype=np.float64)) * max(span, span**2))
        reach = spread * float(prepared.frame.scale)
    if not np.isfinite(reach) or reach > MAX_COORDINATE:
        raise StochShapeError(
            f"the noise of {sim.covariance.describe()} reaches {reach:.3g} in size by t = {prepared.times[-1]:g}, "
            f"beyond the {MAX_COORDINATE:g} a mesh's coordinates may reach; lower covariance.scale"
        )


def _inputs(config: dict[str, Any], args: argparse.Namespace) -> list[Path]:
    """The files a run reads: its config file, its mesh file, and the files its components name (a bridge's target)."""
    from .component import KINDS
    from .meshio import BUILTIN_PREFIX

    found = [Path(args.config)] if getattr(args, "config", None) else []
    for table in (config.get("run", {}), *(config.get(kind, {}) for kind in KINDS)):
        for key, value in table.items():
            if key != "name" and isinstance(value, str) and value and not value.startswith(BUILTIN_PREFIX):
                if Path(value).is_file():
                    found.append(Path(value))
    return found


def _render(run, folder: Path, args: argparse.Namespace, n_paths: int | None) -> list[str]:
    """The pictures of the run (:func:`stochshape.render.redraw.render_run`), the animation in half of ``--memory``."""
    from .render.redraw import PictureOptions, render_run

    return render_run(run, folder, PictureOptions.from_args(args), memory=args.memory, progress=_progress(args))


def export_command(args: argparse.Namespace) -> int:
    """Run ``stochshape export``."""
    from .export import export_run

    run = load(args.run)
    run.verify()  # every chunk present and whole, before any file is written
    _check_path(run, args.path)
    out = args.out if args.out is not None else args.run / f"meshes-{args.format}"
    with RunFolder(out, overwrite=args.overwrite, command="export", inputs=[args.run]) as folder:
        bar = _bar(len(run.times), "exporting", _progress(args))
        files = export_run(run, folder.path, args.format, path=args.path, progress=bar.update)
        bar.close()
    from .export import tree_nodes

    if tree_nodes(run) is not None:  # a run along a tree: one file per node, named as the node
        n = len(run.times)
        extra = " and ".join(f.name for f in files[n:])  # nodes.csv, and for VTK nodes.pvd
        print(f"wrote {n} files (the {n} nodes of the tree, {args.format}"
              + ("" if args.path is None else f", path {args.path}") + f") and {extra} to {out}")
        return 0
    print(f"wrote {len(files) - 1} files ({len(run.times)} frames, {args.format}) and frames.csv to {out}")
    return 0


def _check_path(run, path: int | None) -> None:
    """``--path`` of ``stochshape export``: one of the run's paths, said in the option's terms."""
    n = run.n_paths
    if n is None:
        if path not in (None, 0):
            raise StochShapeError(f"--path {path}: the run {str(run.folder)!r} has a single path; leave --path out")
    elif path is None:
        raise StochShapeError(f"the run {str(run.folder)!r} has {n} paths: say which with --path (0 to {n - 1})")
    elif not 0 <= path < n:
        raise StochShapeError(f"--path {path} does not exist: the run {str(run.folder)!r} has paths 0 to {n - 1}")


def fit_command(args: argparse.Namespace) -> int:
    """Run ``stochshape fit`` on a run folder, or on a folder of meshes listed in ``frames.csv``."""
    from .inference import compare_models, fit, write_report

    registry = Registry()
    inputs = [args.run] + ([args.config] if args.config else [])
    with (
        RunFolder(args.out, overwrite=args.overwrite, command="fit", inputs=inputs) as folder,
        status.reporting(_progress(args)),
    ):
        status.stage(f"reading {args.run}")
        data, times, basis, covariance = _fit_data(args, registry)
        status.stage(f"fitting {args.process} by maximum likelihood")
        result = fit(data, times, process=args.process, covariance=covariance, basis=basis, registry=registry)
        comparison = None
        if args.compare:
            status.stage("fitting brownian, ou and fbm to rank them")
            comparison = compare_models(data, times, covariance=covariance, basis=basis, registry=registry)
        write_report(result, folder.path, comparison=comparison, title=f"Fit of {args.process} to {args.run}")
    params = ", ".join(f"{k} = {v:.4g} +/- {result.stderr.get(k, float('nan')):.2g}" for k, v in result.params.items())
    print(f"fitted {args.process}: {params}; loglik {result.loglik:.2f}, AIC {result.aic:.2f}, BIC {result.bic:.2f}")
    if comparison is not None:
        print(_ranking(comparison))
    print(f"wrote fit.json, fit.md and a plot to {args.out}")
    return 0


def _ranking(comparison) -> str:
    """The models of a comparison ranked by AIC, one line each, with their BIC and the best of each marked."""
    return ranking(comparison.table(), comparison.best_bic)


def ranking(table: list[dict[str, Any]], best_bic: str) -> str:
    """Rows of a model comparison (``model``, ``aic``, ``delta_aic``, ``aic_weight``, ``bic``, ``delta_bic``) by AIC."""
    rows = sorted(table, key=lambda row: row["aic"])
    lines = [f"ranking by AIC (best BIC: {best_bic}):"]
    for rank, row in enumerate(rows, 1):
        lines.append(
            f"  {rank}. {row['model']:12s} AIC {row['aic']:.2f} (delta {row['delta_aic']:.2f}, weight "
            f"{row['aic_weight']:.3f}), BIC {row['bic']:.2f} (delta {row['delta_bic']:.2f})"
        )
    return "\n".join(lines)


def _fit_data(args: argparse.Namespace, registry: Registry):
    """``(coefficients, times, basis, covariance table)`` of what ``stochshape fit`` is given."""
    from .config import DEFAULT_CONFIG, load_config
    from .store import CONFIG

    folder = args.run
    if (folder / CONFIG).is_file():
        run = load(folder)
        basis = registry.from_config("basis", run.config["basis"]).bind(run.start, run.faces)  # a mesh's own basis
        try:
            data = np.asarray(run.coefficients[...])
        except StochShapeError:
            data = np.asarray(run.paths[...])  # the increments are what the likelihood needs
        return data, run.times, basis, run.config["covariance"]
    if not (folder / FRAMES).is_file():
        raise StochShapeError(
            f"{str(folder)!r} is neither a run folder ({CONFIG}) nor a folder of meshes listed in {FRAMES} "
            "(lines frame,time,file, as stochshape export writes)"
        )
    from .inference import encode_sequence
    from .meshio import load_mesh

    config = load_config(args.config) if args.config else load_config(DEFAULT_CONFIG)
    sim = Simulator.from_config(config, registry)
    times, meshes = [], []
    index = folder / FRAMES
    try:
        lines = index.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise StochShapeError(f"cannot read {str(index)!r} ({exc}); it must be UTF-8 lines frame,time,file") from None
    for number, line in enumerate(lines[1:], 2):
        if line.strip():
            parts = line.split(",", 2)
            fix = f"each line of {FRAMES} is frame,time,file (commas), as stochshape export writes"
            if len(parts) != 3:
                raise StochShapeError(f"line {number} of {str(index)!r} is {line!r}: {fix}")
            try:
                time_value = float(parts[1])
            except ValueError:
                raise StochShapeError(
                    f"line {number} of {str(index)!r} has the time {parts[1]!r}, not a number; {fix}"
                ) from None
            if not np.isfinite(time_value) or (times and time_value <= times[-1]):
                raise StochShapeError(
                    f"line {number} of {str(index)!r} has the time {parts[1]!r}: times must be finite and increasing"
                )
            times.append(time_value)
            meshes.append(load_mesh(folder / parts[2].strip()))
    if len(meshes) < 3:
        raise StochShapeError(f"{FRAMES} lists {len(meshes)} meshes; a fit needs at least 3 frames")
    faces = meshes[0].faces
    for mesh in meshes[1:]:
        if mesh.faces.shape != faces.shape or not np.array_equal(mesh.faces, faces):
            raise StochShapeError(
                f"the meshes of {str(folder)!r} do not share one connectivity ({mesh.source} has other faces); a "
                "sequence is fitted through one map of its first frame"
            )
    status.stage(f"encoding {len(meshes)} meshes ({sim.parameterisation.name} map)")
    sequence = encode_sequence(np.stack([m.vertices for m in meshes]), faces, np.array(times), simulator=sim)
    if sequence.map.folding is not None and not args.allow_folds:
        raise FoldedMapError(
            f"{sequence.map.folding}, so the frames cannot be encoded through it; "
            f"{fold_remedy(meshes[0])} (in --config), or accept the folds with --allow-folds"
        )
    return sequence.coefficients, sequence.times, sim.basis.bind(meshes[0].vertices, faces), config["covariance"]
