"""The paper yardstick: one hand-written numba step of the paper model's force physics, the bench's fair unit.

:func:`paper_step` is what a hand-written simulator of hypotheses/base.toml's forces costs: edge
and hinge springs whose rest lengths relax (exponential step-average plasticity) and grow
(isometric logistic growth: one relative size ``S`` for the whole surface, since every face
grows at the same rate), relative dashpots ``c m_ij`` along every edge and hinge, and one
explicit Newmark step (``beta = 0``, the spec's ``gamma``: central difference), the damping at
Newmark's predicted velocity, the rest state updated between the move and the forces.  No
skull, no self-intersection.

It is written by hand, apart from the plugins (elasticity, bending, damping, logistic growth)
and the core's fused passes, on purpose: it is the yardstick the framework is timed against
(:mod:`foldframe.studies.kernel_steps` is the framework measured against its own kernels).  It
does the same arithmetic, so a run of it and of the forces-only paper simulation end at the same
positions (tests/studies/test_paper_yardstick.py); :mod:`foldframe.studies.yardstick` is the
minimal model's loop, which leaves the dashpots and the growth out.

Three passes over memory a step: predict (positions, velocities; the acceleration array is then
zeroed and sums the forces; the masses grow), one loop over the edges (the edge's length, its
rest length's plasticity and growth, its spring and dashpot; then the same for its hinge),
correct (``a = f / m``, velocities).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from foldframe.errors import SpecError
from foldframe.experiments.paper_model import paper_model

if TYPE_CHECKING:
    from foldframe.core.simulation import Simulation

LENGTH_GUARD = 1e-12
"""A spring shorter than this fraction of its rest length pulls with no force (as the spring plugins')."""

DEFAULTS = {"elasticity": {"form": "length", "plasticity_update": "exponential", "plasticity_lengths": "step-average"},
            "bending": {"form": "length", "plasticity_update": "exponential", "plasticity_lengths": "step-average"},
            "damping": {"mode": "relative", "hinges": True},
            "integrator": {"name": "newmark", "beta": 0.0, "rest_update": "before-forces",
                           "damping_velocity": "predictor"}}
"""The settings of hypotheses/base.toml this loop is written for (the plugins' defaults where the spec
names none): a spec that changes one of them is refused by :func:`paper_parameters`."""


@njit(cache=True, inline="always")
def _rest_length(rest, last, e, d, alpha, factor, plastic_first):
    """Spring ``e``'s rest length after this step's plasticity (towards the mean of its last and
    present length ``d``) and growth (``* factor``), in the order given; ``last[e]`` takes ``d``."""
    r = rest[e]
    if plastic_first:
        r = r + alpha * (0.5 * (d + last[e]) - r)
        r = r * factor
    else:
        r = r * factor
        r = r + alpha * (0.5 * (d + last[e]) - r)
    rest[e] = r
    last[e] = d
    return r


@njit(cache=True, inline="always")
def _spring_and_dashpot(x, v, f, mass, i, j, rest, last, e, k, c, alpha, factor, plastic_first):
    """Pair ``(i, j)``: its rest length updated, then ``-k (d - r) - c m_ij rate`` along ``u_ij``
    added into ``f`` at ``i`` and subtracted at ``j``.

    The velocities and masses are read before the rest lengths are written: the compiler cannot
    tell the arrays apart, so loads after those stores wait for them (measured: the step with them
    read after the stores costs 1.3x as much at 10k vertices, docs/speed.md, "The paper yardstick")."""
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    dvx = v[i, 0] - v[j, 0]
    dvy = v[i, 1] - v[j, 1]
    dvz = v[i, 2] - v[j, 2]
    m_sum = mass[i] + mass[j]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    r = _rest_length(rest, last, e, d, alpha, factor, plastic_first)
    if d > 0.0:
        inv = 1.0 / d
        rate = (dvx * dx + dvy * dy + dvz * dz) * inv
        spring = -k * (d - r) if d > LENGTH_GUARD * r else 0.0
        s = (spring + -c * 0.5 * m_sum * rate) * inv
        f[i, 0] += s * dx
        f[i, 1] += s * dy
        f[i, 2] += s * dz
        f[j, 0] -= s * dx
        f[j, 1] -= s * dy
        f[j, 2] -= s * dz


@njit(cache=True)
def _springs_plastic_first(x, v, f, mass, edges, hinges, rest_e, rest_h, last_e, last_h, kc, kb, c, alpha_e,
                           alpha_h, factor):
    for e in range(edges.shape[0]):
        _spring_and_dashpot(x, v, f, mass, edges[e, 0], edges[e, 1], rest_e, last_e, e, kc, c, alpha_e, factor, True)
        _spring_and_dashpot(x, v, f, mass, hinges[e, 0], hinges[e, 1], rest_h, last_h, e, kb, c, alpha_h, factor,
                            True)


@njit(cache=True)
def _springs_growth_first(x, v, f, mass, edges, hinges, rest_e, rest_h, last_e, last_h, kc, kb, c, alpha_e,
                          alpha_h, factor):
    for e in range(edges.shape[0]):
        _spring_and_dashpot(x, v, f, mass, edges[e, 0], edges[e, 1], rest_e, last_e, e, kc, c, alpha_e, factor, False)
        _spring_and_dashpot(x, v, f, mass, hinges[e, 0], hinges[e, 1], rest_h, last_h, e, kb, c, alpha_h, factor,
                            False)


@njit(cache=True)
def paper_step(x, v, a, mass, edges, hinges, rest_e, rest_h, last_e, last_h, size, kc, kb, c, alpha_e, alpha_h,
               growth_rate, capacity, dt, gamma, plastic_first):
    """One explicit Newmark step (beta = 0) of the paper's forces, in place.

    x (mm), v (mm/time), a (mm/time^2): (n_vertices, 3) float64; mass (n_vertices,) (grows here);
    edges, hinges: (n_edges, 2) int64, row ``e`` of both belonging to edge ``e``; rest_e, rest_h:
    rest lengths (n_edges,) mm; last_e, last_h: the lengths at the last plasticity update (n_edges,)
    mm; size: (1,) the surface's relative size ``S`` (grows here); kc, kb force/mm; c 1/time;
    alpha_e, alpha_h = 1 - exp(-dt / tau); growth_rate (m, 1/time) and capacity (k) of the
    logistic growth; dt time; gamma Newmark's; plastic_first: this step's order of the two rest
    updates (plasticity, then growth; alternated every step by :class:`PaperYardstick`).
    """
    s_old = size[0]
    s_new = capacity / (1.0 + (capacity / s_old - 1.0) * math.exp(-growth_rate * dt))
    g = s_new / s_old  # every face's area factor: masses scale by g, lengths by sqrt(g)
    size[0] = s_new
    factor = math.sqrt(g)
    half_dt2 = 0.5 * dt * dt
    w_pred = dt * (1.0 - gamma)
    w_corr = dt * gamma
    for i in range(x.shape[0]):
        mass[i] *= g
        for k in range(3):
            x[i, k] = x[i, k] + dt * v[i, k] + half_dt2 * a[i, k]
            v[i, k] = v[i, k] + w_pred * a[i, k]
            a[i, k] = 0.0
    if plastic_first:
        _springs_plastic_first(x, v, a, mass, edges, hinges, rest_e, rest_h, last_e, last_h, kc, kb, c, alpha_e,
                               alpha_h, factor)
    else:
        _springs_growth_first(x, v, a, mass, edges, hinges, rest_e, rest_h, last_e, last_h, kc, kb, c, alpha_e,
                              alpha_h, factor)
    for i in range(x.shape[0]):
        inv_m = 1.0 / mass[i]
        for k in range(3):
            a[i, k] = a[i, k] * inv_m
            v[i, k] = v[i, k] + w_corr * a[i, k]


def paper_parameters(dt: float) -> dict[str, float]:
    """:func:`paper_step`'s scalars from hypotheses/base.toml at step ``dt``: ``kc``, ``kb``, ``c``,
    ``alpha_e``, ``alpha_h``, ``growth_rate``, ``capacity``, ``dt``, ``gamma``.  Raises SpecError
    when the spec asks for something this loop does not do (:data:`DEFAULTS`)."""
    model = paper_model()
    forces = model["forces"]
    integrator = model.get("integrator", {})
    for table, settings in DEFAULTS.items():
        given = integrator if table == "integrator" else forces.get(table, {})
        for key, expected in settings.items():
            if given.get(key, expected) != expected:
                raise SpecError(f"hypotheses/base.toml: {table}.{key} = {given[key]!r}: the paper yardstick is "
                                f"written for {expected!r} (foldframe/studies/paper_yardstick.py)")
    if list(forces) != ["elasticity", "bending", "logistic-growth", "damping"]:
        raise SpecError(f"hypotheses/base.toml: forces {list(forces)}: the paper yardstick is written for "
                        "elasticity, bending, logistic-growth, damping")
    e, b, g, dmp = (forces[name] for name in ("elasticity", "bending", "logistic-growth", "damping"))
    return {"kc": float(e["Kc"]), "kb": float(b["Kb"]), "c": float(dmp["c"]),
            "alpha_e": -math.expm1(-dt / float(e["tau_ce"])), "alpha_h": -math.expm1(-dt / float(b["tau_cb"])),
            "growth_rate": float(g["m"]), "capacity": float(g["k"]), "dt": float(dt),
            "gamma": float(integrator.get("gamma", 0.5))}


class PaperYardstick:
    """:func:`paper_step` on private copies of a forces-only paper simulation's state.

    ``simulation`` (from :func:`foldframe.studies.simulations.build_paper_simulation` with no
    constraints, or a run of hypotheses/base.toml's forces) gives the start: positions,
    velocities, accelerations, masses, rest and last lengths, the faces' size (every face the
    same) and the parity of its rest updates; it is not changed.  :meth:`step` advances the copy.
    Attributes ``position``, ``velocity``, ``acceleration``, ``mass``, ``rest_edge_length``,
    ``rest_hinge_length``: (n_vertices, 3), (n_vertices,) or (n_edges,) float64.
    """

    def __init__(self, simulation: "Simulation") -> None:
        s = simulation.state
        surface = s.surface
        if not (np.all(s.growth == s.growth[0]) and np.all(s.growth_rate == s.growth_rate[0])):
            raise SpecError("the paper yardstick grows every face alike; this simulation's faces differ in size or rate")
        self.position, self.velocity = s.position.copy(), s.velocity.copy()
        self.acceleration, self.mass = s.acceleration.copy(), s.mass.copy()
        self.rest_edge_length, self.rest_hinge_length = s.rest_edge_length.copy(), s.rest_hinge_length.copy()
        self.last_edge_length = _lengths(s, "elasticity_last_length", surface.edges)
        self.last_hinge_length = _lengths(s, "bending_last_length", surface.hinges)
        self.size = np.array([float(s.growth[0])])
        self.edges, self.hinges = surface.edges, surface.hinges
        self.params = paper_parameters(simulation.time.dt)
        self.params["growth_rate"] = float(s.growth_rate[0])
        self.n_updates = int(s.extra["rest_updates"][0]) if "rest_updates" in s.extra else 0

    def step(self) -> None:
        """One step of ``dt``; the rest updates' order alternates as the Simulation's does."""
        p = self.params
        paper_step(self.position, self.velocity, self.acceleration, self.mass, self.edges, self.hinges,
                   self.rest_edge_length, self.rest_hinge_length, self.last_edge_length, self.last_hinge_length,
                   self.size, p["kc"], p["kb"], p["c"], p["alpha_e"], p["alpha_h"], p["growth_rate"], p["capacity"],
                   p["dt"], p["gamma"], self.n_updates % 2 == 0)
        self.n_updates += 1


def _lengths(state, name: str, pairs: np.ndarray) -> np.ndarray:
    if name in state.extra:
        return state.extra[name].copy()
    x = state.position
    return np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
