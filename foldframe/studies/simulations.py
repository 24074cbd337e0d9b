"""The studies' simulations: the paper model, its minimal subset, the continuum preset and the
paper forces with chosen components, all on the default scene and from validated specs.

Every study builds its runs here, so that a row of `foldframe bench` and a study of the docs
that name the same model run the same spec.
"""
from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from foldframe.experiments.paper_model import hypotheses_dir, paper_forces, paper_model

if TYPE_CHECKING:
    from foldframe.core.registry import PluginRegistry
    from foldframe.core.scene import Scene
    from foldframe.core.simulation import Simulation

VERTEX_ORDER = {"vertex_order": "as-built"}
"""The default scene's vertex order for every row of `foldframe bench` (``--vertex-order``; the
yardsticks run on the same mesh as the model)."""

CONTINUUM_SPEC = ("continuum", "base.toml")
"""The continuum preset's spec, under :func:`foldframe.experiments.paper_model.hypotheses_dir`."""

SI = "self-intersection"
"""The self-intersection constraint's name; ``SI_KEY`` is its ``timed_step`` component."""
SI_KEY = f"constraint:{SI}"


def stable_dt(subdivisions: int) -> float:
    """The paper's dt = 0.05 up to 5 subdivisions, halved per finer level: halving the edge length
    quarters the masses and doubles w_max, so the explicit bound w_max dt < 2 halves too."""
    return 0.05 * 2.0 ** min(0, 5 - subdivisions)


def minimal_params() -> dict[str, float]:
    """The minimal model's parameters, read from the paper model (hypotheses/base.toml): ``Kc``,
    ``Kb`` (force/mm), ``tau_ce``, ``tau_cb``, ``dt`` (time), ``c`` (1/time); today 1, 5, 1000, 1000, 0.05, 0.5."""
    model = paper_model()
    forces = model["forces"]
    return {"Kc": float(forces["elasticity"]["Kc"]), "Kb": float(forces["bending"]["Kb"]),
            "tau_ce": float(forces["elasticity"]["tau_ce"]), "tau_cb": float(forces["bending"]["tau_cb"]),
            "c": float(forces["damping"]["c"]), "dt": float(model["time"]["dt"])}


def build_from_tables(subdivisions: int, forces: dict, constraints: dict, dt: float,
                      extra: dict | None = None) -> "Simulation":
    """A simulation of the spec tables ``forces`` and ``constraints`` (and the top-level tables in
    ``extra``: integrator, health, density) on the default scene at ``subdivisions``, in the vertex
    order of :data:`VERTEX_ORDER`, explicit Newmark unless ``extra`` names another integrator."""
    from foldframe.core.registry import discover
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.spec_loader import spec_from_dict

    data = {"scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions, **VERTEX_ORDER}},
            "time": {"dt": dt, "snapshot_every": 200 * dt}, "forces": forces, "constraints": constraints}
    data.update(extra or {})
    return build_simulation(spec_from_dict(data, "bench"), discover())


def build_paper_simulation(subdivisions: int, constraints: dict, skull_mode: str = "static") -> "Simulation":
    """The paper's forces (hypotheses/base.toml) with ``constraints`` (those installed; the skull in
    ``skull_mode``) at :func:`stable_dt`."""
    from foldframe.core.registry import discover

    registry = discover()
    cons = {name: dict(p) for name, p in constraints.items() if name in registry.constraints}
    if "skull" in cons:
        cons["skull"]["mode"] = skull_mode
    return build_from_tables(subdivisions, paper_forces(), cons, stable_dt(subdivisions))


def build_minimal_simulation(subdivisions: int, dt: float | None = None) -> "Simulation":
    """The plugins doing what the minimal yardstick (:mod:`foldframe.studies.yardstick`) does: elasticity,
    bending and absolute damping with :func:`minimal_params`, explicit newmark (gamma = 1/2), no growth,
    no constraints."""
    p = minimal_params()
    forces = {"elasticity": {"Kc": p["Kc"], "tau_ce": p["tau_ce"]}, "bending": {"Kb": p["Kb"], "tau_cb": p["tau_cb"]},
              "damping": {"mode": "absolute", "c": p["c"]}}
    return build_from_tables(subdivisions, forces, {}, p["dt"] if dt is None else dt)


def build_continuum_row_simulation(subdivisions: int, constraints: bool = True) -> "Simulation":
    """The continuum preset as the bench's row runs it: hypotheses/continuum/base.toml's forces,
    constraints (``constraints=False``: none), integrator and health on the scene of the other rows
    (no seed noise), its dt (0.05) up to 5 subdivisions and :func:`stable_dt` above."""
    import tomllib

    with (hypotheses_dir().joinpath(*CONTINUUM_SPEC)).open("rb") as fh:
        spec = tomllib.load(fh)
    extra = {key: spec[key] for key in ("integrator", "health", "density") if key in spec}
    dt = min(float(spec["time"]["dt"]), stable_dt(subdivisions))
    return build_from_tables(subdivisions, spec["forces"], spec.get("constraints", {}) if constraints else {},
                             dt, extra)


def continuum_spec_dict(subdivisions: int = 5) -> dict:
    """``hypotheses/continuum/base.toml`` as data (``extends`` resolved), on the default scene at
    ``subdivisions`` (5: 10,242 vertices), with the start-of-run stability check off (a benchmark
    times steps, not the check)."""
    from foldframe.experiments.spec import read_spec_dict

    data = read_spec_dict(hypotheses_dir().joinpath(*CONTINUUM_SPEC))
    data.setdefault("scene", {}).setdefault("params", {})["subdivisions"] = subdivisions
    data.setdefault("integrator", {})["stability"] = "off"
    return data


def build_continuum_simulation(subdivisions: int = 5, constraints: bool = True, fuse: bool = True) -> "Simulation":
    """The continuum preset exactly as its spec reads (seed noise included; ``constraints=False``: its
    forces only; ``fuse=False``: every force plugin runs its own kernels, no fused passes)."""
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.spec_loader import spec_from_dict

    data = continuum_spec_dict(subdivisions)
    if not constraints:
        data["constraints"] = {}
    return build_simulation(spec_from_dict(data, f"continuum bench ({subdivisions} subdivisions)"), fuse=fuse)


def scene_without_mask(scene: "Scene") -> "Scene":
    """The same scene (surface, regions) with no voxel mask: what a surface-only scene names."""
    return replace(scene, mask=None, name=f"{scene.name} without mask")


def build_scope_simulation(subdivisions: int, constraints: dict[str, dict] | None = None,
                           forces: dict[str, dict] | None = None, *, mask: bool = True,
                           positions: np.ndarray | None = None, scene: "Scene | None" = None,
                           registry: "PluginRegistry | None" = None) -> "Simulation":
    """The paper force set (plus ``forces``) and ``constraints`` on the default scene at ``subdivisions``.

    As :func:`build_paper_simulation` (explicit Newmark at :func:`stable_dt`, the spec validated),
    but ``mask=False`` drops the scene's voxel mask and ``positions`` (n_vertices, 3) mm replaces
    the start (the rest state follows it).
    """
    from foldframe.core.registry import discover
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.spec_loader import spec_from_dict
    from foldframe.io.scenes import builtin_scene

    registry = registry or discover()
    dt = stable_dt(subdivisions)
    spec = spec_from_dict({"scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions}},
                           "time": {"dt": dt, "snapshot_every": 200 * dt},
                           "forces": {**paper_forces(), **(forces or {})}, "constraints": constraints or {}},
                          "bench-scope")
    scene = scene or builtin_scene("fetal22", subdivisions=subdivisions)
    if not mask:
        scene = scene_without_mask(scene)
    if positions is None:
        positions = scene.surface.vertices  # the bare start: no noise
    return build_simulation(spec, registry, scene=scene, positions=positions)


def plugin_named(sim: "Simulation", name: str) -> Any:
    """The force or constraint plugin of ``sim`` called ``name``."""
    for plugin in [*sim.forces, *sim.constraints]:
        if plugin.name == name:
            return plugin
    raise KeyError(name)
