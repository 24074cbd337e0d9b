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
from numba import njit, prange
from pydantic import field_validator

from foldframe.core import threads as _threads  # noqa: F401  (sets GOMP_SPINCOUNT before numba starts its threads)
from foldframe.errors import InstabilityError
from foldframe.core.integrator_api import ExplicitIntegrator
from foldframe.core.step_context import StepContext
from foldframe.core.plugin_api import Params, param

if TYPE_CHECKING:
    from foldframe.core.stability import StabilityReport
    from foldframe.core.state import State


@njit(cache=True)
def predict_in_place_kernel(x: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, gamma: float,
                            x_old: np.ndarray, force: np.ndarray) -> None:
    """In one pass: x_old = x; x <- x + dt v + dt^2/2 a; v <- v + dt (1 - gamma) a; force <- 0 (for
    the step's force sum: zeroed here, beside the other rows, it costs a quarter of a pass of its own).
    All (n_vertices, 3) float64, C-contiguous; ``x`` and ``v`` are updated in place (a flat loop:
    the compiler vectorises it, a 2-d loop over k < 3 it does not)."""
    half_dt2 = 0.5 * dt * dt
    w = dt * (1.0 - gamma)
    xf, vf, af, xo, ff = x.reshape(-1), v.reshape(-1), a.reshape(-1), x_old.reshape(-1), force.reshape(-1)
    for j in range(xf.shape[0]):
        xo[j] = xf[j]
        xf[j] = xf[j] + dt * vf[j] + half_dt2 * af[j]
        vf[j] = vf[j] + w * af[j]
        ff[j] = 0.0


@njit(cache=True, parallel=True)
def predict_in_place_parallel_kernel(x: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, gamma: float,
                                     x_old: np.ndarray, force: np.ndarray) -> None:
    """:func:`predict_in_place_kernel` over numba's threads (the same results: no reductions)."""
    half_dt2 = 0.5 * dt * dt
    w = dt * (1.0 - gamma)
    for i in prange(x.shape[0]):  # 2-d: under parallel=True a reshape inside the kernel is a copy
        for k in range(3):
            x_old[i, k] = x[i, k]
            x[i, k] = x[i, k] + dt * v[i, k] + half_dt2 * a[i, k]
            v[i, k] = v[i, k] + w * a[i, k]
            force[i, k] = 0.0


@njit(cache=True)
def take_restricted_kernel(x_old: np.ndarray, x_new: np.ndarray, restricted: np.ndarray, dt: float,
                           v_pred: np.ndarray) -> None:
    """For vertices a constraint moved: the velocity consistent with the position taken,
    ``v_pred = (x_new - x_old) / dt``; the others are not read.  (n_vertices, 3); restricted (n_vertices,) bool."""
    inv_dt = 1.0 / dt
    for i in range(x_old.shape[0]):
        if restricted[i]:
            for k in range(3):
                v_pred[i, k] = (x_new[i, k] - x_old[i, k]) * inv_dt


@njit(cache=True)
def accept_forward_euler_kernel(x_old: np.ndarray, restricted: np.ndarray, a: np.ndarray, dt: float,
                                gamma: float, position: np.ndarray, velocity: np.ndarray,
                                v_pred: np.ndarray) -> None:
    """After :func:`predict_in_place_kernel` and the constraints, with ``damping_velocity =
    "forward-euler"``: keep the predictor in ``v_pred`` (a restricted vertex's: ``(position - x_old) / dt``)
    and give the forces ``velocity = v_pred + dt gamma a`` (= ``v + dt a``; restricted: ``v_pred``).
    (n_vertices, 3); restricted (n_vertices,) bool."""
    inv_dt = 1.0 / dt
    w = dt * gamma
    for i in range(x_old.shape[0]):
        if restricted[i]:
            for k in range(3):
                v_pred[i, k] = (position[i, k] - x_old[i, k]) * inv_dt
                velocity[i, k] = v_pred[i, k]
        else:
            for k in range(3):
                v_pred[i, k] = velocity[i, k]
                velocity[i, k] = v_pred[i, k] + w * a[i, k]


def _correct(force: np.ndarray, mass: np.ndarray, v_pred: np.ndarray, dt: float, gamma: float,
             a: np.ndarray, v: np.ndarray) -> None:
    """a = F / m; v = v_pred + dt gamma a. force, v_pred, a, v: (n_vertices, 3); mass: (n_vertices,).
    ``v_pred`` may be ``v`` (the update in place)."""
    w = dt * gamma
    for i in prange(force.shape[0]):
        inv_m = 1.0 / mass[i]
        for k in range(3):
            a[i, k] = force[i, k] * inv_m
            v[i, k] = v_pred[i, k] + w * a[i, k]


correct_kernel, correct_parallel_kernel = _threads.serial_and_parallel(_correct)
"""The correction on one thread and over numba's threads (bitwise the same)."""


PARALLEL_MIN_VERTICES = _threads.PARALLEL_MIN_VERTICES
"""Smallest mesh on which the node kernels run over numba's threads
(:data:`foldframe.core.threads.PARALLEL_MIN_VERTICES`)."""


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
        self._x_old: np.ndarray | None = None
        self._v_pred: np.ndarray | None = None

    @classmethod
    def from_params(cls, params: NewmarkParams) -> "NewmarkIntegrator":
        return cls(beta=params.beta, gamma=params.gamma, rest_update=params.rest_update,
                   damping_velocity=params.damping_velocity)

    def allocate(self, n_vertices: int) -> None:
        """Buffers for ``x_old`` and (``damping_velocity = "forward-euler"``) ``v_pred``: (n_vertices, 3) float64."""
        self._x_old = np.zeros((n_vertices, 3))
        self._v_pred = np.zeros((n_vertices, 3)) if self.lam is not None else None

    def setup(self, ctx: StepContext) -> None:
        n = ctx.state.position.shape[0]
        if self._x_old is None or self._x_old.shape[0] != n:
            self.allocate(n)

    @staticmethod
    def parallel(n_vertices: int) -> bool:
        """Whether the node kernels run over numba's threads: with more than one thread and at
        least :data:`PARALLEL_MIN_VERTICES` vertices (below, starting the threads costs more than
        they save).  Both variants give bitwise the same results."""
        return _threads.node_kernels_parallel(n_vertices, PARALLEL_MIN_VERTICES)

    @property
    def zeroes_force(self) -> bool:
        """True: :meth:`propose` zeroes ``state.force`` (not in a subclass that writes its own ``propose``)."""
        return type(self).propose is NewmarkIntegrator.propose

    def propose(self, state: "State", dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Move ``state.position`` to the proposal in place and return ``(x_old, x_new)``,
        (n_vertices, 3) each: ``x_old`` the integrator's copy of the positions before the move,
        ``x_new`` is ``state.position`` itself.  The same pass writes the predictor ``v_pred`` into
        ``state.velocity`` and zeroes ``state.force`` (:attr:`zeroes_force`)."""
        x, v, a = state.position, state.velocity, state.acceleration
        kernel = predict_in_place_parallel_kernel if self.parallel(x.shape[0]) else predict_in_place_kernel
        kernel(x, v, a, dt, self.gamma, self._x_old, state.force)
        return self._x_old, x

    def accept(self, state: "State", dt: float) -> None:
        """The positions are taken (the constraints restricted them in place): restricted vertices
        get the velocity consistent with the move taken, ``(x_new - x_old) / dt``; with
        ``damping_velocity = "forward-euler"`` the others get ``v + dt a``."""
        if self.lam is None:
            if state.restricted.any():  # numpy's scan of the flags costs a fifth of the kernel's loop
                take_restricted_kernel(self._x_old, state.position, state.restricted, dt, state.velocity)
        else:
            accept_forward_euler_kernel(self._x_old, state.restricted, state.acceleration, dt, self.gamma,
                                        state.position, state.velocity, self._v_pred)

    def finish(self, state: "State", dt: float) -> None:
        """After forces were summed at the new positions: accelerations and velocities."""
        v_pred = state.velocity if self.lam is None else self._v_pred
        kernel = correct_parallel_kernel if self.parallel(v_pred.shape[0]) else correct_kernel
        kernel(state.force, state.mass, v_pred, dt, self.gamma, state.acceleration, state.velocity)

    def check_stability(self, ctx: StepContext, dt: float) -> "StabilityReport":
        """The spectral bound of this explicit step on the mesh (docs/model.md, "Stability")."""
        from foldframe.core.stability import explicit_newmark_report

        return explicit_newmark_report(ctx.forces, ctx.state, dt, self.gamma, self.lam)
