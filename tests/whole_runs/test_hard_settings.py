"""Hard settings either run to the end with finite output or stop at once naming the bound."""
import numpy as np
import pytest

from foldframe.errors import FoldframeError
from foldframe.experiments.experiment import build_simulation
from foldframe.experiments.spec_loader import spec_from_dict


def spec(integrator=None, bending=None, damping=None, t_end=5.0, subdivisions=3):
    return spec_from_dict({
        "scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions}},
        "time": {"t_end": t_end, "dt": 0.05, "snapshot_every": t_end},
        "integrator": integrator or {"name": "newmark", "gamma": 0.5},
        "forces": {"elasticity": {}, "bending": bending or {}, "logistic-growth": {},
                   "damping": damping if damping is not None else {}},
        "constraints": {"skull": {"mode": "static"}, "self-intersection": {}},
    }, "stability-map")


def test_bending_100_times_elasticity_is_refused_by_the_explicit_scheme_naming_the_bound():
    # on the default 10,242-vertex scene: Kb = 100 raises w_max above 2 / dt
    with pytest.raises(FoldframeError, match=r"w_max dt < 2 .*dt < [0-9.]+") as info:
        build_simulation(spec(bending={"Kb": 100.0}, subdivisions=5))
    assert "\n" not in str(info.value)


def test_bending_100_times_elasticity_runs_with_the_implicit_scheme():
    sim = build_simulation(spec(integrator={"name": "implicit-newmark"}, bending={"Kb": 100.0}, subdivisions=5))
    sim.state.position += 0.01 * np.random.default_rng(0).normal(size=sim.state.position.shape)
    sim.run(progress=False)
    assert np.isfinite(sim.state.position).all() and sim.diagnose() is None


def test_the_papers_corner_without_damping_is_refused_naming_the_damping_bound():
    with pytest.raises(FoldframeError, match=r"damping c with w_max\^2 dt/2"):
        build_simulation(spec(integrator={"name": "newmark", "gamma": 0.0}, damping={"c": 0.0}))
