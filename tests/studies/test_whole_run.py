"""`foldframe bench --run`: one whole paper run, its mean cost per step and where it goes."""
from __future__ import annotations

import json

import pytest

from foldframe.studies.whole_run import BLOCK, format_whole_run, paper_steps, run_whole_run


def test_a_paper_run_is_t_end_over_dt_steps():
    assert paper_steps(5) == 4000  # t_end = 200, dt = 0.05 (hypotheses/base.toml)
    assert paper_steps(6) == 8000  # the bench halves dt per finer level


def test_a_whole_run_reports_its_mean_its_quarters_and_its_components():
    result = run_whole_run(subdivisions=3, n_steps=8 * BLOCK)
    assert result["n_vertices"] == 642 and result["n_steps"] == 8 * BLOCK
    assert len(result["quarters"]) == 4 and all(q > 0 for q in result["quarters"])
    assert min(result["quarters"]) <= result["ms_per_step"] <= max(result["quarters"])
    components = result["components"]
    assert list(components.values()) == sorted(components.values(), reverse=True)
    assert {"integrator", "constraint:skull", "constraint:self-intersection"} <= set(components)
    # every part was timed (how well the parts add up to the mean step is the bench's to show, docs/speed.md:
    # a ratio of two timings fails on a loaded machine, as this test's earlier bound 0.3-3 did)
    assert all(ms > 0 for ms in components.values())
    assert result["self_intersection"]["full_rebuilds"] >= 1  # the one at setup
    assert result["restricted_late"] >= 0
    # the hand-written step of the same forces, timed beside the run
    assert result["paper_yardstick_ms_per_step"] > 0
    assert result["over_paper_yardstick"] == pytest.approx(result["ms_per_step"] / result["paper_yardstick_ms_per_step"],
                                                           rel=0.02)
    text = format_whole_run(json.loads(json.dumps(result)))
    assert text.startswith("a whole paper run: 642 vertices, 200 steps, 1 thread")
    assert "constraint:skull" in text and "local near-list updates" in text and "against the paper yardstick" in text


def test_foldframe_bench_run_prints_the_table_then_the_whole_run(capsys):
    from foldframe.cli import main

    assert main(["bench", "--steps", "5", "--subdivisions", "3", "--no-continuum", "--run"]) == 0
    out = capsys.readouterr().out
    table, run = out.split("a whole paper run: ")
    assert table.startswith("default scene, 642 vertices")
    assert run.startswith("642 vertices, 4000 steps, 1 thread")


def test_the_continuum_preset_runs_the_same_way_and_an_unknown_model_is_refused():
    result = run_whole_run(subdivisions=3, n_steps=2 * BLOCK, model="continuum")
    assert result["model"] == "continuum" and result["n_vertices"] == 642
    assert {"force:pass:faces[membrane]", "force:foundation"} <= set(result["components"])
    assert format_whole_run(result).startswith("a whole continuum run: 642 vertices, 50 steps")
    with pytest.raises(ValueError, match="model must be one of"):
        run_whole_run(subdivisions=3, n_steps=BLOCK, model="hinge")
