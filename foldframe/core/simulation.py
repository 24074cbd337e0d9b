"""`Simulation`: one run of the model, in the stages of :mod:`foldframe.core.stages`.

The Simulation is the :class:`~foldframe.core.integrator_api.StepContext` the integrator
works in: it owns the force sum (:meth:`Simulation.sum_forces`) and the constraint
manager (:meth:`Simulation.constrain`); the integrator plugin decides how often to
call them within a step.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from foldframe.core import stages
from foldframe.core.declarations import setup_plugins
from foldframe.core.fusion.passes import Fusion
from foldframe.core.health import Diagnosis, HealthLimits, diagnose
from foldframe.core.hookspecs import hookimpl
from foldframe.core.registry import plugin_manager
from foldframe.core.integrator_api import Integrator
from foldframe.core.newmark import NewmarkIntegrator
from foldframe.core.plugin_api import Constraint, Force, Plugin
from foldframe.core.scene import Scene
from foldframe.core.stability import StabilityReport, measured_stable_dt, uneven_edges_note, with_measured_bound
from foldframe.core.state import State
from foldframe.errors import ConstraintError, InstabilityError


@dataclass(frozen=True)
class TimeSettings:
    """Model time of a run (docs/model.md: one paper iteration = one time unit = 1/dt steps).

    t_end : model time at the end, time units
    dt : step, time units
    snapshot_every : model time between snapshots (a multiple of dt)
    check_every : steps between blow-up checks
    """

    t_end: float = 200.0
    dt: float = 0.05
    snapshot_every: float = 10.0
    check_every: int = 20

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))

    @property
    def steps_per_snapshot(self) -> int:
        return max(1, int(round(self.snapshot_every / self.dt)))


SnapshotCallback = Callable[[State], None]
STABILITY_POLICIES = ("error", "measured", "off")
"""What the start-of-run check of the explicit family does (:mod:`foldframe.core.stability`)."""
MEASURED_RECHECK_EVERY = 50.0
"""Model time between re-measurements of the stable step under the ``"measured"`` policy."""


def _is_base_no_op(call: Callable) -> bool:
    """Whether the bound method ``call`` is :meth:`Plugin.update` or :meth:`Force.fused_update` as the
    base classes define them (they do nothing)."""
    return getattr(call, "__func__", None) in (Plugin.update, Force.fused_update)


def surface_label(scene: Scene) -> str:
    """``"FILE: "`` naming where the scene's surface came from, for errors about its start ("" for arrays)."""
    source = scene.surface.source
    return "" if source == "arrays" else f"{source}: "


class Simulation:
    """Forces, constraints and an integrator acting on a :class:`State`.

    Construction runs every plugin's ``setup`` (forces first, then constraints, each in
    the order given), checks that the start satisfies every constraint, computes the
    initial accelerations, sets up the integrator (default: explicit
    :class:`~foldframe.core.newmark.NewmarkIntegrator`) and, for the explicit family,
    checks the stability bound (``stability = "error"`` stops with the bound named when
    Gershgorin's fails; ``"measured"`` only when the measured one fails too, and
    re-measures during the run; ``"off"`` skips: no check at all, for studying blow-ups).  For other
    integrators :attr:`stability` stays None and :attr:`stability_note` says why.
    """

    def __init__(self, scene: Scene, forces: Sequence[Force], constraints: Sequence[Constraint] = (),
                 integrator: Integrator | None = None, time_settings: TimeSettings = TimeSettings(),
                 *, positions: np.ndarray | None = None, density: float = 1.0, stability: str = "error",
                 health: HealthLimits = HealthLimits(), fuse: bool = True) -> None:
        if time_settings.dt <= 0:
            raise InstabilityError(f"time.dt = {time_settings.dt}: the time step must be positive")
        if time_settings.t_end < 0:
            raise InstabilityError(f"time.t_end = {time_settings.t_end}: expected a non-negative end time")
        self.scene = scene
        self.forces = list(forces)
        self.constraints = list(constraints)
        self.integrator = integrator or NewmarkIntegrator()
        self.time = time_settings
        self.health = health
        self.state = State.initial(scene, density=density, positions=positions)
        self.state.extra["rest_updates"] = np.zeros(1, dtype=np.int64)  # declared in CORE_EXTRA_VARIABLES
        self.mean_edge = self.state.surface.mean_edge_length(self.state.position)
        # a volume's growth lives in its tets, not in the surface's rest lengths: its surface edges
        # are not held to them (the crumple check), only its motion is checked
        self._health_edges = self.state.surface.edges if scene.volume is None else np.empty((0, 2), np.int64)
        self.timings: dict[str, list[float]] | None = None
        self._timer: StageTimer | None = None
        self._observers = plugin_manager()
        self._observed = False
        self._inner_seconds = 0.0
        self.variables = setup_plugins(self.state, [*self.forces, *self.constraints], self.integrator)
        """Every variable of the run, core and provided, by name (checked declarations)."""
        self.fusion = Fusion(self.forces, self.state, enabled=fuse, others=self.constraints)
        """The fused passes over element sets (:mod:`foldframe.core.fusion.passes`); ``fuse = False``: none."""
        self._own_forces = [force for force in self.forces if force not in self.fusion]
        self._plugins = [*self.forces, *self.constraints]
        self._plugins_reversed = self._plugins[::-1]
        self._update_calls = [p.fused_update if p in self.fusion else p.update for p in self._plugins]
        self._update_calls_reversed = self._update_calls[::-1]
        # unobserved steps skip the updates a plugin left as the base class's no-op (a Python call each)
        self._active_calls = [call for call in self._update_calls if not _is_base_no_op(call)]
        self._active_calls_reversed = self._active_calls[::-1]
        for constraint in self.constraints:
            problem = constraint.check(self.state, self.state.surface_position)
            if problem:
                raise ConstraintError(f"{surface_label(scene)}the start violates constraint '{constraint.name}': "
                                      f"{problem}")
        self.sum_forces()
        np.divide(self.state.force, self.state.mass[:, None], out=self.state.acceleration)
        self.integrator.setup(self)
        self.stability: StabilityReport | None = None
        self.stability_note = ""
        self.time_step_note = ""
        """How ``time.dt`` was chosen, when it was (:meth:`set_time_step`)."""
        self._recheck_measured = False
        self._measured_at = self.state.t
        if stability not in STABILITY_POLICIES:
            raise InstabilityError(f"integrator.stability = {stability!r}: expected one of {STABILITY_POLICIES}")
        if stability != "off":
            if self.integrator.explicit:
                self.stability = self._start_check(stability)
            else:
                self.stability_note = self.integrator.stability_note()

    # -- the step context the integrator works in (the stages of foldframe.core.stages) ---------
    def sum_forces(self, zeroed: bool = False) -> None:
        """Stage ``forces``: zero ``state.force`` (unless ``zeroed``: the integrator's predictor did);
        every force plugin adds its force: the fused passes first (:mod:`foldframe.core.fusion.passes`),
        then the plugins on their own, in spec order."""
        self._sum_forces(False, True, zeroed)

    def _sum_forces(self, do_update: bool, forward: bool, zeroed: bool) -> None:
        """The passes first: with ``do_update`` they finish this step's rest update (the rest lengths
        they grow and relax), which a plugin on its own may read in its ``add_force``."""
        state = self.state
        if not zeroed:
            state.force.fill(0.0)
        if self._observed:
            self._observed_stage(stages.FORCES, self.fusion.passes,
                                 lambda fused: fused.run(state, do_update, forward, True), prefix="pass:")
            self._observed_stage(stages.FORCES, self._own_forces, lambda force: force.add_force(state))
            return
        self.fusion.run(state, do_update, forward, True)
        for force in self._own_forces:
            force.add_force(state)

    def constrain(self, x_old: np.ndarray, x_new: np.ndarray) -> int:
        """Stage ``constrain``: clear ``state.restricted``; every constraint, in spec order,
        restricts ``x_new`` (n_vertices, 3) mm in place.  Returns the sum of their counts.

        Constraints act on the outer surface: in a volumetric scene they get the surface's rows of
        ``x_old`` and ``x_new`` (views of the first ``n_surface`` nodes), the interior moves freely."""
        state = self.state
        state.restricted.fill(False)
        n = state.n_surface
        if x_new.shape[0] != n:
            x_old, x_new = x_old[:n], x_new[:n]
        if self._observed:
            return self._observed_stage(stages.CONSTRAIN, self.constraints,
                                        lambda c: c.restrict(state, x_old, x_new) or 0)
        moved = 0
        for constraint in self.constraints:
            moved += constraint.restrict(state, x_old, x_new) or 0
        return moved

    def update_rest_state(self, dt: float) -> None:
        """Stage ``rest-update``: every plugin's ``update(state, dt)``, forces first, then
        constraints, in spec order on odd calls (the first, the third, ...) and in the reverse
        order on even ones; the fused passes' per-element updates in the same order.

        Plasticity and growth both change the rest lengths and do not commute (relaxing towards
        the current length, then scaling, is not scaling, then relaxing); one fixed order is a
        first-order splitting error however accurate each update is, alternating the order
        cancels it over two steps (docs/speed_vs_error.md)."""
        forward = self._plugin_updates(dt)
        if self._observed:
            self._observed_stage(stages.REST_UPDATE, self.fusion.passes,
                                 lambda fused: fused.run(self.state, True, forward, False), prefix="pass:")
            return
        self.fusion.run(self.state, True, forward, False)

    def update_and_sum_forces(self, dt: float, zeroed: bool = False) -> None:
        """:meth:`update_rest_state` then :meth:`sum_forces` at the same positions, with the fused
        passes' per-element updates run inside their force pass (one pass, not two)."""
        self._sum_forces(True, self._plugin_updates(dt), zeroed)

    def _plugin_updates(self, dt: float) -> bool:
        """The plugins' own part of the rest-state update; True when this update runs in spec order."""
        plugins = self._update_order()
        forward = plugins is self._plugins
        if self._observed:
            calls = self._update_calls if forward else self._update_calls_reversed
            self._observed_stage(stages.REST_UPDATE, plugins, lambda plugin: calls[plugins.index(plugin)](self.state, dt))
        else:
            for call in self._active_calls if forward else self._active_calls_reversed:
                call(self.state, dt)
        return forward

    def _update_order(self) -> list:
        """The plugins in this update's order; counts the update (``state.extra["rest_updates"]``,
        so checkpoints and a sub-stepping integrator's roll-back keep the parity)."""
        count = self.state.extra["rest_updates"]
        count[0] += 1
        return self._plugins_reversed if count[0] % 2 == 0 else self._plugins

    # -- observers ------------------------------------------------------------------------------
    def observe(self, observer: object) -> None:
        """Register ``observer`` (an object with ``foldframe_stage_done`` hook implementations,
        :mod:`foldframe.core.hookspecs`): from now on every plugin call of every stage is timed and
        reported to it.  Without observers a step calls no hook and reads no clock."""
        self._observers.register(observer)
        self._observed = True

    @contextmanager
    def observers_paused(self) -> Iterator[None]:
        """Steps taken inside call no observer hook and read no clock, as with no observers (they
        stay registered and are called again after); what a timing of whole steps needs."""
        observed, self._observed = self._observed, False
        try:
            yield
        finally:
            self._observed = observed

    def _observed_stage(self, stage: str, plugins: Sequence, call: Callable, prefix: str = "") -> int:
        clock, hook = time.perf_counter, self._observers.hook.foldframe_stage_done
        total = 0
        for plugin in plugins:
            started = clock()
            total += call(plugin) or 0
            seconds = clock() - started
            self._inner_seconds += seconds
            hook(simulation=self, stage=stage, name=prefix + plugin.name, seconds=seconds)
        return total

    # -- one step -----------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one step of ``dt``: the integrator's step, then, unless the integrator calls it
        itself, the rest-state update (:mod:`foldframe.core.stages`)."""
        state, dt = self.state, self.time.dt
        if self._observed:
            self._inner_seconds = 0.0
            started = time.perf_counter()
            self.integrator.step(self, dt)
            self._observers.hook.foldframe_stage_done(
                simulation=self, stage=stages.INTEGRATOR, name=self.integrator.name,
                seconds=time.perf_counter() - started - self._inner_seconds)
        else:
            self.integrator.step(self, dt)
        if not self.integrator.calls_rest_update:
            self.update_rest_state(dt)
        state.step += 1
        state.t = state.step * dt

    def timed_step(self) -> None:
        """:meth:`step` with each component timed into :attr:`timings` (seconds per step):
        ``force:NAME`` and ``constraint:NAME`` (summed over the calls within the step),
        ``integrator`` (the rest of the integrator's step) and ``update:NAME``."""
        if self._timer is None:
            self._timer = StageTimer()
            self.observe(self._timer)
        if self.timings is None:
            self.timings = {}
        self._timer.start_step()
        self.step()
        for key, value in self._timer.step_seconds.items():
            self.timings.setdefault(key, []).append(value)

    # -- checks -------------------------------------------------------------------------------
    def _start_check(self, policy: str) -> StabilityReport:
        """Gershgorin first (microseconds); only when it fails, the measured bound (Lanczos)."""
        report = self.check_stability()
        if report.stable:
            return report
        report = with_measured_bound(report, self)
        if policy == "error" or not report.stable_measured:
            raise InstabilityError(report.explain() + uneven_edges_note(self.state.position, self.state.surface.edges))
        self._recheck_measured = True
        return report

    def set_time_step(self, dt: float, stability: str) -> None:
        """Run with the step ``dt`` (chosen after construction, from a measurement of this state:
        ``time.dt = "auto"``), and make the start-of-run check of ``stability`` at it."""
        from dataclasses import replace

        self.time = replace(self.time, dt=dt)
        if stability != "off" and self.integrator.explicit:
            self.stability = self._start_check(stability)

    def _recheck_measured_bound(self) -> None:
        """Under the ``"measured"`` policy, with dt past Gershgorin's bound: the measured bound again,
        every :data:`MEASURED_RECHECK_EVERY` of model time (at snapshots), since a stiffening mesh
        lowers it.  Refuses to go on, naming the new bound, before the run turns to garbage."""
        state = self.state
        if not self._recheck_measured or state.t - self._measured_at < MEASURED_RECHECK_EVERY - 1e-9:
            return
        self._measured_at = state.t
        dt_max = measured_stable_dt(self, self.stability.gamma, 4.0 * max(self.time.dt, 1.0), self.stability.lam)[0]
        if self.time.dt > dt_max:
            raise self._fail(f"the mesh stiffened: the measured stable step is now {dt_max:.3g} < time.dt = "
                             f"{self.time.dt:g} (integrator.stability = 'measured'); lower time.dt or use the "
                             "'adaptive-newmark' integrator")

    def check_stability(self) -> StabilityReport | None:
        """The integrator's start-of-run stability bound at the current state (docs/model.md, "Stability");
        None for integrators outside the explicit family."""
        return self.integrator.check_stability(self, self.time.dt)

    def diagnose(self) -> Diagnosis | None:
        """The cause if the run has blown up now (``str()`` of it is one line), else None."""
        s = self.state
        return diagnose(s.position, s.velocity, self._health_edges, s.rest_edge_length,
                        self.integrator.move_time(self.time.dt), self.mean_edge, self.health)

    def _fail(self, cause: "Diagnosis | str") -> InstabilityError:
        """The one-line error for a run stopped by ``cause``: for an unstable-looking step the
        bound (measured now, if the start check did not run), for a crumpled mesh what to change."""
        kind = getattr(cause, "kind", "")
        checked = self.stability is not None and (self.stability.stable or self.stability.stable_measured)
        if kind == "crumpled" and (checked or not self.integrator.explicit):
            # the step passed its bound: the mesh, not the step, is what gave way
            advice = ("; the step passed its stability bound, so the mesh no longer resolves the folds: refine "
                      "the mesh, slow the growth, or widen the health limit named")
        elif self.integrator.explicit:
            report = self.stability or self.check_stability()
            advice = (f"; explicit step dt = {self.time.dt:g}, Gershgorin bound w_max = {report.w_max:.3g} 1/time "
                      f"(amplification {report.amplification:.6f} per step"
                      f"{'' if self.stability is not None else ' at this state'}): lower time.dt, or use the "
                      "'adaptive-newmark' or 'implicit-newmark' integrator")
        else:
            advice = f"; integrator '{self.integrator.name}' (no explicit step bound applies)"
        return InstabilityError(f"stopped at t = {self.state.t:g} (step {self.state.step}): {cause}{advice}; "
                                "nothing after the last good snapshot was written")

    # -- a whole run --------------------------------------------------------------------------
    def run(self, on_snapshot: SnapshotCallback | None = None, progress: bool = True,
            n_steps: int | None = None) -> State:
        """Run to ``t_end`` (or ``n_steps`` more steps), calling ``on_snapshot(state)`` at t = 0 and
        every ``snapshot_every``; raises :class:`InstabilityError` on blow-up, after which
        only snapshots taken before it exist."""
        total = self.time.n_steps - self.state.step if n_steps is None else n_steps
        every_snap = self.time.steps_per_snapshot
        check = max(1, self.time.check_every)
        bar = _progress_bar(total, self.time, enabled=progress, start_t=self.state.t)
        try:
            if on_snapshot is not None and self.state.step % every_snap == 0:
                self._snapshot(on_snapshot)
            for _ in range(total):
                self.step()
                k = self.state.step
                is_snap = k % every_snap == 0 or k == self.time.n_steps
                if k % check == 0 or is_snap:
                    cause = self.diagnose()
                    if cause:
                        raise self._fail(cause)
                if is_snap:
                    self._recheck_measured_bound()
                if is_snap and on_snapshot is not None:
                    self._snapshot(on_snapshot)
                bar.update(self.state.t)
        finally:
            bar.close()
        return self.state

    def _snapshot(self, on_snapshot: SnapshotCallback) -> None:
        cause = self.diagnose()
        if cause:
            raise self._fail(cause)
        on_snapshot(self.state)


class StageTimer:
    """An observer that sums each plugin's time per step: keys ``force:NAME``, ``constraint:NAME``,
    ``update:NAME`` and ``integrator`` (s), reset by :meth:`start_step`."""

    PREFIX = {stages.FORCES: "force:", stages.CONSTRAIN: "constraint:", stages.REST_UPDATE: "update:"}

    def __init__(self) -> None:
        self.step_seconds: dict[str, float] = {}

    def start_step(self) -> None:
        self.step_seconds = {}

    @hookimpl
    def foldframe_stage_done(self, simulation, stage: str, name: str, seconds: float) -> None:
        key = "integrator" if stage == stages.INTEGRATOR else self.PREFIX[stage] + name
        self.step_seconds[key] = self.step_seconds.get(key, 0.0) + seconds


class _progress_bar:
    """A tqdm bar in model time: shows t, steps per second and the time left."""

    def __init__(self, total_steps: int, ts: TimeSettings, enabled: bool, start_t: float) -> None:
        self.bar = None
        self.last_t = start_t
        if enabled and total_steps > 0:
            from tqdm.auto import tqdm

            total = round(start_t + total_steps * ts.dt, 6)
            # decimals that show the end's first two digits: 200 -> 0, 1 -> 1, 0.1 -> 2 (the time, one more)
            decimals = max(0, 1 - math.floor(math.log10(total))) if total > 0 else 1
            self.bar = tqdm(total=total, initial=round(start_t, 6), unit="t", desc="model time", dynamic_ncols=True,
                            bar_format=f"{{desc}}: {{n:.{decimals + 1}f}}/{{total:.{decimals}f}} |{{bar}}| "
                                       "{elapsed}<{remaining} {postfix}")
            self.steps_per_t = 1.0 / ts.dt
            self.t0 = time.perf_counter()
            self.start_t = start_t
            self.next_refresh = 0.0

    def update(self, t: float) -> None:
        if self.bar is None:
            return
        now = time.perf_counter()
        if now < self.next_refresh:
            return
        self.next_refresh = now + 0.2
        self.bar.update(t - self.last_t)
        self.last_t = t
        rate = (t - self.start_t) * self.steps_per_t / max(now - self.t0, 1e-9)
        self.bar.set_postfix_str(f"{rate:,.0f} steps/s", refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.update(self.last_t - self.bar.n if self.last_t > self.bar.n else 0)
            self.bar.close()
