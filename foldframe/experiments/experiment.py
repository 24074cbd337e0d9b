"""From a validated :class:`~foldframe.experiments.spec.Spec` to a finished run on disk."""
from __future__ import annotations

import platform
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import foldframe
from foldframe.errors import FoldframeError, SpecError
from foldframe.core.health import HealthLimits
from foldframe.io.run_store import RunWriter, load_checkpoint
from foldframe.core.registry import PluginRegistry, discover
from foldframe.core.scene import Scene
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.experiments.spec import Spec


def build_scene(spec: Spec, base_dir: Path | None = None) -> Scene:
    """The spec's scene: a built-in one (with its params) or the user's files."""
    from foldframe.io.scenes import builtin_scene

    s = spec.scene
    if s.builtin is not None:
        return builtin_scene(s.builtin, **s.params)
    from foldframe.io.scene_files import load_scene

    def resolve(p: str | None) -> Path | None:
        if p is None:
            return None
        path = Path(p)
        return path if path.is_absolute() or base_dir is None else base_dir / path

    return load_scene(resolve(s.surface), resolve(s.mask), resolve(s.regions))


def initial_positions(spec: Spec, scene: Scene) -> np.ndarray:
    """Scene vertices with the spec's initial geometry change (push) and seeded noise, mm."""
    surface = scene.surface
    x = surface.vertices.copy()
    normals = surface.vertex_normals(x)
    if spec.scene.push is not None:
        push = spec.scene.push
        if push.region not in scene.regions:
            raise SpecError(f"scene.push.region = {push.region!r}: no such region in scene '{scene.name}'; "
                            f"known: {', '.join(sorted(scene.regions)) or 'none'}")
        x -= push.depth * region_weight(x, scene.regions[push.region], push.smooth)[:, None] * normals
    if spec.scene.noise > 0:
        rng = np.random.default_rng(spec.seed)
        x += spec.scene.noise * rng.uniform(-1.0, 1.0, len(x))[:, None] * normals
    return x


def region_weight(x: np.ndarray, region: np.ndarray, smooth: float) -> np.ndarray:
    """1 inside the region, falling smoothly to 0 within ``smooth`` mm outside it. (n_vertices,)."""
    from scipy.spatial import cKDTree

    w = region.astype(float)
    if smooth > 0 and region.any() and (~region).any():
        dist, _ = cKDTree(x[region]).query(x[~region])
        s = np.clip(1.0 - dist / smooth, 0.0, 1.0)
        w[~region] = s * s * (3 - 2 * s)
    return w


def build_simulation(spec: Spec, registry: PluginRegistry | None = None, base_dir: Path | None = None,
                     scene: Scene | None = None, positions: np.ndarray | None = None) -> Simulation:
    """Instantiate scene, plugins and integrator, in spec order.

    The integrator is the registry's ``spec.integrator.name`` built from its validated
    parameters (``spec.integrator.params``); the default is the explicit ``newmark``.
    ``scene`` replaces the spec's scene, ``positions`` (n_vertices, 3) mm the start the spec
    would make (its noise and push); the rest state follows the start.
    """
    registry = registry or discover()
    scene = scene or build_scene(spec, base_dir)
    forces = [registry.force(name).cls(registry.force(name).cls.Params(**params))
              for name, params in spec.forces.items()]
    constraints = [registry.constraint(name).cls(registry.constraint(name).cls.Params(**params))
                   for name, params in spec.constraints.items()]
    integrator_cls = registry.integrator(spec.integrator.name).cls
    integrator = integrator_cls.from_params(integrator_cls.Params(**spec.integrator.params))
    ts = TimeSettings(t_end=spec.time.t_end, dt=spec.time.dt, snapshot_every=spec.time.snapshot_every,
                      check_every=spec.time.check_every)
    start = initial_positions(spec, scene) if positions is None else positions
    return Simulation(scene, forces, constraints, integrator, ts, positions=start,
                      density=spec.density, stability=spec.integrator.stability,
                      health=HealthLimits(**spec.health.model_dump()))


@dataclass
class RunResult:
    path: Path
    status: str
    wall_time_s: float


def provenance(spec: Spec, registry: PluginRegistry) -> dict:
    """What the Dataset's attrs record: spec, versions of foldframe and every plugin used, seed."""
    used = {}
    for name in spec.forces:
        info = registry.force(name)
        used[name] = f"{info.distribution} {info.version}"
    for name in spec.constraints:
        info = registry.constraint(name)
        used[name] = f"{info.distribution} {info.version}"
    info = registry.integrator(spec.integrator.name)
    used[f"integrator {spec.integrator.name}"] = f"{info.distribution} {info.version}"
    import numba
    return {
        "title": spec.name,
        "spec": spec.model_dump_json(),
        "seed": spec.seed,
        "foldframe_version": foldframe.__version__,
        "plugin_versions": used,
        "numpy_version": np.__version__,
        "numba_version": numba.__version__,
        "python_version": platform.python_version(),
    }


def run_experiment(spec: Spec, out: str | Path, *, progress: bool = True, resume: bool = False,
                   registry: PluginRegistry | None = None, base_dir: Path | None = None) -> RunResult:
    """Run one spec (no sweep) to ``out``; snapshots are written as they are made.

    With ``resume``, continue from the checkpoint of an earlier, unfinished run in
    ``out``; the final state is the one an uninterrupted run reaches.
    """
    from foldframe.geometry.snapshot_measures import measure_snapshot

    registry = registry or discover()
    sim = build_simulation(spec, registry, base_dir)
    if resume:
        writer = RunWriter.resume(out)
        if writer.attrs.get("status") == "complete":
            return RunResult(Path(out), "complete", float(writer.attrs.get("wall_time_s", 0.0)))
        restore_state(sim, load_checkpoint(out))
    else:
        declared = {name: {"units": var.units, "description": var.description}
                    for plugin in [*sim.forces, *sim.constraints] for name, var in plugin.reports.items()}
        writer = RunWriter(out, provenance(spec, registry), variable_attrs=declared)

    def on_snapshot(state) -> None:
        if resume and state.step == sim_start_step:
            return  # this snapshot is already in the store
        reports: dict[str, float] = {}
        for plugin in [*sim.forces, *sim.constraints]:
            reports.update(plugin.report(state))
        writer.write_snapshot(state, measure_snapshot(state.position, state.surface.faces), reports)

    sim_start_step = sim.state.step
    try:
        sim.run(on_snapshot=on_snapshot, progress=progress)
    except FoldframeError as exc:
        writer.close(status=f"failed: {exc}")
        raise
    except KeyboardInterrupt:
        writer.close(status="interrupted")
        raise
    writer.close(status="complete")
    return RunResult(Path(out), "complete", float(writer.attrs.get("wall_time_s", 0.0)))


def restore_state(sim: Simulation, arrays: dict[str, np.ndarray]) -> None:
    """Put a checkpoint's arrays into the simulation's state (in place, so plugins keep their views)."""
    state = sim.state
    for name, value in arrays.items():
        if name in ("t", "step"):
            continue
        target = state.get(name) if (name in state.extra or hasattr(state, name)) else None
        if target is None:
            state.extra[name] = value.copy()
        else:
            np.copyto(target, value)
    state.step = int(arrays["step"])
    state.t = float(arrays["t"])
    for plugin in [*sim.forces, *sim.constraints]:
        plugin.restored(state)
