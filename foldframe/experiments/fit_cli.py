"""``foldframe fit SPEC``: its arguments and what it prints (cli.py adds the command and calls here)."""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def add_fit_arguments(sub: argparse._SubParsersAction) -> None:
    """The ``fit`` command's parser."""
    fit = sub.add_parser("fit", help="fit a spec's free parameters ([fit] table) to a target")
    fit.add_argument("spec", type=Path)
    fit.add_argument("--out", type=Path, help="the fit's folder: runs/ and fit.json "
                     "(default: results/<spec file stem>-fit/); a fit started again there reuses its finished runs")
    fit.add_argument("--check", action="store_true", help="only check the spec, its [fit] table and the start's run as "
                     "it would be built; nothing runs")
    fit.add_argument("--workers", type=int, default=None, metavar="N",
                     help="local processes, one run each (default: one per core, at most the runs of a batch; "
                     "1: in this process)")
    fit.add_argument("--threads", type=int, default=None, metavar="N", help="numba threads of each worker")
    fit.add_argument("--compare", type=Path, default=None, metavar="FIT_DIR",
                     help="another hypothesis' fit to the same target: print whether this one explains the "
                     "target better by more than the seed noise of the loss")
    fit.add_argument("--quiet", action="store_true", help="no line per evaluation")
    fit.set_defaults(func=cmd_fit)


def cmd_fit(args: argparse.Namespace) -> int:
    """Check, fit, print the result (and the comparison); 0, or 1 when the fit is not credited."""
    from foldframe.core.threads import resolve_threads
    from foldframe.experiments.fit_result import run_fit
    from foldframe.experiments.fit_loader import load_fit

    resolve_threads(args.threads)
    fit_plan = load_fit(args.spec)
    if args.check:
        from foldframe.experiments.fit_spec import evaluation_plans
        from foldframe.experiments.start_checks import check_starts

        fit = fit_plan.fit
        notes = check_starts(evaluation_plans(fit_plan, [(fit.start_point(), None)]))  # the start's run, built
        print(f"{args.spec}: ok ({len(fit.parameters)} free parameter{'s' if len(fit.parameters) != 1 else ''}, "
              f"budget {fit.budget} evaluations, optimizer {fit.optimizer})", *(f"  {n}" for n in notes), sep="\n")
        return 0
    result = run_fit(fit_plan, args.out, workers=args.workers, threads=args.threads, progress=not args.quiet)
    print("\n".join(summary_lines(result.summary, result.evaluator.names, result.out_dir)))
    for figure in write_figures(result):
        print(f"  {'results page' if figure.suffix == '.html' else 'figure'}: {figure}")
    if args.compare is not None:
        from foldframe.experiments.claims import fit_claim

        other = json.loads((args.compare / "fit.json").read_text())
        claim = fit_claim(fit_plan.plan.spec.name, result.summary, other["name"], other["summary"])
        print(claim.format())
    return 0 if result.summary.get("credited") else 1


def summary_lines(summary: dict, names: dict[str, str], out_dir: Path) -> list[str]:
    """What ``foldframe fit`` prints at the end."""
    unc = summary.get("uncertainty") or {}
    lines = [f"{out_dir}: {summary['stopped']}",
             f"  {summary['n_evaluations']} evaluations, {summary['n_runs']} runs ({summary['runs_ran']} run by "
             f"this fit), runs' wall time {summary['run_wall_time_s']:.0f} s"]
    for path, value in summary["best_params"].items():
        pm = f" +- {unc[path]:.3g}" if path in unc else ""
        lines.append(f"  {names[path]} = {value:.6g}{pm}")
    noise = summary["loss_noise"]
    lines.append(f"  best loss {summary['best_loss']:.5g} (seed noise {noise:.2g}), persistence baseline "
                 f"{summary['baseline_loss']:.5g}: {'credited' if summary['credited'] else 'NOT credited'}"
                 + ("" if math.isfinite(noise) else " (no seed noise measured)"))
    lines.append(f"  best run: {out_dir / summary['best_store']}; every evaluation: "
                 f"foldframe.open_fit('{out_dir}')")
    return lines


def write_fit_page(fit_dir: Path, out: Path | None = None) -> Path | None:
    """The fit's results page, ``fit.html`` in its folder (or ``out``): the target beside the best
    fit at the compared times, their distance, the loss over evaluations and the parameters
    (:mod:`foldframe.report.fit_view`); None when the target is no store on the runs' mesh."""
    from foldframe.experiments.fit_result import best_run
    from foldframe.experiments.fit_runner import FIT_INDEX
    from foldframe.experiments.results import open_run
    from foldframe.report.fit_view import write_fit_view

    record = json.loads((fit_dir / FIT_INDEX).read_text())
    store = record.get("target_store")
    if not store or not record.get("summary", {}).get("best_store"):
        return None
    target, best = open_run(store), best_run(fit_dir)
    if target.sizes["vertex"] != best.sizes["vertex"]:
        return None
    times = [t for t in record["fit"]["target"]["at"] if t != "end"] or [float(best.time[-1])]
    smooth = max((term.get("smooth") or 0.0 for term in record["fit"]["loss"] if term["kind"] == "vertex-distance"),
                 default=0.0)
    return write_fit_view(record, target, best, times, out or fit_dir / "fit.html",
                          loss_distance=_smoothed_distance(target, best, times, smooth) if smooth else None,
                          smooth_mm=smooth)


def _smoothed_distance(target, best, times: list[float], smooth_mm: float):
    """(n_times, n_vertices) mm: ``|S x_best - S x_target|`` per vertex, S the loss' Gaussian smoothing
    over the target's first surface (:class:`foldframe.experiments.fit_loss.Target`)."""
    import numpy as np

    from foldframe.experiments.claims import smoothing_matrix
    from foldframe.experiments.fit_loss import snapshot

    smoother = smoothing_matrix(np.asarray(target.position.isel(time=0).values), smooth_mm)
    return np.stack([np.linalg.norm(smoother @ (np.asarray(snapshot(best, t).position.values)
                                                - np.asarray(snapshot(target, t).position.values)), axis=1)
                     for t in times])


def view_fit(fit_dir: Path, out: Path | None = None, open_it: bool = False) -> int:
    """``foldframe view FIT_DIR``: write (and open) the fit's page; print its path."""
    from foldframe.errors import FoldframeError

    page = write_fit_page(fit_dir, out)
    if page is None:
        raise FoldframeError(f"{fit_dir}: no fit page: the fit is not finished, or its target is no result "
                             "store on the runs' mesh (its figures are fit_loss.png and target_and_best.png)")
    print(f"fit page: {page} ({page.stat().st_size / 1e6:.1f} MB); open it in a web browser")
    if open_it:
        from foldframe.report.view import open_page

        open_page(page)
    return 0


def write_figures(result) -> list[Path]:
    """``fit_loss.png`` (the loss over evaluations) and, when the target shares the runs' mesh,
    ``target_and_best.png`` (at the last compared time) and the page ``fit.html`` in the fit's folder."""
    from foldframe.experiments.fit_loss import snapshot
    from foldframe.experiments.fit_result import best_run
    from foldframe.experiments.results import open_run
    from foldframe.report.fit_figures import plot_fit_loss, plot_target_and_best

    out = [plot_fit_loss(result.dataset(), result.out_dir / "fit_loss.png")]
    fit_plan = result.evaluator.fit_plan
    store = fit_plan.fit.target.store
    if store is not None:
        path = Path(store) if Path(store).is_absolute() or fit_plan.base_dir is None else fit_plan.base_dir / store
        target, best = open_run(path), best_run(result.out_dir)
        t = fit_plan.fit.target.times[-1]
        if target.sizes["vertex"] == best.sizes["vertex"]:
            out.append(plot_target_and_best(snapshot(target, t), snapshot(best, t),
                                            result.out_dir / "target_and_best.png"))
    page = write_fit_page(result.out_dir)
    return out + ([page] if page is not None else [])
