"""`foldframe bench`: the minimal yardstick does the plugins' arithmetic, the table shows the JSON it is given."""
from __future__ import annotations

import json
import sys
import time
import types

import numpy as np
import pytest

import foldframe.studies
from foldframe.studies.bench import (build_minimal_simulation, continuum_row, format_bench, minimal_arrays,
                                     minimal_fused_step, minimal_parameters, run_bench, thread_counts,
                                     time_interleaved_threads)


def _stretched_moving_start(seed: int = 0):
    """The plugins' minimal model (elasticity, bending, absolute damping) on 642 vertices, with rest
    lengths off by up to 5% and random velocities, so every term of the step is at work."""
    sim = build_minimal_simulation(3)
    rng = np.random.default_rng(seed)
    state = sim.state
    state.rest_edge_length *= rng.uniform(0.95, 1.05, state.rest_edge_length.shape)
    state.rest_hinge_length *= rng.uniform(0.95, 1.05, state.rest_hinge_length.shape)
    state.velocity[:] = rng.normal(0.0, 0.05, state.velocity.shape)
    sim.sum_forces()  # accelerations of the stretched start, as a run would have them
    np.divide(state.force, state.mass[:, None], out=state.acceleration)
    return sim


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_the_minimal_yardstick_does_the_plugins_step():
    sim = _stretched_moving_start()
    x, v, a, mass, _, _, rest_e, rest_h, last_e, last_h = args = minimal_arrays(sim)
    minimal_fused_step(*args, *minimal_parameters(sim.time.dt))
    sim.step()
    state = sim.state
    assert np.abs(state.force).max() > 1e-3  # the springs pull and the drag acts
    assert _relative(a * mass[:, None], state.force) < 1e-12  # a holds f / m
    assert _relative(a, state.acceleration) < 1e-12
    assert _relative(x, state.position) < 1e-12
    assert _relative(v, state.velocity) < 1e-12
    assert _relative(rest_e, state.rest_edge_length) < 1e-12
    assert _relative(rest_h, state.rest_hinge_length) < 1e-12
    assert _relative(last_e, state.extra["elasticity_last_length"]) < 1e-12
    assert _relative(last_h, state.extra["bending_last_length"]) < 1e-12


def test_the_minimal_yardstick_would_see_a_missing_term():
    """The comparison above can fail: the same step without the drag is far off the plugins'."""
    sim = _stretched_moving_start()
    args = minimal_arrays(sim)
    kc, kb, _, alpha_e, alpha_h, dt = minimal_parameters(sim.time.dt)
    minimal_fused_step(*args, kc, kb, 0.0, alpha_e, alpha_h, dt)
    sim.step()
    assert _relative(args[2], sim.state.acceleration) > 1e-6


def test_rows_are_timed_at_each_thread_count():
    calls = []
    ms = time_interleaved_threads({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, 4)
    threads = thread_counts()
    assert set(ms) == {"a", "b"} and all(set(per) == set(threads) for per in ms.values())
    assert all(value >= 0 for per in ms.values() for value in per.values())
    assert calls.count("a") == calls.count("b") == len(threads) * (3 + 4)  # warm-up, then interleaved


RESULT = {
    "n_vertices": 10242, "n_steps": 300, "threads": {"one": 1, "all": 2}, "constraint_share": 0.1,
    "components": {"force:damping": 0.37, "integrator": 0.24},
    "rows": [
        {"name": "minimal_yardstick", "label": "minimal yardstick", "ms_1_thread": 0.4704, "ms_all_cores": 0.4731,
         "over_minimal": 1.0, "over_floor": 2.614},
        {"name": "whole_model", "label": "whole model", "ms_1_thread": 1.7701, "ms_all_cores": 0.9527,
         "over_minimal": 3.763, "over_floor": 6.936},
        {"name": "continuum", "label": "continuum", "ms_1_thread": 7.6546, "ms_all_cores": 4.1,
         "over_minimal": 16.273, "over_floor": None, "over_own_yardstick": 1.234, "own_yardstick_ms": 6.2},
    ],
    "floor": {"minimal": {"bytes": 4_510_000, "ms_1_thread": 0.18, "ms_all_cores": 0.145}},
    "bandwidth_gb_s": {"1": {"copy": 23.8, "triad": 15.5}, "2": {"copy": 26.8, "triad": 31.1}},
}


def test_the_table_shows_the_json_it_is_given():
    table = format_bench(json.loads(json.dumps(RESULT)))  # what --json printed, read back
    lines = table.splitlines()
    whole = next(line for line in lines if line.strip().startswith("whole model"))
    assert whole.split()[2:] == ["1.770", "0.953", "3.76", "6.94"]
    continuum = next(line for line in lines if line.strip().startswith("continuum "))
    assert continuum.split()[1:] == ["7.655", "4.100", "16.27", "-"]  # no floor counted for it
    assert "1.23x its own yardstick" in table
    assert "all (2)" in lines[1]
    assert "4.51 MB/step -> 0.180 ms (1 thread), 0.145 ms (all cores)" in table
    assert "copy 26.8 GB/s, triad 31.1 GB/s" in table


def test_a_row_without_its_own_yardstick_has_no_such_line():
    result = json.loads(json.dumps(RESULT))
    del result["rows"][2]["over_own_yardstick"]
    assert "its own yardstick" not in format_bench(result)


def test_foldframe_bench_json_runs(capsys):
    from foldframe.cli import main

    assert main(["bench", "--json", "--steps", "20"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {row["name"]: row for row in result["rows"]}
    assert list(rows) == ["minimal_yardstick", "own_fused_loop", "paper_forces", "whole_model", "continuum"]
    assert result["n_vertices"] == 10242 and rows["minimal_yardstick"]["over_minimal"] == 1.0
    for row in rows.values():
        assert row["ms_1_thread"] > 0 and row["ms_all_cores"] > 0
    assert rows["continuum"]["over_floor"] is None and rows["whole_model"]["over_floor"] > 0
    assert result["floor"]["paper"]["bytes"] > result["floor"]["minimal"]["bytes"] > result["working_set_bytes"]
    # the earlier bench's keys, read by other code and docs: yardstick = the own fused loop
    assert result["yardstick_ms_per_step"] == rows["own_fused_loop"]["ms_1_thread"]
    assert result["ms_per_step"] == rows["whole_model"]["ms_1_thread"]
    assert format_bench(result).count("\n") > 10


def _fake_bench_continuum(monkeypatch, calls: list) -> None:
    """Stand in for the continuum's own-physics yardstick module (``foldframe.studies.bench_continuum``)."""
    fake = types.ModuleType("foldframe.studies.bench_continuum")

    def yardstick_for(sim):
        assert "membrane" in [force.name for force in sim.forces]
        def step() -> None:
            calls.append(sim.state.surface.n_vertices)
            time.sleep(1e-3)  # long enough for the row's rounding to 0.1 microsecond not to matter

        return step

    fake.yardstick_for = yardstick_for
    monkeypatch.setitem(sys.modules, "foldframe.studies.bench_continuum", fake)
    monkeypatch.setattr(foldframe.studies, "bench_continuum", fake, raising=False)


def test_the_continuum_row_has_no_own_yardstick_without_bench_continuum(monkeypatch):
    monkeypatch.setitem(sys.modules, "foldframe.studies.bench_continuum", None)  # import fails
    monkeypatch.delattr(foldframe.studies, "bench_continuum", raising=False)  # even once it was imported
    row = continuum_row(3)
    assert row["yardstick"] is None
    assert {"membrane", "shell-bending", "foundation", "viscosity"} <= {f.name for f in row["simulation"].forces}


def test_the_continuum_row_is_compared_with_its_own_yardstick_when_there_is_one(monkeypatch):
    calls: list = []
    _fake_bench_continuum(monkeypatch, calls)
    result = run_bench(n_steps=3, subdivisions=3, stream_bytes=2**20)
    continuum = next(row for row in result["rows"] if row["name"] == "continuum")
    assert calls and set(calls) == {642}
    assert continuum["over_own_yardstick"] == pytest.approx(continuum["ms_1_thread"] / continuum["own_yardstick_ms"],
                                                            rel=0.01)


def test_long_component_names_keep_the_times_in_one_column():
    result = json.loads(json.dumps(RESULT))
    result["components"] = {"force:pass:edges[elasticity+logistic-growth+damping]": 0.371, "integrator": 0.225}
    lines = [line for line in format_bench(result).splitlines() if line.endswith(("0.3710", "0.2250"))]
    assert len(lines) == 2 and len({len(line) for line in lines}) == 1
