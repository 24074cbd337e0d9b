"""Blow-up detection: each cause named with the spec setting of its limit; the limits come from the spec."""
import numpy as np
import pytest

from foldframe.errors import FoldframeError
from foldframe.experiments.experiment import build_simulation
from foldframe.core.health import HealthLimits, diagnose
from foldframe.experiments.spec_loader import spec_from_dict

EDGES = np.array([[0, 1], [1, 2]])
REST = np.array([1.0, 1.0])


def line(x, v=None):
    x = np.asarray(x, float)
    return diagnose(x, np.zeros_like(x) if v is None else np.asarray(v, float), EDGES, REST, dt=0.1, mean_edge=1.0)


def test_a_healthy_state_has_no_diagnosis():
    assert line([[0, 0, 0], [1, 0, 0], [2, 0, 0]]) is None


def test_each_cause_has_its_kind_and_names_its_limit():
    nan = line([[0, 0, 0], [np.nan, 0, 0], [2, 0, 0]])
    assert nan.kind == "non-finite"
    fast = line([[0, 0, 0], [1, 0, 0], [2, 0, 0]], v=[[0, 0, 0], [0, 5.0, 0], [0, 0, 0]])
    assert fast.kind == "runaway" and "vertex 1" in str(fast) and "health.max_step_fraction = 0.25" in str(fast)
    squeezed = line([[0, 0, 0], [0.2, 0, 0], [1.2, 0, 0]])
    assert squeezed.kind == "crumpled" and "edge 0" in str(squeezed) and "health.min_stretch = 0.333" in str(squeezed)
    stretched = line([[0, 0, 0], [1, 0, 0], [5, 0, 0]])
    assert stretched.kind == "crumpled" and "edge 1" in str(stretched) and "health.max_stretch = 3" in str(stretched)


def test_limits_are_the_specs():
    x = np.array([[0, 0, 0], [0.2, 0, 0], [1.2, 0, 0]], float)
    assert diagnose(x, np.zeros_like(x), EDGES, REST, 0.1, 1.0, HealthLimits(min_stretch=0.1)) is None
    spec = spec_from_dict({"scene": {"builtin": "fetal22", "params": {"subdivisions": 3}},
                           "health": {"min_stretch": 0.1, "max_stretch": 5.0},
                           "forces": {"elasticity": {}}}, "health")
    sim = build_simulation(spec)
    assert sim.health == HealthLimits(max_step_fraction=0.25, max_stretch=5.0, min_stretch=0.1)


def test_a_bad_limit_is_one_line_naming_the_key():
    with pytest.raises(FoldframeError, match="health.min_stretch") as info:
        spec_from_dict({"health": {"min_stretch": 1.5}}, "health")
    assert "\n" not in str(info.value)
