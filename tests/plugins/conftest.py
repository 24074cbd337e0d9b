"""Shared helpers for the plugin tests: small perturbed meshes and finite differences.

Tests get them through fixtures (``make_state``, ``mechanics``) rather than by importing
this module, so they do not depend on how pytest names conftest modules.
"""
from __future__ import annotations

from types import SimpleNamespace
from typing import Callable

import numpy as np
import pytest
import trimesh

from foldframe.core.scene import Scene
from foldframe.core.state import State
from foldframe.core.surface import Surface


def build_state(subdivisions: int = 2, seed: int = 0, jitter: float = 0.1, rest_jitter: float = 0.1,
                radius: float = 10.0, regions: dict[str, np.ndarray] | None = None,
                density: float = 1.0) -> State:
    """A State on an icosphere of ``radius`` mm whose vertices are moved by up to ``jitter``
    mean edge lengths and whose rest lengths are scaled by up to ``1 +- rest_jitter``
    (so springs carry forces), with random velocities; everything seeded."""
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    vertices = np.array(mesh.vertices)
    edge = mesh.edges_unique_length.mean()
    vertices += jitter * edge * rng.uniform(-1.0, 1.0, vertices.shape)
    surface = Surface.from_arrays(vertices, mesh.faces)
    state = State.initial(Scene(surface=surface, regions=regions or {}), density=density)
    state.rest_edge_length *= 1.0 + rest_jitter * rng.uniform(-1.0, 1.0, surface.n_edges)
    state.rest_hinge_length *= 1.0 + rest_jitter * rng.uniform(-1.0, 1.0, surface.n_edges)
    state.velocity[:] = rng.normal(size=state.velocity.shape)
    return state


def forces_of(plugin, state: State) -> np.ndarray:
    """The force ``plugin`` adds at the state's current positions, (n_vertices, 3)."""
    state.force[:] = 0.0
    plugin.add_force(state)
    return state.force.copy()


def numeric_gradient(energy: Callable[[], float], x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference gradient of ``energy()`` with respect to the array ``x``, changed in place."""
    grad = np.empty_like(x)
    flat, gflat = x.reshape(-1), grad.reshape(-1)
    for k in range(flat.size):
        keep = flat[k]
        flat[k] = keep + h
        up = energy()
        flat[k] = keep - h
        down = energy()
        flat[k] = keep
        gflat[k] = (up - down) / (2 * h)
    return grad


def numeric_hessian(plugin, state: State, h: float = 1e-6) -> np.ndarray:
    """Symmetrised (3n, 3n) Hessian of ``plugin``'s energy: minus the central difference of its forces."""
    x = state.position.reshape(-1)
    n3 = x.size
    hessian = np.empty((n3, n3))
    for k in range(n3):
        keep = x[k]
        x[k] = keep + h
        up = forces_of(plugin, state).reshape(-1)
        x[k] = keep - h
        down = forces_of(plugin, state).reshape(-1)
        x[k] = keep
        hessian[:, k] = -(up - down) / (2 * h)
    return 0.5 * (hessian + hessian.T)


def largest_mass_normalised_eigenvalue(hessian: np.ndarray, mass: np.ndarray) -> float:
    """max |lambda| of M^-1/2 H M^-1/2 (the squared highest angular frequency, 1/time^2)."""
    scale = 1.0 / np.sqrt(np.repeat(mass, 3))
    return float(np.max(np.abs(np.linalg.eigvalsh(scale[:, None] * hessian * scale[None, :]))))


def gershgorin_bound(plugin, state: State) -> float:
    """The core's bound on w_max^2 from ``plugin.add_stiffness``: max_i 2 row_i / m_i."""
    rows = np.zeros(state.surface.n_vertices)
    plugin.add_stiffness(state, rows)
    return float(np.max(2.0 * rows / state.mass))


def net_torque(x: np.ndarray, f: np.ndarray) -> np.ndarray:
    return np.cross(x, f).sum(axis=0)


@pytest.fixture
def make_state() -> Callable[..., State]:
    """:func:`build_state`: ``make_state(subdivisions=2, seed=0, jitter=0.1, rest_jitter=0.1, ...)``."""
    return build_state


@pytest.fixture
def mechanics() -> SimpleNamespace:
    """Finite-difference and momentum helpers: forces_of, numeric_gradient, numeric_hessian,
    largest_mass_normalised_eigenvalue, gershgorin_bound, net_torque."""
    return SimpleNamespace(forces_of=forces_of, numeric_gradient=numeric_gradient,
                           numeric_hessian=numeric_hessian,
                           largest_mass_normalised_eigenvalue=largest_mass_normalised_eigenvalue,
                           gershgorin_bound=gershgorin_bound, net_torque=net_torque)


@pytest.fixture
def state() -> State:
    """A 162-vertex perturbed icosphere with perturbed rest lengths and random velocities."""
    return build_state()
