"""adaptive-newmark: error-controlled explicit sub-steps inside each time.dt, capped by the measured bound."""
import numpy as np
import pytest

from foldframe.studies.reference_error import relative_shape_error
from foldframe.errors import FoldframeError, InstabilityError
from foldframe.experiments.experiment import build_simulation, restore_state
from foldframe.experiments.spec_loader import spec_from_dict


def spec(integrator, dt=1.0, t_end=10.0, bending=None, m=0.01, subdivisions=3):
    return spec_from_dict({
        "scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions}, "noise": 0.05},
        "time": {"t_end": t_end, "dt": dt, "snapshot_every": t_end / 2},
        "integrator": integrator,
        "forces": {"elasticity": {}, "bending": bending or {}, "logistic-growth": {"m": m},
                   "damping": {"mode": "relative", "c": 0.5}},
        "constraints": {"skull": {"mode": "static"}, "self-intersection": {}},
    }, "adaptive")


def run(integrator, **kw):
    sim = build_simulation(spec(integrator, **kw))
    times = []
    sim.run(on_snapshot=lambda s: times.append(s.t), progress=False)
    return sim, times


@pytest.fixture(scope="module")
def reference():
    sim, _ = run({"name": "newmark"}, dt=0.01)
    return sim.state.position.copy()


def test_a_tighter_tolerance_takes_more_sub_steps_and_comes_closer_to_the_reference(reference):
    errors, substeps = [], []
    for tol in (1e-3, 1e-5, 1e-7):
        sim, _ = run({"name": "adaptive-newmark", "tol": tol})
        errors.append(relative_shape_error(sim.state.position, reference))
        substeps.append(sim.integrator.stats["substeps"])
    assert substeps[0] < substeps[1] < substeps[2]
    assert errors[2] < errors[1] < errors[0]
    assert errors[2] < 0.2 * errors[0]


def test_sub_steps_stay_under_the_measured_stability_bound_and_snapshots_stay_on_the_grid():
    sim, times = run({"name": "adaptive-newmark", "tol": 1.0})  # a loose tol: only the bound limits h
    stats, h_stable = sim.integrator.stats, float(sim.state.extra["adaptive_h_stable"][0])
    assert stats["limited_by_stability"] > 0
    assert stats["h_largest"] <= 0.9 * h_stable + 1e-12
    assert times == [0.0, 5.0, 10.0] and sim.state.t == 10.0
    assert np.isfinite(sim.state.position).all() and sim.diagnose() is None


def test_stiff_bending_that_the_fixed_explicit_step_refuses_runs_with_smaller_sub_steps():
    with pytest.raises(FoldframeError, match="w_max dt < 2"):
        build_simulation(spec({"name": "newmark", "stability": "measured"}, dt=0.2, bending={"Kb": 100.0}))
    sim, _ = run({"name": "adaptive-newmark"}, dt=0.2, t_end=4.0, bending={"Kb": 100.0})
    assert sim.integrator.stats["h_largest"] < 0.2
    assert np.isfinite(sim.state.position).all() and sim.diagnose() is None


def test_the_rest_state_follows_every_sub_step_and_growth_sums_to_the_macro_step():
    sim, _ = run({"name": "adaptive-newmark"}, t_end=10.0)
    assert sim.integrator.stats["substeps"] > 10  # several sub-steps per macro step
    m, k = 0.01, 3.0
    expected = k / (1 + (k - 1) * np.exp(-m * 10.0))  # eq. 6 closed form at t = 10
    np.testing.assert_allclose(sim.state.growth, expected, rtol=1e-9)


def test_a_resumed_run_continues_exactly():
    whole = build_simulation(spec({"name": "adaptive-newmark"}))
    whole.run(progress=False)
    first = build_simulation(spec({"name": "adaptive-newmark"}))
    first.run(progress=False, n_steps=5)
    checkpoint = {name: array.copy() for name, array in first.state.arrays().items()}
    checkpoint.update(t=first.state.t, step=first.state.step)
    resumed = build_simulation(spec({"name": "adaptive-newmark"}))
    restore_state(resumed, checkpoint)
    resumed.run(progress=False)
    np.testing.assert_array_equal(resumed.state.position, whole.state.position)


def test_a_tolerance_that_needs_steps_below_h_min_stops_with_one_line_naming_tol():
    with pytest.raises(InstabilityError, match=r"raise integrator.tol") as info:
        run({"name": "adaptive-newmark", "tol": 1e-14, "h_min": 0.01})
    assert "\n" not in str(info.value)


def test_parameters_are_validated_with_the_key_named():
    with pytest.raises(FoldframeError, match="integrator.tol"):
        spec({"name": "adaptive-newmark", "tol": -1.0})
