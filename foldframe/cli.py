"""The ``foldframe`` command line.

Every user mistake ends in one line on stderr, ``foldframe: error: ...``, and
exit status 2; no traceback.  Results already written are kept.
"""
from __future__ import annotations

import argparse
import functools
import json
import sys
import warnings
from pathlib import Path

from foldframe.errors import FoldframeError


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    show = warnings.showwarning
    warnings.showwarning = functools.partial(_one_line_warning, show)
    try:
        return int(args.func(args) or 0)
    except FoldframeError as exc:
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


def _one_line_warning(show, message, category, filename, lineno, file=None, line=None) -> None:
    """A StoreWarning as one line, ``foldframe: warning: ...``; any other warning as Python shows it."""
    from foldframe.errors import StoreWarning

    if issubclass(category, StoreWarning):
        print(f"foldframe: warning: {message}", file=sys.stderr)
    else:
        show(message, category, filename, lineno, file, line)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="foldframe", description="Cortical folding experiments (Nie et al. 2010).")
    sub = p.add_subparsers(title="commands")

    run = sub.add_parser("run", help="run an experiment spec (TOML)")
    run.add_argument("spec", type=Path)
    run.add_argument("--out", type=Path, help="result store (default: results/<spec name>.zarr); "
                     "for a spec with a sweep, the folder of its stores (default: results/<spec name>/)")
    run.add_argument("--resume", action="store_true", help="continue an unfinished run of this spec in --out "
                     "from its last committed snapshot (a sweep always skips complete runs and continues "
                     "unfinished ones)")
    run.add_argument("--overwrite", action="store_true", help="replace what --out holds (a result of another "
                     "spec, or an unfinished one) instead of refusing; a sweep reruns every run")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument("--workers", type=int, default=None, metavar="N",
                     help="sweep: local processes, one run each (default: one per core)")
    run.add_argument("--scheduler", default=None, metavar="ADDR",
                     help="sweep: run on the Dask distributed scheduler at ADDR (tcp://host:8786)")
    run.set_defaults(func=_cmd_run)

    plugins = sub.add_parser("plugins", help="list the plugins found, with their parameters")
    plugins.set_defaults(func=_cmd_plugins)

    scene = sub.add_parser("scene", help="write a built-in scene as GIFTI + NIfTI")
    scene.add_argument("name")
    scene.add_argument("--out", type=Path, required=True)
    scene.add_argument("--subdivisions", type=int, default=None, help="icosphere subdivisions (5: 10,242 vertices)")
    scene.set_defaults(func=_cmd_scene)

    bench = sub.add_parser("bench", help="time a step of the paper's model on the default scene")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--steps", type=int, default=400)
    bench.add_argument("--subdivisions", type=int, default=None,
                       help="icosphere subdivisions of the scene (default 5; with --stability: each case's own)")
    bench.add_argument("--scaling", action="store_true",
                       help="also time 2.5k / 10k / 40k / 160k vertices (a few minutes)")
    bench.add_argument("--precision", action="store_true",
                       help="the work-precision study instead: wall time against error per integrator and dt")
    bench.add_argument("--plot", type=Path, help="with --precision: write the work-precision plot here (PNG)")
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
    bench.set_defaults(func=_cmd_bench)

    check = sub.add_parser("check", help="report self-intersections and vertices inside the mask")
    check.add_argument("path", type=Path, help="a surface file or a result store")
    check.add_argument("--mask", type=Path, help="NIfTI mask to test vertices against")
    check.set_defaults(func=_cmd_check)

    compare = sub.add_parser("compare", help="table of final measures and the paper's figures for several runs")
    compare.add_argument("results", type=Path, nargs="+", help="result stores (*.zarr) or sweep folders")
    compare.add_argument("--out", type=Path, default=Path("comparison"), help="folder for the figures and CSV")
    compare.set_defaults(func=_cmd_compare)

    export = sub.add_parser("export", help="write snapshots of a result as GIFTI, with mean curvature")
    export.add_argument("result", type=Path)
    export.add_argument("--out", type=Path, required=True)
    export.add_argument("--times", type=float, nargs="*", help="model times (default: every snapshot)")
    export.set_defaults(func=_cmd_export)

    schema = sub.add_parser("schema", help="print the JSON Schema of experiment specs")
    schema.set_defaults(func=_cmd_schema)
    return p


def _cmd_run(args: argparse.Namespace) -> int:
    from foldframe.experiments.experiment import run_experiment
    from foldframe.experiments.spec import load_spec

    spec = load_spec(args.spec)
    if spec.sweep is not None:
        from foldframe.experiments.sweep_runner import run_sweep

        result = run_sweep(spec, args.out or Path("results") / args.spec.stem, workers=args.workers,
                           scheduler=args.scheduler, progress=not args.no_progress, base_dir=args.spec.parent,
                           overwrite=args.overwrite)
        n_done = sum(r.status == "complete" for r in result.runs)
        elsewhere = f", {len(result.elsewhere)} running elsewhere" if result.elsewhere else ""
        print(f"{result.out_dir}: {n_done} of {len(result.runs)} runs complete{elsewhere} in "
              f"{result.wall_time_s:.1f} s; open them with foldframe.experiments.results.open_runs('{result.out_dir}')")
        from foldframe.experiments.hypothesis import report

        text, _ = report(spec, result.out_dir, base_dir=args.spec.parent)
        print(text)
        return 1 if result.failures else 0
    out = args.out or Path("results") / f"{args.spec.stem}.zarr"
    out.parent.mkdir(parents=True, exist_ok=True)
    result = run_experiment(spec, out, progress=not args.no_progress, resume=args.resume,
                            overwrite=args.overwrite, base_dir=args.spec.parent)
    if result.note == "already complete":
        print(f"{out}: already complete with this spec; nothing to do (rerun it with --overwrite to start again)")
    _print_run_summary(result.path)
    return 0


def _print_run_summary(path: Path) -> None:
    from foldframe.experiments.results import open_run

    ds = open_run(path)
    a0, a1 = float(ds.area[0]), float(ds.area[-1])
    print(f"{path}: {ds.attrs.get('status')}, {ds.sizes['time']} snapshots, t = 0..{float(ds.time[-1]):g}, "
          f"{ds.sizes['vertex']} vertices, wall time {float(ds.attrs.get('wall_time_s', 0)):.1f} s")
    print(f"  area {a0:.0f} -> {a1:.0f} mm^2 (x{a1 / a0:.3f}); gyrification index "
          f"{float(ds.gyrification_index[0]):.3f} -> {float(ds.gyrification_index[-1]):.3f}; "
          f"mean |K| {float(ds.mean_abs_gaussian_curvature[0]):.4f} -> "
          f"{float(ds.mean_abs_gaussian_curvature[-1]):.4f} 1/mm^2")
    print(f"  open it with: xarray.open_zarr('{path}')")


def _cmd_plugins(args: argparse.Namespace) -> int:
    from foldframe.core.plugin_api import param_units
    from foldframe.core.registry import discover

    registry = discover()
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
    for name, reason in registry.broken.items():
        print(f"broken {name}: {reason}")
    return 0


def _cmd_scene(args: argparse.Namespace) -> int:
    from foldframe.io.scene_files import write_scene
    from foldframe.io.scenes import builtin_scene

    params = {} if args.subdivisions is None else {"subdivisions": args.subdivisions}
    scene = builtin_scene(args.name, **params)
    paths = write_scene(scene, args.out)
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from foldframe.studies.bench import run_bench

    if args.stability:
        from foldframe.studies import stability_map
        done = []

        def progress(row: dict) -> None:
            done.append(row)
            print(f"[{len(done)}/{len(stability_map.DEFAULT_CASES)}] {row['case']}: {row['outcome']} "
                  f"in {row['wall_s']:.1f} s", file=sys.stderr, flush=True)

        rows = stability_map.run_stability_map(subdivisions=args.subdivisions, t_end=args.t_end, on_row=progress)
        print(json.dumps(rows) if args.json else stability_map.format_stability_map(rows))
        return 0
    if args.scope:
        from foldframe.studies.bench_scope import format_scope_bench, run_scope_bench

        result = run_scope_bench()
        print(json.dumps(result) if args.json else format_scope_bench(result))
        return 0
    if args.mesh:
        from foldframe.studies.mesh_convergence import format_mesh_study, mesh_study

        study = mesh_study() if args.t_end is None else mesh_study(t_end=args.t_end)
        print(json.dumps(study) if args.json else format_mesh_study(study))
        return 0
    subdivisions = 5 if args.subdivisions is None else args.subdivisions
    if args.precision:
        from foldframe.studies.precision import format_precision, plot_precision, precision_study

        study = precision_study(subdivisions=subdivisions)
        if args.plot:
            plot_precision(study, args.plot)
        print(json.dumps(study) if args.json else format_precision(study))
        return 0
    result = run_bench(n_steps=args.steps, subdivisions=subdivisions)
    if args.scaling:
        from foldframe.studies.bench import run_scaling

        result["scaling"] = run_scaling()
    if args.json:
        print(json.dumps(result))
    else:
        from foldframe.studies.bench import format_bench

        print(format_bench(result))
    return 0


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
    from foldframe.report.export import export_gifti
    from foldframe.experiments.results import open_run

    for path in export_gifti(open_run(args.result), args.out, times=args.times):
        print(f"wrote {path}")
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from foldframe.experiments.spec import Spec

    print(json.dumps(Spec.model_json_schema(), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
