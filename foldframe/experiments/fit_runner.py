"""A fit's evaluations: points of parameter space run as stored runs, batch by batch, and scored.

An evaluation is one point (dotted path -> value) run once per seed; each run is a run of a sweep
(:func:`foldframe.experiments.sweep_runner.run_sweep`: the process pool, or this process with one
worker) into ``<out>/runs/<name>.zarr``, named by its parameters and seed, so a fit that stops
(a kill, a full disk) and is started again finds the runs it finished complete (the store policy,
:mod:`foldframe.io.store_policy`) and scores them from their stores instead of running them, and
continues an unfinished one from its last checkpoint.  Points are rounded to 6 significant digits,
so a point and its store name are the same number.

``<out>/fit.json`` records every evaluation as it is scored (written atomically);
:func:`foldframe.experiments.fit_result.open_fit` reads it as one Dataset.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from foldframe.experiments.fit_loss import STORE_MEASURES, load_target, loss_terms, residuals, weighted_residuals
from foldframe.experiments.fit_spec import FitPlan, evaluation_name

FIT_INDEX = "fit.json"
#: how often a fit looks again at a run another process is writing, s
ELSEWHERE_POLL_S = 10.0


def snap(value: float) -> float:
    """``value`` rounded to 6 significant digits (what an evaluation's name and spec hold)."""
    return float(f"{float(value):.6g}")


@dataclass
class Evaluation:
    """One point, run once per seed, and its score.

    params : dotted path -> value; phase : "search", "curvature" or "noise"
    loss : mean over the seeds of the loss (inf when a run failed); terms : label -> mean term loss
    measures : measure -> mean over seeds at the run's end; wall_time_s : the runs' own wall time, summed
    ran : seeds whose run this fit ran (or continued) rather than found complete
    residual : the weighted residuals, stacked over seeds / sqrt(n_seeds) (not written to fit.json)
    """

    index: int
    params: dict[str, float]
    phase: str
    seeds: list[int]
    stores: list[str]
    loss: float = math.inf
    terms: dict[str, float] = field(default_factory=dict)
    seed_losses: list[float] = field(default_factory=list)
    measures: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0
    ran: list[int] = field(default_factory=list)
    error: str | None = None
    residual: np.ndarray | None = field(default=None, repr=False)

    def record(self) -> dict[str, Any]:
        """Its entry in fit.json."""
        return {k: v for k, v in self.__dict__.items() if k != "residual"}

    def line(self, names: dict[str, str]) -> str:
        """One progress line."""
        point = ", ".join(f"{names[p]} {v:.6g}" for p, v in self.params.items())
        how = f"ran {len(self.ran)}" if self.ran else "from stores"
        error = (self.error or "")[:100] + ("..." if len(self.error or "") > 100 else "")
        score = f"loss {self.loss:.6g}" if math.isfinite(self.loss) else f"failed ({error})"
        return f"[{self.index + 1}] {self.phase} {point}: {score} ({how}, runs {self.wall_time_s:.1f} s)"


class Evaluator:
    """Runs and scores the points of one fit into ``out_dir``.

    workers, threads : the pool's local processes and numba threads of each (as ``foldframe run``'s)
    """

    def __init__(self, fit_plan: FitPlan, out_dir: str | Path, *, workers: int | None = None,
                 threads: int | None = None, progress: bool = True) -> None:
        from foldframe.experiments.sweep_grid import coordinate_names

        self.fit_plan, self.out_dir = fit_plan, Path(out_dir).resolve()
        self.workers, self.threads, self.progress = workers, threads, progress
        self.target = load_target(fit_plan)
        self.terms = fit_plan.fit.loss_terms()
        self.seeds = fit_plan.fit.seeds or [fit_plan.plan.spec.seed]
        self.names = coordinate_names(list(fit_plan.fit.parameters))
        self.evaluations: list[Evaluation] = []
        self._cache: dict[tuple, Evaluation] = {}
        self.started = time.perf_counter()
        self.baseline: float | None = None

    def key(self, point: dict[str, float], seeds: list[int]) -> tuple:
        return (*(snap(point[p]) for p in self.fit_plan.fit.parameters), *seeds)

    def evaluate(self, points: list[dict[str, float]], phase: str, seeds: list[int] | None = None) -> list[Evaluation]:
        """Score every point (each with ``seeds``, default the fit's), running in one batch on the pool
        the runs this fit has not scored yet; in the order given."""
        return self.evaluate_requests([(point, phase, seeds) for point in points])

    def evaluate_requests(self, requests: list[tuple[dict[str, float], str, list[int] | None]]) -> list[Evaluation]:
        """:meth:`evaluate` for (point, phase, seeds) requests of different phases and seeds, in one batch."""
        keyed = []
        for point, phase, seeds in requests:
            point, seeds = {p: snap(v) for p, v in point.items()}, list(seeds or self.seeds)
            keyed.append((self.key(point, seeds), point, phase, seeds))
        todo = {k: (p, ph, s) for k, p, ph, s in keyed if k not in self._cache}
        if todo:
            self._run_batch(list(todo.values()))
        return [self._cache[k] for k, *_ in keyed]

    def _run_batch(self, requests: list[tuple[dict[str, float], str, list[int]]]) -> None:
        from foldframe.experiments.fit_spec import evaluation_plans
        from foldframe.experiments.sweep_runner import run_sweep

        plan = evaluation_plans(self.fit_plan, [(p, s) for p, _, seeds in requests for s in seeds])
        result = run_sweep(plan, self.out_dir / "runs", workers=self.workers, threads=self.threads, progress=False)
        while result.elsewhere:  # another process holds a run (a worker a killed fit left): wait for its store
            if self.progress:
                print(f"waiting for {len(result.elsewhere)} run(s) another process is writing", flush=True)
            time.sleep(ELSEWHERE_POLL_S)
            result = run_sweep(plan, self.out_dir / "runs", workers=self.workers, threads=self.threads,
                               progress=False)
        outcomes = {o.name: o for o in result.runs}
        for point, phase, seeds in requests:
            ev = Evaluation(len(self.evaluations), point, phase, seeds, [])
            self._score(ev, [outcomes[evaluation_name(point, s)] for s in seeds])
            self.evaluations.append(ev)
            self._cache[self.key(point, seeds)] = ev
            if self.progress:
                print(ev.line(self.names), flush=True)
        self.write_index()

    def _score(self, ev: Evaluation, runs: list) -> None:
        """``ev``'s loss, terms, measures and residuals from its runs' stores."""
        from foldframe.experiments.fit_loss import baseline_loss
        from foldframe.experiments.results import open_run

        stacked, terms, measures = [], [], []
        for seed, outcome in zip(ev.seeds, runs):
            ev.stores.append(str(Path(outcome.store).relative_to(self.out_dir)))
            if outcome.note != "already complete":
                ev.ran.append(seed)
            if outcome.status != "complete":
                ev.error = outcome.error or outcome.status
                continue
            ds = open_run(outcome.store, dask=False)
            ev.wall_time_s += float(ds.attrs.get("wall_time_s", 0.0))
            res = residuals(ds, self.target, self.terms)
            terms.append(loss_terms(res, self.terms))
            stacked.append(weighted_residuals(res, self.terms))
            end = ds.isel(time=-1)
            measures.append({k: float(end[k]) for k in STORE_MEASURES if k in ds})
            if self.baseline is None:
                self.baseline = baseline_loss(ds, self.target, self.terms)
        if ev.error is not None or not stacked:
            return
        ev.seed_losses = [float(sum(t.values())) for t in terms]
        ev.loss = float(np.mean(ev.seed_losses))
        ev.terms = {k: float(np.mean([t[k] for t in terms])) for k in terms[0]}
        ev.measures = {k: float(np.mean([m[k] for m in measures])) for k in measures[0]}
        ev.residual = np.concatenate(stacked) / math.sqrt(len(stacked))

    def best(self, phase: str = "search") -> Evaluation | None:
        """The evaluation of ``phase`` with the least finite loss."""
        done = [e for e in self.evaluations if e.phase == phase and math.isfinite(e.loss)]
        return min(done, key=lambda e: e.loss) if done else None

    def write_index(self, summary: dict[str, Any] | None = None) -> None:
        """``fit.json``: the fit's spec, every evaluation, and ``summary`` (the result) once there is one."""
        from foldframe.io.store_lock import write_json_atomic

        index = self.out_dir / FIT_INDEX
        store, base = self.fit_plan.fit.target.store, self.fit_plan.base_dir
        if store is not None:  # resolved: `foldframe view FIT_DIR` finds the target from here
            store = str((Path(store) if Path(store).is_absolute() or base is None else Path(base) / store).resolve())
        data = {"name": self.fit_plan.plan.spec.name, "fit": self.fit_plan.fit.model_dump(mode="json"),
                "target_store": store,
                "coords": self.names, "baseline_loss": self.baseline,
                "wall_time_s": time.perf_counter() - self.started,
                "evaluations": [e.record() for e in self.evaluations], "summary": summary or {}}
        write_json_atomic(index, data, indent=1, default=str)
