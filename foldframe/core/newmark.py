"""`NewmarkIntegrator`: the Newmark scheme (paper eq. 8-10), explicit for ``beta = 0``.

One step from positions ``x``, velocities ``v`` and accelerations ``a = F/M``::

    x_new  = x + dt v + dt^2/2 a                    (eq. 9 with beta = 0)
    v_pred = v + dt (1 - gamma) a
    a_new  = F(x_new, v_pred) / M                    (forces see the predicted velocity)
    v_new  = v_pred + dt gamma a_new                 (eq. 10)

With ``gamma = 0`` this is the paper's corner (forces at ``(x_n, v_n)``), with
``gamma = 1/2`` the central-difference / velocity-Verlet scheme.  Damping forces
read ``v_pred``, which makes the scheme explicit for any ``gamma``; the stability
bound in :mod:`foldframe.core.stability` is derived for exactly this update.

It is the core's built-in integrator, registered as ``"newmark"`` (the spec's
default) and the one :class:`~foldframe.core.simulation.Simulation` uses when given none.
The implicit family (``beta > 0``) is the ``implicit-newmark`` plugin.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from numba import njit
from pydantic import field_validator

from foldframe.errors import InstabilityError
from foldframe.core.integrator_api import ExplicitIntegrator, StepContext
from foldframe.core.plugin_api import Params, param

if TYPE_CHECKING:
    from foldframe.core.stability import StabilityReport
    from foldframe.core.state import State


@njit(cache=True)
def predict_kernel(x: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, gamma: float,
                   x_new: np.ndarray, v_pred: np.ndarray) -> None:
    """x_new = x + dt v + dt^2/2 a; v_pred = v + dt (1 - gamma) a. All (n_vertices, 3)."""
    half_dt2 = 0.5 * dt * dt
    w = dt * (1.0 - gamma)
    for i in range(x.shape[0]):
        for k in range(3):
            x_new[i, k] = x[i, k] + dt * v[i, k] + half_dt2 * a[i, k]
            v_pred[i, k] = v[i, k] + w * a[i, k]


@njit(cache=True)
def force_velocity_kernel(v_pred: np.ndarray, a: np.ndarray, restricted: np.ndarray, dt: float, gamma: float,
                          out: np.ndarray) -> None:
    """The velocity forces read with ``damping_velocity = "forward-euler"``: ``v + dt a`` =
    ``v_pred + dt gamma a`` (restricted vertices: ``v_pred``, which the constraint set). (n_vertices, 3)."""
    w = dt * gamma
    for i in range(v_pred.shape[0]):
        for k in range(3):
            out[i, k] = v_pred[i, k] if restricted[i] else v_pred[i, k] + w * a[i, k]


@njit(cache=True)
def take_restricted_kernel(x_old: np.ndarray, x_new: np.ndarray, restricted: np.ndarray, dt: float,
                           v_pred: np.ndarray) -> None:
    """For vertices a constraint moved: velocity consistent with the position taken."""
    inv_dt = 1.0 / dt
    for i in range(x_old.shape[0]):
        if restricted[i]:
            for k in range(3):
                v_pred[i, k] = (x_new[i, k] - x_old[i, k]) * inv_dt


@njit(cache=True)
def correct_kernel(force: np.ndarray, mass: np.ndarray, v_pred: np.ndarray, dt: float, gamma: float,
                   a: np.ndarray, v: np.ndarray) -> None:
    """a = F / m; v = v_pred + dt gamma a. force, v_pred, a, v: (n_vertices, 3); mass: (n_vertices,)."""
    w = dt * gamma
    for i in range(force.shape[0]):
        inv_m = 1.0 / mass[i]
        for k in range(3):
            a[i, k] = force[i, k] * inv_m
            v[i, k] = v_pred[i, k] + w * a[i, k]


class NewmarkParams(Params):
    beta: float = param(0.0, "", "Newmark beta; this integrator is the explicit scheme, beta = 0 "
                        "(beta > 0: name = 'implicit-newmark')", ge=0, le=0.5)
    gamma: float = param(0.5, "", "Newmark gamma (0 = the paper's corner, 0.5 = central difference)", ge=0, le=1)
    rest_update: Literal["before-forces", "after-step"] = param(
        "before-forces", "", "when growth and plasticity update the rest state: between the move and the force "
        "evaluation (second order with the springs' step-average plasticity) or after the step, as the paper "
        "(first order: the next step starts from forces of the old rest state)")
    damping_velocity: Literal["predictor", "forward-euler"] = param(
        "predictor", "", "the velocity velocity-dependent forces (damping) read in a step: Newmark's predictor "
        "v + dt (1 - gamma) a (first order in the damping; the widest stable damping window) or v + dt a "
        "(second order; a narrower window, so a smaller largest stable dt)")

    @field_validator("beta")
    @classmethod
    def _explicit_only(cls, beta: float) -> float:
        if beta != 0.0:
            raise ValueError("'newmark' is the explicit scheme (beta = 0); for beta > 0 use "
                             "name = 'implicit-newmark'")
        return beta


class NewmarkIntegrator(ExplicitIntegrator):
    """Explicit Newmark integrator (``beta = 0``, any ``gamma`` in [0, 1]): the paper's scheme.

    ``beta > 0`` needs a linear solve per step: that is the ``implicit-newmark``
    integrator; asking this one for it is a clear error rather than a silent fallback.
    """

    name = "newmark"
    Params = NewmarkParams

    def __init__(self, beta: float = 0.0, gamma: float = 0.5, rest_update: str = "before-forces",
                 damping_velocity: str = "predictor") -> None:
        if beta != 0.0:
            raise InstabilityError(f"integrator.beta = {beta}: 'newmark' is the explicit scheme (beta = 0); "
                                   "set beta = 0, or use the 'implicit-newmark' integrator for beta > 0")
        if not 0.0 <= gamma <= 1.0:
            raise InstabilityError(f"integrator.gamma = {gamma}: expected a value in [0, 1]")
        super().__init__(NewmarkParams(beta=beta, gamma=gamma, rest_update=rest_update,
                                       damping_velocity=damping_velocity))
        self.beta = beta
        self.gamma = gamma
        self.lam = 1.0 if damping_velocity == "forward-euler" and gamma != 0.0 else None
        """``v + lam dt a`` is what the damping reads (None: the predictor, ``1 - gamma``)"""
        self.calls_rest_update = rest_update == "before-forces"
        self._x_new: np.ndarray | None = None
        self._x_old: np.ndarray | None = None
        self._v_pred: np.ndarray | None = None

    @classmethod
    def from_params(cls, params: NewmarkParams) -> "NewmarkIntegrator":
        return cls(beta=params.beta, gamma=params.gamma, rest_update=params.rest_update,
                   damping_velocity=params.damping_velocity)

    def allocate(self, n_vertices: int) -> None:
        """Buffers for ``x_new``, ``x_old``, ``v_pred``: (n_vertices, 3) float64 each."""
        self._x_new = np.zeros((n_vertices, 3))
        self._x_old = np.zeros((n_vertices, 3))
        self._v_pred = np.zeros((n_vertices, 3))

    def setup(self, ctx: StepContext) -> None:
        n = ctx.state.position.shape[0]
        if self._x_new is None or self._x_new.shape[0] != n:
            self.allocate(n)

    def propose(self, state: "State", dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Write the proposed move; return ``(x_old, x_new)`` buffers, (n_vertices, 3) each."""
        np.copyto(self._x_old, state.position)
        predict_kernel(state.position, state.velocity, state.acceleration, dt, self.gamma,
                       self._x_new, self._v_pred)
        return self._x_old, self._x_new

    def accept(self, state: "State", dt: float) -> None:
        """Take the (possibly restricted) move: positions, and velocities forces will see."""
        if state.restricted.any():
            take_restricted_kernel(self._x_old, self._x_new, state.restricted, dt, self._v_pred)
        np.copyto(state.position, self._x_new)
        if self.lam is None:
            np.copyto(state.velocity, self._v_pred)
        else:
            force_velocity_kernel(self._v_pred, state.acceleration, state.restricted, dt, self.gamma, state.velocity)

    def finish(self, state: "State", dt: float) -> None:
        """After forces were summed at the new positions: accelerations and velocities."""
        correct_kernel(state.force, state.mass, self._v_pred, dt, self.gamma,
                       state.acceleration, state.velocity)

    def check_stability(self, ctx: StepContext, dt: float) -> "StabilityReport":
        """The spectral bound of this explicit step on the mesh (docs/model.md, "Stability")."""
        from foldframe.core.stability import explicit_newmark_report

        return explicit_newmark_report(ctx.forces, ctx.state, dt, self.gamma, self.lam)
