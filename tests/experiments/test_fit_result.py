"""A fit end to end on the 642-vertex paper model: the truth recovered, the record, the resume.

About 25 short runs in all (a fit is its runs): slow, 20-30 s on two idle cores.
"""
import math

import pytest

pytestmark = pytest.mark.slow

from foldframe.experiments import load_spec, run
from foldframe.experiments.fit_result import best_run, open_fit, run_fit
from foldframe.experiments.fit_loader import load_fit

TRUE_M = 0.004

MODEL = """
name = "fit-small"
seed = {seed}
[scene]
builtin = "fetal22"
params = {{ subdivisions = 3 }}
[time]
t_end = 10.0
snapshot_every = 5.0
[integrator]
gamma = 0.5
[forces.elasticity]
Kc = 1.0
[forces.bending]
Kb = 5.0
[forces.logistic-growth]
m = {m}
[forces.damping]
mode = "relative"
c = 0.5
[constraints.skull]
mode = "static"
"""

FIT = """
[fit]
parameters = {{ "forces.logistic-growth.m" = [0.001, 0.008] }}
start = {{ "forces.logistic-growth.m" = 0.007 }}
budget = {budget}
restarts = 0
noise_seeds = [5]

[fit.target]
store = "target.zarr"
at = [5.0, 10.0]
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A folder with the target (m = 0.004, seed 1, t = 0..10) and ``fit.toml`` (seed 0, m free)."""
    here = tmp_path_factory.mktemp("fit")
    (here / "target.toml").write_text(MODEL.format(seed=1, m=TRUE_M))
    run(load_spec(here / "target.toml"), here / "target.zarr", progress=False)
    return here


def fit_spec(folder, budget: int = 12):
    path = folder / f"fit{budget}.toml"
    path.write_text(MODEL.format(seed=0, m=0.002) + FIT.format(budget=budget))
    return path


@pytest.fixture(scope="module")
def fresh(folder):
    """The fit run from nothing to its end."""
    return run_fit(load_fit(fit_spec(folder)), folder / "fresh", workers=1, progress=False)


def test_a_twin_fit_recovers_the_growth_rate_within_five_percent_and_beats_the_baseline(fresh):
    s = fresh.summary
    m = s["best_params"]["forces.logistic-growth.m"]
    assert abs(m - TRUE_M) < 0.05 * TRUE_M
    assert s["credited"] and s["best_loss"] < 0.01 * s["baseline_loss"]
    assert 0 < s["uncertainty"]["forces.logistic-growth.m"] < 0.25 * TRUE_M
    ds = open_fit(fresh.out_dir)
    assert ds.sizes["evaluation"] == s["n_evaluations"] and set(ds.phase.values) >= {"search", "noise"}
    assert float(ds.loss.min()) == pytest.approx(s["best_loss"])
    assert float(best_run(fresh.out_dir).attrs["wall_time_s"]) > 0


def test_a_fit_started_again_repeats_no_finished_run_and_ends_where_an_unbroken_fit_ends(folder, fresh):
    stopped = run_fit(load_fit(fit_spec(folder, budget=4)), folder / "again", workers=1, progress=False)
    assert stopped.summary["stopped"].startswith("budget of 4 evaluations spent")
    first = {tuple(e.params.values()) for e in stopped.evaluator.evaluations if e.phase == "search"}
    resumed = run_fit(load_fit(fit_spec(folder)), folder / "again", workers=1, progress=False)
    again = {tuple(e.params.values()): e for e in resumed.evaluator.evaluations}
    assert first <= set(again) and all(not again[p].ran for p in first)
    assert resumed.summary["best_params"] == fresh.summary["best_params"]
    assert math.isclose(resumed.summary["best_loss"], fresh.summary["best_loss"], rel_tol=1e-12)
    reused = sum(len(e.seeds) - len(e.ran) for e in resumed.evaluator.evaluations)
    assert reused >= len(first) and resumed.summary["runs_ran"] + reused == fresh.summary["runs_ran"]


def test_foldframe_view_of_a_fit_folder_writes_its_page_with_the_target_and_the_best_run(folder, fresh, capsys):
    import json

    from foldframe.cli import main

    assert main(["view", str(fresh.out_dir)]) == 0
    page = fresh.out_dir / "fit.html"
    assert capsys.readouterr().out.startswith(f"fit page: {page} (")
    text = page.read_text()
    data = json.loads(text[text.index('id="ff-data">') + len('id="ff-data">'):text.index("</script>", text.index('id="ff-data"'))])
    assert [r["name"] for r in data["runs"]] == ["target", "best fit"] and data["times"] == [5.0, 10.0]
    assert data["fit"]["best_n"] == fresh.summary["best_index"] + 1
    assert len(data["fit"]["evaluations"]) == fresh.summary["n_evaluations"]
    assert json.loads((fresh.out_dir / "fit.json").read_text())["target_store"] == str((folder / "target.zarr").resolve())
