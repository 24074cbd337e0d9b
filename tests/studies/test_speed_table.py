"""`foldframe bench`: every row timed, the table shows the JSON it is given."""
from __future__ import annotations

import json

import pytest

from foldframe.studies.speed_table import continuum_row, format_bench, run_bench


RESULT = {
    "n_vertices": 10242, "n_steps": 300, "threads": {"one": 1, "all": 2}, "constraint_share": 0.1,
    "components": {"force:damping": 0.37, "integrator": 0.24},
    "rows": [
        {"name": "minimal_yardstick", "label": "minimal yardstick", "ms_1_thread": 0.4704, "ms_all_cores": 0.4731,
         "over_minimal": 1.0, "over_floor": 2.614},
        {"name": "whole_model", "label": "whole model", "ms_1_thread": 1.7701, "ms_all_cores": 0.9527,
         "over_minimal": 3.763, "over_paper_yardstick": 1.312, "over_paper_yardstick_all_cores": 0.706,
         "over_floor": 6.936},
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
    assert whole.split()[2:] == ["1.770", "0.953", "3.76", "1.31", "0.71", "6.94"]
    continuum = next(line for line in lines if line.strip().startswith("continuum "))
    assert continuum.split()[1:] == ["7.655", "4.100", "16.27", "-", "-", "-"]  # no floor, no paper ratio given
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
    assert list(rows) == ["minimal_yardstick", "paper_yardstick", "own_fused_loop", "paper_forces", "whole_model",
                          "continuum"]
    assert rows["paper_yardstick"]["over_paper_yardstick"] == 1.0
    assert result["whole_model_over_paper_yardstick"] == rows["whole_model"]["over_paper_yardstick"]
    assert result["n_vertices"] == 10242 and rows["minimal_yardstick"]["over_minimal"] == 1.0
    for row in rows.values():
        assert row["ms_1_thread"] > 0 and row["ms_all_cores"] > 0
    assert rows["continuum"]["over_floor"] is None and rows["whole_model"]["over_floor"] > 0
    assert result["floor"]["paper"]["bytes"] > result["floor"]["minimal"]["bytes"] > result["working_set_bytes"]
    # the earlier bench's keys, read by other code and docs: yardstick = the own fused loop
    assert result["yardstick_ms_per_step"] == rows["own_fused_loop"]["ms_1_thread"]
    assert result["ms_per_step"] == rows["whole_model"]["ms_1_thread"]
    assert format_bench(result).count("\n") > 10


def test_the_continuum_row_is_compared_with_its_own_kernels_step():
    row = continuum_row(3)
    sim, reference = row["simulation"], row["yardstick"].__self__
    assert {"membrane", "shell-bending", "foundation", "viscosity"} <= {f.name for f in sim.forces}
    assert sim.constraints and not reference.simulation.constraints  # the reference: the forces alone
    assert [f.name for f in reference.simulation.forces] == [f.name for f in sim.forces]
    result = run_bench(n_steps=3, subdivisions=3, stream_bytes=2**20)
    continuum = next(row for row in result["rows"] if row["name"] == "continuum")
    assert continuum["own_yardstick_ms"] > 0
    assert continuum["over_own_yardstick"] == pytest.approx(continuum["ms_1_thread"] / continuum["own_yardstick_ms"],
                                                            rel=0.01)


def test_long_component_names_keep_the_times_in_one_column():
    result = json.loads(json.dumps(RESULT))
    result["components"] = {"force:pass:edges[elasticity+logistic-growth+damping]": 0.371, "integrator": 0.225}
    lines = [line for line in format_bench(result).splitlines() if line.endswith(("0.3710", "0.2250"))]
    assert len(lines) == 2 and len({len(line) for line in lines}) == 1
