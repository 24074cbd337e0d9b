"""Fixtures for the plugin tests, built on the public helpers of :mod:`foldframe.testing`.

Tests get them through fixtures (``make_state``, ``mechanics``, ``state``) rather than by
importing this module, so they do not depend on how pytest names conftest modules.
"""
from __future__ import annotations

from types import SimpleNamespace
from typing import Callable

import pytest

from foldframe import testing
from foldframe.core.state import State


@pytest.fixture
def make_state() -> Callable[..., State]:
    """:func:`foldframe.testing.make_state`: ``make_state(subdivisions=2, seed=0, jitter=0.1, rest_jitter=0.1, ...)``."""
    return testing.make_state


@pytest.fixture
def mechanics() -> SimpleNamespace:
    """Finite-difference and momentum helpers of :mod:`foldframe.testing`: forces_of, numeric_gradient,
    numeric_hessian, largest_mass_normalised_eigenvalue, gershgorin_bound, net_torque."""
    return SimpleNamespace(forces_of=testing.forces_of, numeric_gradient=testing.numeric_gradient,
                           numeric_hessian=testing.numeric_hessian,
                           largest_mass_normalised_eigenvalue=testing.largest_mass_normalised_eigenvalue,
                           gershgorin_bound=testing.gershgorin_bound, net_torque=testing.net_torque)


@pytest.fixture
def state() -> State:
    """A 162-vertex perturbed icosphere with perturbed rest lengths and random velocities."""
    return testing.make_state()
