"""The paper yardstick is the paper model's force physics: a run of it ends where the forces-only
paper simulation ends."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.errors import SpecError
from foldframe.studies import paper_yardstick
from foldframe.studies.paper_yardstick import PaperYardstick, paper_parameters
from foldframe.studies.simulations import build_paper_simulation

STEPS = 300
"""Enough for growth to stretch every spring and the dashpots to act (t = 15, the surface moves 0.3 mm)."""


@pytest.fixture(scope="module")
def runs():
    """The forces-only paper simulation (hypotheses/base.toml's forces, 642 vertices) and the hand
    loop from its start, both stepped :data:`STEPS` times."""
    sim = build_paper_simulation(3, {})
    start = sim.state.position.copy()
    hand = PaperYardstick(sim)
    for _ in range(STEPS):
        sim.step()
        hand.step()
    return sim, hand, start


def test_the_hand_loop_ends_where_the_simulation_ends(runs):
    sim, hand, start = runs
    state = sim.state
    assert np.abs(state.position - start).max() > 0.1  # mm: the growing surface moved
    assert np.abs(state.velocity).max() > 1e-3
    for name in ("position", "velocity", "acceleration", "mass", "rest_edge_length", "rest_hinge_length"):
        ours, theirs = getattr(hand, name), getattr(state, name)
        assert np.abs(ours - theirs).max() <= 1e-12 * np.abs(theirs).max(), name
    assert hand.size[0] == pytest.approx(state.growth[0], rel=1e-15)


def test_the_comparison_would_see_a_missing_dashpot():
    sim = build_paper_simulation(3, {})
    hand = PaperYardstick(sim)
    hand.params["c"] = 0.0
    for _ in range(50):
        sim.step()
        hand.step()
    assert np.abs(hand.velocity - sim.state.velocity).max() > 1e-6 * np.abs(sim.state.velocity).max()


def test_the_hand_loop_steps_a_copy_and_leaves_the_simulation_alone():
    sim = build_paper_simulation(3, {})
    start = sim.state.position.copy()
    hand = PaperYardstick(sim)
    for _ in range(5):
        hand.step()
    assert np.array_equal(sim.state.position, start) and not np.array_equal(hand.position, start)


def test_a_paper_model_the_loop_was_not_written_for_is_refused(monkeypatch):
    model = paper_yardstick.paper_model()
    model["forces"]["damping"]["mode"] = "absolute"
    monkeypatch.setattr(paper_yardstick, "paper_model", lambda: model)
    with pytest.raises(SpecError, match="damping.mode = 'absolute': the paper yardstick is written for 'relative'"):
        paper_parameters(0.05)
