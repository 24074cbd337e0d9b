"""Claims: runs paired on what varies, scalar comparisons, and map differences against seed noise."""
import re

import numpy as np
import pytest
import xarray as xr

from foldframe.experiments.claims import RunRecord, check_claim_runs, evaluate_claim, pivot_table, validate_claims
from foldframe.errors import SpecError
from foldframe.experiments.spec import Claim


POSITIONS = np.random.default_rng(1).uniform(0.0, 20.0, (100, 3))  # mm, the same "mesh" in every run


def fake_run(name, gi, curvature, **coords):
    ds = xr.Dataset({"gyrification_index": ("time", [1.0, gi]),
                     "mean_curvature": (("time", "vertex"), np.stack([np.zeros_like(curvature), curvature])),
                     "position": (("time", "vertex", "xyz"), np.stack([POSITIONS, POSITIONS]))},
                    coords={"time": [0.0, 200.0]})
    return RunRecord(name, coords, ds)


@pytest.fixture
def table_runs():
    rng = np.random.default_rng(0)
    base = rng.normal(size=100)
    runs = []
    for mode, gi in (("static", 1.19), ("none", 1.11)):
        runs.append(fake_run(f"{mode}-a", gi, base, skull_mode=mode, variant="a", growth_m=0.002, seed=0))
        runs.append(fake_run(f"{mode}-b", gi + 0.1, base + 1.0, skull_mode=mode, variant="b", growth_m=0.004, seed=0))
        runs.append(fake_run(f"{mode}-a1", gi, base + 0.01 * rng.normal(size=100), skull_mode=mode,
                             variant="a_seed1", growth_m=0.002, seed=1))
    return runs


def test_scalar_claim_pairs_runs_on_the_other_coordinates(table_runs):
    claim = Claim(measure="gyrification_index", left={"variant": "b"}, op=">", right={"variant": "a"})
    result = evaluate_claim(claim, table_runs, {})
    assert result.supported
    assert len(result.lines) == 2  # one pair per skull mode
    assert "static-b: 1.2900 > static-a: 1.1900" in result.lines[0]


def test_a_claim_that_fails_for_one_pair_is_not_supported(table_runs):
    table_runs[0].dataset["gyrification_index"][-1] = 1.0  # static-a below none-a
    claim = Claim(measure="gyrification_index", left={"skull_mode": "static"}, op=">", right={"skull_mode": "none"})
    result = evaluate_claim(claim, table_runs, {})
    assert not result.supported
    assert sum(line.startswith("NO") for line in result.lines) == 1


def test_map_claim_compares_against_seed_noise(table_runs):
    region = np.zeros(100, dtype=bool)
    region[:30] = True
    for smooth in (0.0, 5.0):
        claim = Claim(measure="mean_curvature", left={"variant": "b"}, op="!=", right={"variant": "a"},
                      region="central", where="inside", smooth=smooth)
        result = evaluate_claim(claim, table_runs, {"central": region})
        assert result.supported, result.lines
        assert all("seed noise" in line for line in result.lines[1:])  # noise per skull mode
        same = Claim(measure="mean_curvature", left={"variant": "a_seed1"}, op="!=", right={"variant": "a"},
                     smooth=smooth)
        assert not evaluate_claim(same, table_runs, {}).supported  # a seed change is the noise itself


def test_smoothing_averages_out_small_scale_noise_but_keeps_a_shift():
    from foldframe.experiments.claims import smoothing_matrix

    smoother = smoothing_matrix(POSITIONS, 5.0)
    noise = np.random.default_rng(2).normal(size=100)
    assert np.std(smoother @ noise) < 0.5 * np.std(noise)
    np.testing.assert_allclose(smoother @ np.ones(100), 1.0)


def test_the_smoothing_matrix_of_the_same_positions_is_built_once_and_of_moved_ones_again():
    from foldframe.experiments.claims import smoothing_matrix

    first = smoothing_matrix(POSITIONS, 5.0)
    assert smoothing_matrix(POSITIONS.copy(), 5.0) is first  # same values, another array: the kept one
    moved = POSITIONS.copy()
    moved[0] += 3.0
    other = smoothing_matrix(moved, 5.0)
    assert other is not first and smoothing_matrix(POSITIONS, 2.0) is not first
    fresh = smoothing_matrix.__globals__["_smoothing_matrix"](moved, 5.0)
    assert abs(other - fresh).max() == 0.0  # the kept matrix is the one built from those positions


def test_unknown_measure_is_a_one_line_spec_error():
    with pytest.raises(SpecError, match=r"^h\.toml: claims\.0\.measure: no such measure 'gi'; known: .*gyrification"):
        validate_claims([Claim(measure="gi", left="a", right="b")], [], "h.toml")


@pytest.mark.parametrize("claim, expected", [
    (dict(measure="gyrification_index", region="central"),
     "claims.0.region: region and where are for the map measure"),
    (dict(measure="mean_curvature", op="!=", where="inside"), "claims.0.where: where = 'inside' needs a region"),
    (dict(measure="mean_curvature", op=">"), "claims.0.op: the map measure 'mean_curvature' supports only op = '!='"),
])
def test_a_region_or_comparison_that_does_not_fit_the_measure_is_a_spec_error(claim, expected):
    with pytest.raises(SpecError, match=f"^h.toml: {re.escape(expected)}"):
        validate_claims([Claim(left="a", right="b", **claim)], [], "h.toml")


def test_claims_are_checked_against_the_runs_coordinates_and_values(table_runs):
    runs = [RunRecord(r.name, r.coords, None) for r in table_runs]
    check_claim_runs([Claim(measure="gyrification_index", left={"skull_mode": "static"},
                            right={"skull_mode": "none"})], runs, "h.toml", t_end=200.0)
    for sel, expected in [
        ({"skull": "static"}, "claims.0.left.skull: no run of the sweep has the coordinate 'skull'; "
                              "coordinates: skull_mode, variant, growth_m, seed"),
        ({"skull_mode": "rubber"}, "claims.0.left.skull_mode: no run has skull_mode = 'rubber'; "
                                   "its values: 'static', 'none'"),
        ({"variant": "a_seed1", "seed": 0}, "claims.0.left: no run has variant=a_seed1, seed=0 together"),
    ]:
        with pytest.raises(SpecError, match=f"^h.toml: {re.escape(expected)}"):
            check_claim_runs([Claim(measure="gyrification_index", left=sel, right={"variant": "a"})], runs, "h.toml")


def test_pivot_table_reads_like_table_1(table_runs):
    text = pivot_table([r for r in table_runs if r.coords["variant"] != "a_seed1"], "skull_mode", "variant")
    lines = text.splitlines()
    assert lines[0].split() == ["skull_mode", "a", "b"]
    assert lines[2].split() == ["static", "1.190", "1.290"]
