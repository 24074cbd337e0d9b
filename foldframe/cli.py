"""The ``foldframe`` command line.

Every user mistake ends in one line on stderr, ``foldframe: error: ...``, and
exit status 2; no traceback.  Results already written are kept.  ``foldframe --traceback
COMMAND ...`` re-raises the error with its traceback instead (and, for a plugin that failed
to load, prints the traceback of its import first): for plugin authors debugging.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import json
import sys
import warnings
from pathlib import Path

from foldframe.errors import FoldframeError

EXPORT_FORMATS = ("gifti", "shape", "paraview")


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    show = warnings.showwarning
    warnings.showwarning = functools.partial(_one_line_warning, show)
    try:
        with _dask_threads():
            return int(args.func(args) or 0)
    except FoldframeError as exc:
        if args.traceback:
            _print_broken_plugin_tracebacks(str(exc))
            raise
        print(f"foldframe: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", 2)
        print(f"foldframe: {exc}" if getattr(exc, "signum", None) else
              "foldframe: interrupted; committed snapshots are kept (continue with --resume)", file=sys.stderr)
        return 128 + signum
    finally:
        warnings.showwarning = show


def _dask_threads():
    """dask's default threads scheduler, given as the function: a name would make dask import distributed
    (0.7 s) whenever results are read.  Nothing without dask (an optional dependency)."""
    try:
        import dask.config
        import dask.threaded
    except ImportError:
        return contextlib.nullcontext()
    return dask.config.set(scheduler=dask.threaded.get)


def _one_line_warning(show, message, category, filename, lineno, file=None, line=None) -> None:
    """A StoreWarning or a PluginDeprecationWarning as one line, ``foldframe: warning: ...``; any
    other warning as Python shows it."""
    from foldframe.errors import PluginDeprecationWarning, StoreWarning

    if issubclass(category, (StoreWarning, PluginDeprecationWarning)):
        print(f"foldframe: warning: {message}", file=sys.stderr)
    else:
        show(message, category, filename, lineno, file, line)


def _print_broken_plugin_tracebacks(message: str) -> None:
    """Print the import traceback of every broken plugin the error ``message`` names (``'NAME'``)."""
    from foldframe.core.registry import discover

    registry = discover()
    for name, text in registry.tracebacks.items():
        if f"'{name}'" in message:
            print(f"plugin '{name}' failed to load:\n{text}", file=sys.stderr)


def _parser() -> argparse.ArgumentParser:
    """The ``foldframe`` parser: the global flags, then each command's arguments (one function each)."""
    p = argparse.ArgumentParser(prog="foldframe", description="Cortical folding experiments (Nie et al. 2010).")
    p.add_argument("--traceback", action="store_true",
                   help="on an error, show its full traceback (and a broken plugin's) instead of one line")
    sub = p.add_subparsers(title="commands")
    for add_arguments in (_run_arguments, _plugins_arguments, _new_plugin_arguments, _scene_arguments,
                          _bench_arguments, _check_arguments, _compare_arguments, _export_arguments,
                          _view_arguments, _animate_arguments, _schema_arguments):
        add_arguments(sub)
    from foldframe.experiments.fit_cli import add_fit_arguments  # `foldframe fit`: its own module

    add_fit_arguments(sub)
    return p


def _run_arguments(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="run an experiment spec (TOML)")
    run.add_argument("spec", type=Path)
    run.add_argument("--out", type=Path, help="result store (default: results/<spec file stem>.zarr); "
                     "for a spec with a sweep, the folder of its stores (default: results/<spec file stem>/)")
    run.add_argument("--resume", action="store_true", help="continue an unfinished run of this spec in --out "
                     "from its last committed snapshot (a sweep always skips complete runs and continues "
                     "unfinished ones)")
    run.add_argument("--overwrite", action="store_true", help="replace what --out holds (a result of another "
                     "spec, or an unfinished one) instead of refusing; a sweep reruns every run")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument("--workers", type=int, default=None, metavar="N",
                     help="sweep: local processes, one run each (default: one per core)")
    run.add_argument("--threads", type=int, default=None, metavar="N",
                     help="numba threads of the run, 1 to the cores available (default: every core; a sweep: "
                     "the cores shared out among its local workers, one each when every core has one)")
    run.add_argument("--scheduler", default=None, metavar="ADDR",
                     help="sweep: run on the Dask distributed scheduler at ADDR (tcp://host:8786)")
    run.add_argument("--check", action="store_true", help="only check the spec (plugins, parameters, "
                     "integrator, scene regions, every run of the sweep, the claims against the runs) and every "
                     "run's start as the run builds it (surface, units, mask, self-intersection, stable dt), and "
                     "print 'SPEC: ok (N runs)'; nothing runs")
    run.add_argument("--no-view", action="store_true", help="do not write the results page (view.html)")
    run.set_defaults(func=_cmd_run)


def _plugins_arguments(sub: argparse._SubParsersAction) -> None:
    plugins = sub.add_parser("plugins", help="list the plugins found, with their parameters")
    plugins.add_argument("--traceback", dest="plugin_tracebacks", action="store_true",
                         help="show the full traceback of each plugin that failed to load")
    plugins.set_defaults(func=_cmd_plugins)


def _new_plugin_arguments(sub: argparse._SubParsersAction) -> None:
    new_plugin = sub.add_parser("new-plugin", help="write a working force-plugin package (with tests) to start from")
    new_plugin.add_argument("name", help="the plugin's name in specs, e.g. 'pressure' or 'radial-glia'")
    new_plugin.add_argument("--out", type=Path, default=None,
                            help="folder to write the package to (default: ./foldframe-NAME); must be new or empty")
    new_plugin.set_defaults(func=_cmd_new_plugin)


def _scene_arguments(sub: argparse._SubParsersAction) -> None:
    from foldframe.experiments.scene_from_surface import add_arguments

    scene = sub.add_parser("scene", help="write a built-in scene as GIFTI + NIfTI (from-surface SURFACE: your own)")
    scene.add_argument("name", help="a built-in scene (fetal22, ...) or from-surface")
    scene.add_argument("--out", type=Path, required=True)
    scene.add_argument("--subdivisions", type=int, default=None, help="icosphere subdivisions (5: 10,242 vertices)")
    add_arguments(scene)
    scene.set_defaults(func=_cmd_scene)


def _bench_arguments(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser("bench", help="time a step of the paper's model on the default scene")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--steps", type=int, default=400)
    bench.add_argument("--subdivisions", type=int, default=None,
                       help="icosphere subdivisions of the scene (default 5; with --stability: each case's own)")
    bench.add_argument("--stream-mb", type=int, default=256, metavar="MB",
                       help="size of each array of the bandwidth measurement behind the floor (MiB)")
    bench.add_argument("--no-continuum", action="store_true", help="leave the continuum model's row out")
    bench.add_argument("--vertex-order", choices=("as-built", "rcm"), default="as-built",
                       help="the default scene's vertex order for every row (rcm: a locality order)")
    bench.add_argument("--scaling", action="store_true",
                       help="also time 2.5k / 10k / 40k / 160k vertices (a few minutes)")
    bench.add_argument("--precision", action="store_true",
                       help="the work-precision study instead: wall time against error per integrator and dt")
    bench.add_argument("--plot", type=Path, help="with --precision: write the work-precision plot here (PNG)")
    bench.add_argument("--run", action="store_true",
                       help="also one whole paper run and one continuum run (4,000 steps each, about 10 and "
                            "15 s at 10k vertices): mean ms/step and where it goes, refreshes and skull "
                            "contact included")
    bench.add_argument("--scope", action="store_true",
                       help="what an idle or unnamed component costs, and self-intersection work against the "
                       "part of the surface near itself (about a minute)")
    bench.add_argument("--mesh", action="store_true",
                       help="the error against the mesh instead: the paper run on 2.5k / 10k / 41k vertices "
                       "and the explicit reference on 164k (about half an hour)")
    bench.add_argument("--stability", action="store_true",
                       help="the stability map instead: hard cases run to the end or refused, with their messages")
    bench.add_argument("--t-end", type=float, default=None, metavar="T",
                       help="with --stability or --mesh: run to model time T (default: each case's own; "
                       "200 for --mesh)")
    bench.add_argument("--volume", action="store_true",
                       help="the volumetric model instead: the BrainGrowth preset against a hand-written numba step "
                       "on a ball (--tets)")
    bench.add_argument("--tets", type=int, default=35_000, help="with --volume: about this many tets")
    bench.set_defaults(func=_cmd_bench)


def _check_arguments(sub: argparse._SubParsersAction) -> None:
    check = sub.add_parser("check", help="report self-intersections and vertices inside the mask")
    check.add_argument("path", type=Path, help="a surface file or a result store")
    check.add_argument("--mask", type=Path, help="NIfTI mask to test vertices against")
    check.set_defaults(func=_cmd_check)


def _compare_arguments(sub: argparse._SubParsersAction) -> None:
    compare = sub.add_parser("compare", help="table of final measures and the paper's figures for several runs")
    compare.add_argument("results", type=Path, nargs="+", help="result stores (*.zarr) or sweep folders")
    compare.add_argument("--out", type=Path, default=Path("comparison"), help="folder for the figures and CSV")
    compare.set_defaults(func=_cmd_compare)


def _export_arguments(sub: argparse._SubParsersAction) -> None:
    export = sub.add_parser("export", help="write snapshots of a result as GIFTI (with shape files) and a "
                            "ParaView time series")
    export.add_argument("result", type=Path)
    export.add_argument("--out", type=Path, required=True)
    export.add_argument("--times", type=float, nargs="*", help="model times (default: every snapshot)")
    export.add_argument("--formats", nargs="+", choices=EXPORT_FORMATS, default=list(EXPORT_FORMATS),
                        help="gifti: surface + curvature per snapshot; shape: per-vertex variables as .shape.gii; "
                        "paraview: .vtu per snapshot and a .pvd (default: all)")
    export.set_defaults(func=_cmd_export)


def _view_arguments(sub: argparse._SubParsersAction) -> None:
    view = sub.add_parser("view", help="write the results page: surfaces in time in the browser (one HTML file)")
    view.add_argument("results", type=Path, nargs="+", help="a sweep folder, a fit's folder, or result stores (*.zarr)")
    view.add_argument("--out", type=Path, help="the page (default: <sweep>/view.html or <store>.html)")
    view.add_argument("--open", action="store_true", help="open the page in the web browser")
    view.add_argument("--max-vertices", type=int, default=None, metavar="N",
                      help="decimate meshes above N vertices for viewing (default 40000)")
    view.set_defaults(func=_cmd_view)


def _animate_arguments(sub: argparse._SubParsersAction) -> None:
    animate = sub.add_parser("animate", help="write an animation (GIF or MP4) of runs side by side")
    animate.add_argument("results", type=Path, nargs="+", help="a sweep folder, or result stores (*.zarr)")
    animate.add_argument("--out", type=Path, required=True, help="FILE.gif or FILE.mp4")
    animate.add_argument("--fps", type=float, default=4.0, help="snapshots per second (default 4)")
    animate.add_argument("--view", default="sagittal", help="sagittal, sagittal-right, axial or coronal")
    animate.add_argument("--no-progress", action="store_true", help="no progress bar")
    animate.set_defaults(func=_cmd_animate)


def _schema_arguments(sub: argparse._SubParsersAction) -> None:
    schema = sub.add_parser("schema", help="print the JSON Schema of experiment specs, with every installed "
                            "plugin's parameters (units, descriptions, defaults)")
    schema.set_defaults(func=_cmd_schema)


def _cmd_run(args: argparse.Namespace) -> int:
    from foldframe.core.threads import resolve_threads
    from foldframe.experiments.launch import run_plan
    from foldframe.experiments.spec_loader import load_plan

    resolve_threads(args.threads)
    plan = load_plan(args.spec)
    if args.check:
        from foldframe.experiments.start_checks import check_starts

        notes, n = check_starts(plan), len(plan.runs)
        print(f"{args.spec}: ok ({n} run{'s' if n != 1 else ''})", *(f"  {note}" for note in notes), sep="\n")
        return 0
    out = args.out or plan.default_out()
    if plan.is_sweep:
        result = run_plan(plan, out, workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress,
                          overwrite=args.overwrite, threads=args.threads)
        return _report_sweep(plan, result, view=not args.no_view)
    result = run_plan(plan, out, progress=not args.no_progress, resume=args.resume, overwrite=args.overwrite,
                      threads=args.threads)
    if result.note == "already complete":
        print(f"{out}: already complete with this spec; nothing to do (rerun it with --overwrite to start again)")
    _print_run_summary(result.path)
    if not args.no_view:
        _write_page([result.path], result.path.with_suffix(".html"))
    return 0


def _report_sweep(plan, result, view: bool) -> int:
    """Print what a sweep did and its claims' verdicts; write its results page (``view``)."""
    from foldframe.experiments.hypothesis import report, verdicts

    n_done = sum(r.status == "complete" for r in result.runs)
    elsewhere = f", {len(result.elsewhere)} running elsewhere" if result.elsewhere else ""
    print(f"{result.out_dir}: {n_done} of {len(result.runs)} runs complete{elsewhere} in "
          f"{result.wall_time_s:.1f} s; open them with foldframe.open_runs('{result.out_dir}')")
    text, claims = report(plan, result.out_dir)
    print(text)
    if view and len(result.failures) < len(result.runs):
        _write_page([result.out_dir], result.out_dir / "view.html", verdicts(claims))
    return 1 if result.failures else 0


def _write_page(results: list[Path], out: Path, claims: list[dict] | None = None,
                max_vertices: int | None = None) -> Path:
    """Write the results page of runs and print its path."""
    from foldframe.report.view import write_view

    ds, found = _open_results(results, with_claims=claims is None)
    kwargs = {} if max_vertices is None else {"max_vertices": max_vertices}
    page = write_view(ds, out, claims=found if claims is None else claims, **kwargs)
    print(f"results page: {page} ({page.stat().st_size / 1e6:.1f} MB); open it in a web browser")
    return page


def _open_results(paths: list[Path], with_claims: bool = True):
    """(Dataset, claims' verdicts) of a sweep folder, one store, or several stores / sweep folders."""
    import json as _json

    from foldframe.experiments.results import open_run, open_runs

    for path in paths:
        if not path.exists():
            raise FoldframeError(f"{path}: no such result store or sweep folder")
    if len(paths) == 1 and (paths[0] / "sweep.json").exists():
        from foldframe.experiments.hypothesis import sweep_verdicts

        claims = []
        if with_claims:
            try:
                claims = sweep_verdicts(paths[0])
            except FoldframeError as exc:  # the runs are still worth seeing
                print(f"foldframe: note: the claims are not shown: {exc}", file=sys.stderr)
        return open_runs(paths[0], dask=False), claims  # the page reads every value: no task graphs
    if len(paths) == 1:
        return open_run(paths[0], dask=False), []
    stores = []
    for path in paths:
        if (path / "sweep.json").exists():
            index = _json.loads((path / "sweep.json").read_text())
            stores.extend(path / r["store"] for r in index["runs"] if r.get("status") == "complete")
        else:
            stores.append(path)
    return open_runs(stores, dask=False), []


def _print_run_summary(path: Path) -> None:
    from foldframe.experiments.results import open_run

    ds = open_run(path, dask=False)
    a0, a1 = float(ds.area[0]), float(ds.area[-1])
    print(f"{path}: {ds.attrs.get('status')}, {ds.sizes['time']} snapshots, t = 0..{float(ds.time[-1]):g}, "
          f"{ds.sizes['vertex']} vertices, wall time {float(ds.attrs.get('wall_time_s', 0)):.1f} s")
    print(f"  area {a0:.0f} -> {a1:.0f} mm^2 (x{a1 / a0:.3f}); gyrification index "
          f"{float(ds.gyrification_index[0]):.3f} -> {float(ds.gyrification_index[-1]):.3f}; "
          f"mean |K| {float(ds.mean_abs_gaussian_curvature[0]):.4f} -> "
          f"{float(ds.mean_abs_gaussian_curvature[-1]):.4f} 1/mm^2")
    print(f"  open it with: xarray.open_zarr('{path}')")


def _cmd_plugins(args: argparse.Namespace) -> int:
    from foldframe.core.hookspecs import API_CHANGES, API_VERSION
    from foldframe.core.plugin_api import param_units
    from foldframe.core.registry import discover
    from foldframe.errors import PluginDeprecationWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PluginDeprecationWarning)  # listed below, with the plugins
        registry = discover()
    print(f"plugin API {API_VERSION}; changed from API {API_VERSION - 1}:")
    for change in API_CHANGES:
        print(f"    {change}")
    for info in registry.all():
        cls = info.cls
        print(f"{info.kind} {cls.name}  ({info.distribution} {info.version})")
        doc = (cls.__doc__ or "").strip().splitlines()
        if doc:
            print(f"    {doc[0]}")
        for name, field in cls.Params.model_fields.items():
            units = param_units(cls.Params, name)
            default = field.get_default(call_default_factory=True)
            print(f"    {name} = {default!r}" + (f" [{units}]" if units else "")
                  + (f"  {field.description}" if field.description else ""))
        for line in _declaration_lines(cls):
            print(f"    {line}")
    for message in registry.deprecations:
        print(f"deprecated: {message}")
    for name, reason in registry.broken.items():
        print(f"broken {name}: {reason}")
        if args.plugin_tracebacks or args.traceback:
            print("    " + registry.tracebacks.get(name, "(no traceback kept)\n").rstrip("\n").replace("\n", "\n    "))
    return 0


def _declaration_lines(cls: type) -> list[str]:
    """What ``foldframe plugins`` says of a plugin's declarations, or an integrator's step."""
    if cls.kind == "integrator":
        try:
            integrator = cls.from_params(cls.Params())
        except Exception:  # an integrator that cannot be built with its defaults: say nothing of its step
            return []
        return [f"one step: {integrator.step_description()}"]
    lines = []
    for label in ("reads", "writes", "runs_after"):
        names = getattr(cls, label, ())
        if names:
            lines.append(f"{label.replace('_', ' ')}: {', '.join(names)}")
    for label in ("provides", "reports"):
        for name, var in getattr(cls, label, {}).items():
            lines.append(f"{label[:-1]}s {name}({', '.join(var.dims)})" + (f" [{var.units}]" if var.units else ""))
    return lines


def _cmd_new_plugin(args: argparse.Namespace) -> int:
    from foldframe.scaffold import write_force_plugin

    paths = write_force_plugin(args.name, args.out)
    root = paths[0].parent
    for path in paths:
        print(f"wrote {path}")
    print(f"next: python -m pip install -e {root} && foldframe plugins && python -m pytest {root}")
    return 0


def _cmd_scene(args: argparse.Namespace) -> int:
    from foldframe.io.scene_files import write_scene
    from foldframe.io.scenes import builtin_scene

    if args.name == "from-surface" or args.surface is not None:
        from foldframe.experiments.scene_from_surface import run_from_surface

        return run_from_surface(args)
    params = {} if args.subdivisions is None else {"subdivisions": args.subdivisions}
    scene = builtin_scene(args.name, **params)
    paths = write_scene(scene, args.out)
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    for flag, study in (("stability", _bench_stability), ("scope", _bench_scope), ("mesh", _bench_mesh),
                        ("precision", _bench_precision), ("volume", _bench_volume)):
        if getattr(args, flag):
            print(study(args))
            return 0
    _bench_speed(args)
    return 0


def _bench_stability(args: argparse.Namespace) -> str:
    from foldframe.studies import stability_map
    done = []

    def progress(row: dict) -> None:
        done.append(row)
        print(f"[{len(done)}/{len(stability_map.DEFAULT_CASES)}] {row['case']}: {row['outcome']} "
              f"in {row['wall_s']:.1f} s", file=sys.stderr, flush=True)

    rows = stability_map.run_stability_map(subdivisions=args.subdivisions, t_end=args.t_end, on_row=progress)
    return json.dumps(rows) if args.json else stability_map.format_stability_map(rows)


def _bench_volume(args: argparse.Namespace) -> str:
    from foldframe.studies.volume_bench import format_volume_bench, run_volume_bench

    result = run_volume_bench(n_tets=args.tets, n_steps=min(args.steps, 200))
    return json.dumps(result) if args.json else format_volume_bench(result)


def _bench_scope(args: argparse.Namespace) -> str:
    from foldframe.studies.scope import format_scope_bench, run_scope_bench

    result = run_scope_bench()
    return json.dumps(result) if args.json else format_scope_bench(result)


def _bench_mesh(args: argparse.Namespace) -> str:
    from foldframe.studies.mesh_convergence import format_mesh_study, mesh_study

    study = mesh_study() if args.t_end is None else mesh_study(t_end=args.t_end)
    return json.dumps(study) if args.json else format_mesh_study(study)


def _bench_subdivisions(args: argparse.Namespace) -> int:
    return 5 if args.subdivisions is None else args.subdivisions


def _bench_precision(args: argparse.Namespace) -> str:
    from foldframe.studies.precision import format_precision, plot_precision, precision_study

    study = precision_study(subdivisions=_bench_subdivisions(args))
    if args.plot:
        plot_precision(study, args.plot)
    return json.dumps(study) if args.json else format_precision(study)


def _bench_speed(args: argparse.Namespace) -> None:
    """The default table, with ``--scaling`` and ``--run`` added to it."""
    from foldframe.studies.speed_table import format_bench, run_bench, run_scaling
    from foldframe.studies.whole_run import format_whole_run, run_whole_run

    subdivisions = _bench_subdivisions(args)
    result = run_bench(n_steps=args.steps, subdivisions=subdivisions, stream_bytes=args.stream_mb * 2**20,
                       continuum=not args.no_continuum, vertex_order=args.vertex_order)
    if args.scaling:
        result["scaling"] = run_scaling()
    if args.run:
        result["whole_run"] = run_whole_run(subdivisions)
        if not args.no_continuum:
            result["whole_continuum_run"] = run_whole_run(subdivisions, model="continuum")
    if args.json:
        print(json.dumps(result))
        return
    print(format_bench(result))
    for key in ("whole_run", "whole_continuum_run"):
        if key in result:
            print(format_whole_run(result[key]))


def _cmd_check(args: argparse.Namespace) -> int:
    from foldframe.experiments.audit import check_path

    report = check_path(args.path, args.mask)
    print(report.summary())
    return 0 if report.clean else 1


def _cmd_compare(args: argparse.Namespace) -> int:
    from foldframe.experiments.claims import RunRecord
    from foldframe.report.compare import write_comparison
    from foldframe.experiments.hypothesis import load_records, summary_table
    from foldframe.experiments.results import open_run

    sourced = []  # (folder or store the run came from, run)
    for path in args.results:
        if (path / "sweep.json").exists():
            sourced.extend((path.name, r) for r in load_records(path))
        elif path.exists():
            sourced.append((path.parent.name, RunRecord(path.stem, {}, open_run(path))))
        else:
            raise FoldframeError(f"{path}: no such result store or sweep folder")
    names = [r.name for _, r in sourced]
    if len(set(names)) != len(names):  # the same run name from two places: prefix where it came from
        sourced = [(src, RunRecord(f"{src}/{r.name}", r.coords, r.dataset)) for src, r in sourced]
    records = [r for _, r in sourced]
    print(summary_table(records))
    coords = {r.name: r.coords for r in records} if any(r.coords for r in records) else None
    paths = write_comparison({r.name: r.dataset for r in records}, args.out, coords=coords)
    for path in paths:
        print(f"wrote {path}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from foldframe.report.export import export_gifti, export_paraview, export_shapes
    from foldframe.experiments.results import open_run

    ds = open_run(args.result, dask=False)
    written: list[Path] = []
    if "gifti" in args.formats:
        written += export_gifti(ds, args.out, times=args.times)
    if "shape" in args.formats:
        written += export_shapes(ds, args.out, times=args.times)
    if "paraview" in args.formats:
        written.append(export_paraview(ds, args.out / "paraview", times=args.times))
    for path in written:
        print(f"wrote {path}")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    first = args.results[0]
    if len(args.results) == 1 and (first / "fit.json").exists():  # a fit's folder: its page
        from foldframe.experiments.fit_cli import view_fit

        return view_fit(first, args.out, args.open)
    default = first / "view.html" if len(args.results) == 1 and (first / "sweep.json").exists() else (
        first.with_suffix(".html") if len(args.results) == 1 else Path("view.html"))
    page = _write_page(args.results, args.out or default, max_vertices=args.max_vertices)
    if args.open:
        from foldframe.report.view import open_page

        open_page(page)
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from foldframe.report.animate import animate

    ds, _ = _open_results(args.results)
    path = animate(ds, args.out, fps=args.fps, view=args.view, progress=not args.no_progress)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from foldframe.core.registry import discover
    from foldframe.experiments.spec_schema import spec_json_schema

    print(json.dumps(spec_json_schema(discover()), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
