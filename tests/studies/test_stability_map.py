"""The stability map of `foldframe bench --stability` on tiny meshes: real outcomes, messages, table."""
import json

import numpy as np
import pytest

from foldframe.studies import stability_map
from foldframe.cli import main
from foldframe.studies.stability_map import (COMPLETED, DEFAULT_CASES, REFUSED, STOPPED, HardCase, format_stability_map,
                                     run_stability_map, sliver_sphere, uneven_sphere)

CASES = {case.name: case for case in DEFAULT_CASES}
TINY = {"subdivisions": 3, "t_end": 2.0}  # 642 vertices, 40 steps of the paper's dt


@pytest.fixture(scope="module")
def rows():
    picked = [CASES[name] for name in ("baseline", "dt-0.4", "dt-0.4-unchecked", "gamma0-c0", "start-in-skull")]
    return {row["case"]: row for row in run_stability_map(picked, **TINY)}


def test_the_baseline_completes_with_finite_clean_output(rows):
    row = rows["baseline"]
    assert row["outcome"] == COMPLETED and row["as_expected"] is True
    assert row["message"] == "" and row["start_check"] == "passed"
    assert row["n_vertices"] == 642 and row["steps"] == 40 and row["t_reached"] == pytest.approx(2.0)
    assert row["finite"] is True and row["snapshots"] >= 2 and row["checked_t"] == pytest.approx(2.0)
    assert row["intersecting_pairs"] == 0 and row["mask_vertices"] == 0
    assert 1.0 < row["gi"] < 1.05 and row["area_ratio"] > 1.0  # it grew
    assert row["wall_s"] > 0


def test_a_step_above_the_bound_is_refused_naming_the_bound_and_the_setting(rows):
    row = rows["dt-0.4"]
    assert row["outcome"] == REFUSED and row["as_expected"] is True
    assert "w_max dt < 2" in row["message"] and "lower time.dt" in row["message"]
    assert "\n" not in row["message"]
    assert row["steps"] == 0 and row["gi"] is None and row["intersecting_pairs"] is None


def test_the_papers_corner_without_damping_is_refused_naming_the_damping_bound(rows):
    row = rows["gamma0-c0"]
    assert row["outcome"] == REFUSED
    assert "damping c with w_max^2 dt/2" in row["message"] and "integrator.gamma = 0.5" in row["message"]


def test_a_start_through_the_skull_is_refused_naming_the_constraint(rows):
    row = rows["start-in-skull"]
    assert row["outcome"] == REFUSED
    assert "the start violates constraint 'skull'" in row["message"]


def test_an_unchecked_run_says_so_and_is_compared_with_its_reference(rows):
    row = rows["dt-0.4-unchecked"]
    assert row["outcome"] == COMPLETED and row["steps"] == 5
    assert row["start_check"] == stability_map.UNCHECKED_START
    assert row["gi_delta"] == pytest.approx(row["gi"] - rows["baseline"]["gi"])
    assert abs(row["gi_delta"]) < stability_map.GI_TOLERANCE and row["suspect"] is False


def test_a_run_that_blows_up_is_stopped_with_finite_snapshots_and_a_wrong_answer_is_flagged():
    forced = {"name": "newmark", "gamma": 0.5, "stability": "off"}
    cases = [HardCase("ref", "reference", expect=COMPLETED),
             HardCase("dt-2-forced", "far above the bound", spec={"time": {"dt": 2.0}}, integrator=forced,
                      expect=STOPPED),
             HardCase("m-0.2", "another model: its GI differs", spec={"forces": {"logistic-growth": {"m": 0.2}}},
                      compare_to="ref", expect=REFUSED)]
    rows = {r["case"]: r for r in run_stability_map(cases, subdivisions=3, t_end=10.0)}
    stopped = rows["dt-2-forced"]
    assert stopped["outcome"] == STOPPED and stopped["as_expected"] is True
    assert stopped["message"].startswith("stopped at t = ") and "runaway motion" in stopped["message"]
    assert "nothing after the last good snapshot was written" in stopped["message"]
    assert 0 < stopped["steps"] < 5 and stopped["finite"] is True
    assert stopped["checked_t"] < 10.0 and stopped["intersecting_pairs"] == 0  # the last good snapshot
    wrong = rows["m-0.2"]
    assert wrong["outcome"] == COMPLETED and wrong["as_expected"] is False
    assert wrong["gi_delta"] > stability_map.GI_TOLERANCE and wrong["suspect"] is True
    table = format_stability_map(list(rows.values()))
    line = next(line for line in table.splitlines() if line.startswith("m-0.2"))
    assert "UNEXPECTED (expected refused at start)" in line and "SUSPECT" in line


def test_the_table_has_a_row_per_case_and_every_message_in_full(rows):
    table = format_stability_map(list(rows.values()))
    lines = table.splitlines()
    assert lines[0].split()[:3] == ["case", "integrator", "dt"]
    for name, row in rows.items():
        line = next(line for line in lines if line.startswith(name + " "))
        assert row["outcome"] in line
    assert "5 cases in" in table and "messages:" in table
    assert f"  dt-0.4: {rows['dt-0.4']['message']}" in lines
    assert "UNEXPECTED" not in table and "SUSPECT" not in table


def test_the_hard_meshes_are_what_they_claim():
    v, f = sliver_sphere(3)
    a, b, c = (v[f[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    longest = np.max([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                      np.linalg.norm(a - c, axis=1)], axis=0)
    height = 2 * area / longest
    assert (height < 0.02 * longest).sum() >= len(f) // 85 - 2  # slivers of about 1% of their height
    v, f = uneven_sphere(4)
    a, b, c = (v[f[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    assert area.max() / area.min() > 1000
    assert np.allclose(np.linalg.norm(v, axis=1), 25.0)


def test_case_names_must_be_unique():
    with pytest.raises(ValueError, match="unique"):
        run_stability_map([CASES["baseline"], CASES["baseline"]], **TINY)


def test_bench_stability_prints_the_table_or_json(capsys, monkeypatch):
    monkeypatch.setattr(stability_map, "DEFAULT_CASES", [CASES["baseline"], CASES["gamma0-c0"]])
    assert main(["bench", "--stability", "--json", "--subdivisions", "3", "--t-end", "1"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["case"], r["outcome"]) for r in rows] == [("baseline", COMPLETED), ("gamma0-c0", REFUSED)]
    assert rows[0]["steps"] == 20 and rows[0]["subdivisions"] == 3
    assert main(["bench", "--stability", "--subdivisions", "3", "--t-end", "1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("case ") and "gamma0-c0: Newmark beta=0 gamma=0" in out
