"""The `adaptive-newmark` integrator: explicit Newmark sub-steps of a size chosen by an error estimate.

The spec's ``time.dt`` becomes the macro step (snapshots and ``t`` stay on its grid); inside
it the integrator takes explicit Newmark sub-steps ``h`` (the ``newmark`` integrator's own
step, constraints and all, with the plugins' ``update(state, h)`` between the move and the
forces), so the rest state follows the mechanics sub-step by sub-step as in a fixed-step run.
A rejected sub-step rolls back every state array (and tells the plugins, ``restored``).

Step size
---------
* **Error estimate** (Zienkiewicz & Xie, "A simple error estimator and adaptive time
  stepping procedure for dynamic analysis", Earthquake Eng. Struct. Dyn. 20, 1991): the
  local displacement error of Newmark's step is ``(beta - 1/6) h^2 (a_new - a_old)``, here
  ``h^2 / 6 |a_new - a_old|``, measured as the RMS over the vertices no constraint
  restricted (a restricted vertex's motion is the constraint's, not the integrator's).
* **Control**: a sub-step with ``err > tol`` is rejected (positions, velocities,
  accelerations restored) and retried smaller; after each sub-step
  ``h <- h * clip(safety (tol / err)^(1/3), shrink, grow)`` (the estimate is O(h^3)), and no
  growth on the sub-step after a rejection (Hairer, Norsett & Wanner, Solving ODEs I, II.4).
* **Stability cap**: ``h <= stability_fraction * dt_stable``, with ``dt_stable`` the largest
  stable explicit step for the mesh's *measured* top rates (:func:`foldframe.core.stability.measured_rates`,
  Lanczos on the force plugins' stiffness and damping), re-measured every ``remeasure_every``
  units of model time.  The error estimate alone would let a step sit just above the bound
  while the nonlinear springs keep the blow-up small, which folds the surface wrongly
  (explicit dt = 0.25 gives GI 1.165 against 1.124 on the default scene, unseen by the
  blow-up checks); the cap is what keeps it out of that regime.
* ``h`` never leaves ``[h_min, dt]``; a sub-step wanted below ``h_min`` stops the run naming
  ``tol`` and ``h_min``.

What it carries between macro steps (the next ``h``, the cap, the model time of its last
measurement, whether the last try was rejected) lives in ``state.extra``, so a resumed run continues exactly.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numba import njit

from foldframe.plugin import InstabilityError, Integrator, Params, StepContext, Variable, hookimpl, param, stages
from foldframe.core.newmark import NewmarkIntegrator
from foldframe.core.stability import measured_stable_dt


@njit(cache=True)
def local_error_kernel(a_new: np.ndarray, a_old: np.ndarray, restricted: np.ndarray, h: float) -> float:
    """RMS over unrestricted vertices of ``h^2/6 |a_new - a_old|``, mm.

    a_new, a_old : (n_vertices, 3) mm/time^2; restricted : (n_vertices,) bool.
    """
    total = 0.0
    count = 0
    for i in range(a_new.shape[0]):
        if restricted[i]:
            continue
        for k in range(3):
            d = a_new[i, k] - a_old[i, k]
            total += d * d
        count += 1
    if count == 0:
        return 0.0
    return h * h / 6.0 * math.sqrt(total / count)


class AdaptiveNewmarkParams(Params):
    gamma: float = param(0.5, "", "Newmark gamma of the explicit sub-steps (0.5 = central difference)", ge=0, le=1)
    tol: float = param(1e-5, "mm", "local displacement error allowed per sub-step (RMS over free vertices)", gt=0)
    h_start: float = param(0.05, "time", "first sub-step (then set by the controller)", gt=0)
    h_min: float = param(1e-4, "time", "smallest sub-step; below it the run stops", gt=0)
    safety: float = param(0.9, "", "controller safety factor", gt=0, le=1)
    grow: float = param(2.0, "", "largest growth of h from one sub-step to the next", gt=1)
    shrink: float = param(0.2, "", "largest shrink of h from one sub-step to the next", gt=0, lt=1)
    stability_fraction: float = param(0.9, "dt_stable", "h at most this fraction of the measured stable step",
                                      gt=0, le=1)
    remeasure_every: float = param(50.0, "time", "model time between measurements of the stable step", gt=0)


class AdaptiveNewmark(Integrator):
    """Explicit Newmark sub-steps inside each ``time.dt``, sized by an error estimate and capped by
    the measured stability bound (see the module docstring)."""

    name = "adaptive-newmark"
    Params = AdaptiveNewmarkParams
    explicit: ClassVar[bool] = False
    calls_rest_update = True
    # sub-steps, each an explicit Newmark step, some after a measurement of the stable step (force sums)
    stage_order = (((stages.FORCES,), stages.CONSTRAIN, stages.REST_UPDATE, stages.FORCES),)
    provides = {
        "adaptive_h": Variable(("one",), "time", "the next sub-step the controller will try"),
        "adaptive_h_stable": Variable(("one",), "time", "the measured stable explicit step (0: not measured)"),
        "adaptive_measured_at": Variable(("one",), "time", "model time of the last stability measurement"),
        "adaptive_rejected_last": Variable(("one",), "", "1 when the last sub-step tried was rejected"),
    }

    def setup(self, ctx: StepContext) -> None:
        state, p = ctx.state, self.params
        n = state.position.shape[0]
        # each sub-step updates the rest state between its move and its forces (second order)
        self._newmark = NewmarkIntegrator(gamma=p.gamma, rest_update="before-forces")
        self._newmark.setup(ctx)
        self._h = state.extra["adaptive_h"]
        self._h[0] = p.h_start
        self._h_stable = state.extra["adaptive_h_stable"]
        self._measured_at = state.extra["adaptive_measured_at"]
        self._measured_at[0] = -np.inf
        self._rejected_last = state.extra["adaptive_rejected_last"]
        self._saved = {name: np.empty_like(array) for name, array in state.arrays().items()}
        self._last_h = p.h_start
        self.stats = {"substeps": 0, "rejected": 0, "measurements": 0, "h_smallest": math.inf, "h_largest": 0.0,
                      "limited_by_stability": 0}

    def stability_note(self) -> str:
        return ("adaptive-newmark: sub-steps inside time.dt, each at most "
                f"{self.params.stability_fraction:g} of the measured stable step (re-measured every "
                f"{self.params.remeasure_every:g} time units); the blow-up checks still run")

    def move_time(self, dt: float) -> float:
        return min(dt, self._last_h)

    def _measure(self, ctx: StepContext, t_now: float) -> None:
        """Measure the mesh's top rates now (model time ``t_now``) and set the stable sub-step."""
        self._h_stable[0] = measured_stable_dt(ctx, self.params.gamma, 10.0)[0]
        self._measured_at[0] = t_now
        self.stats["measurements"] += 1
        if self._h_stable[0] < self.params.h_min:
            fix = ("gamma = 0 needs damping: add the 'damping' force or use integrator.gamma = 0.5"
                   if self.params.gamma == 0.0 else "soften the springs or use the 'implicit-newmark' integrator")
            raise InstabilityError(f"adaptive-newmark: at t = {t_now:g} the measured stable step "
                                   f"{self._h_stable[0]:.3g} is below integrator.h_min = {self.params.h_min:g}; {fix}")

    def _save(self, state) -> None:
        """Every state array (mechanics, rest state, plugins' arrays): a rejected sub-step has
        already updated the rest state, so all of it is rolled back."""
        for name, buffer in self._saved.items():
            np.copyto(buffer, state.get(name))

    def _restore(self, ctx: StepContext) -> None:
        state = ctx.state
        for name, buffer in self._saved.items():
            np.copyto(state.get(name), buffer)
        for plugin in [*ctx.forces, *ctx.constraints]:
            plugin.restored(state)

    def step(self, ctx: StepContext, dt: float) -> None:
        state, p, stats = ctx.state, self.params, self.stats
        t_start = state.t
        done = 0.0
        while dt - done > 1e-9 * dt:
            t_now = t_start + done
            if t_now - self._measured_at[0] >= p.remeasure_every - 1e-9 or self._h_stable[0] <= 0.0:
                self._measure(ctx, t_now)
            cap = p.stability_fraction * self._h_stable[0]
            wanted = min(self._h[0], cap)
            stats["limited_by_stability"] += int(self._h[0] > cap)
            h = min(wanted, dt - done)
            if dt - done - h < 0.25 * h:  # no sliver of a last sub-step: split what is left in two
                h = dt - done if dt - done <= wanted else 0.5 * (dt - done)
            self._save(state)
            self._newmark.step(ctx, h)
            err = local_error_kernel(state.acceleration, self._saved["acceleration"], state.restricted, h)
            factor = p.grow if err == 0.0 else min(p.grow, max(p.shrink, p.safety * (p.tol / err) ** (1 / 3)))
            if err > p.tol:
                self._restore(ctx)
                stats["rejected"] += 1
                self._rejected_last[0] = 1.0
                self._h[0] = h * factor
                if self._h[0] < p.h_min:
                    raise InstabilityError(
                        f"adaptive-newmark: at t = {t_now:g} the error estimate {err:.3g} mm needs a sub-step below "
                        f"integrator.h_min = {p.h_min:g}; raise integrator.tol (now {p.tol:g} mm) or lower h_min")
                continue
            done += h
            self._last_h = h
            stats["substeps"] += 1
            stats["h_smallest"] = min(stats["h_smallest"], h)
            stats["h_largest"] = max(stats["h_largest"], h)
            if self._rejected_last[0]:  # no growth right after a rejection (Hairer, Norsett & Wanner II.4)
                factor = min(factor, 1.0)
                self._rejected_last[0] = 0.0
            if h >= wanted * (1 - 1e-9):  # a step cut short by the macro step says nothing about the next h
                self._h[0] = max(h * factor, p.h_min)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [AdaptiveNewmark]
