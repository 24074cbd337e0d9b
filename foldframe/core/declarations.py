"""Plugins' declared variables, checked when a simulation is built (as xarray-simlab's intents).

Each plugin declares the state variables it ``reads`` and ``writes`` and the arrays it
``provides`` (:class:`~foldframe.core.variables.Variable`: dims, units, dtype).  Before any
plugin's ``setup``, :func:`check_declarations` refuses, in one line naming the plugin and the
variable:

* a variable read that no one has: neither the core nor a plugin listed earlier (or the plugin
  itself) provides it;
* a variable written that does not exist;
* two plugins writing one variable that is not declared ``shared``;
* a force plugin writing ``position``, ``velocity`` or ``acceleration`` (forces add into ``force``);
* a plugin listed before one it must follow (``runs_after``), or without it;
* one name provided twice, or a provided name that is a core variable.

:func:`allocate_provided` then makes every provided array from its dims, filled with its
``fill``, in ``state.extra``, so checkpoints hold it and the output records its declaration.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from foldframe.core.variables import CORE_EXTRA_VARIABLES, CORE_VARIABLES, KINEMATIC, STEP_VARIABLES, Variable
from foldframe.errors import PluginError

if TYPE_CHECKING:
    from foldframe.core.state import State

CORE_NAMES: dict[str, Variable] = {**CORE_VARIABLES, **CORE_EXTRA_VARIABLES, **STEP_VARIABLES}
"""Every variable the core itself has."""


def check_declarations(plugins: Sequence, integrator=None) -> dict[str, Variable]:
    """Check the declarations of ``plugins`` (forces then constraints, in spec order) and of the
    ``integrator``; return every variable of the run (core and provided) by name."""
    variables: dict[str, Variable] = dict(CORE_NAMES)
    provider: dict[str, str] = {}
    everyone = [*plugins, *([integrator] if integrator is not None else [])]
    for plugin in everyone:  # what each provides, so any plugin may write what another provides
        for name, var in getattr(plugin, "provides", {}).items():
            if name in CORE_NAMES:
                raise PluginError(f"plugin '{plugin.name}' provides '{name}', which is a core variable: rename it")
            if name in provider:
                raise PluginError(f"plugins '{provider[name]}' and '{plugin.name}' both provide '{name}'")
            provider[name] = plugin.name
            variables[name] = var
    names = [p.name for p in plugins]
    available = set(CORE_NAMES)
    writer: dict[str, str] = {}
    for index, plugin in enumerate(plugins):
        available |= set(getattr(plugin, "provides", {}))
        for before in getattr(plugin, "runs_after", ()):
            if before not in names:
                raise PluginError(f"plugin '{plugin.name}' needs '{before}' in the run, listed before it")
            if names.index(before) > index:
                raise PluginError(f"plugin '{plugin.name}' must be listed after '{before}' in the spec")
        for name in plugin.reads:
            if name not in available:
                source = (f"it is provided by '{provider[name]}', listed after '{plugin.name}'" if name in provider
                          else "no core variable and no plugin in this run provides it")
                raise PluginError(f"plugin '{plugin.name}' reads '{name}': {source}")
        for name in plugin.writes:
            if name not in variables:
                raise PluginError(f"plugin '{plugin.name}' writes '{name}': no core variable and no plugin in this "
                                  "run provides it")
            if name in KINEMATIC and getattr(plugin, "kind", "") == "force":
                raise PluginError(f"force plugin '{plugin.name}' writes '{name}': forces add into 'force'; only "
                                  "constraints and integrators change positions and velocities")
            if name in writer and writer[name] != plugin.name and not variables[name].shared:
                raise PluginError(f"plugins '{writer[name]}' and '{plugin.name}' both write '{name}', which is not "
                                  "shared: one variable, one writer")
            writer.setdefault(name, plugin.name)
    return variables


VOLUME_DIMS = ("node", "tet", "i3", "j3")
"""The dims only a volumetric scene has."""


def shape_of(var: Variable, state: "State") -> tuple[int, ...] | None:
    """The array shape of ``var``'s dims on ``state``'s mesh and mask (None for voxel dims in a
    scene without a mask: the plugin then has nothing to keep)."""
    surface = state.surface
    sizes = {"vertex": surface.n_vertices, "edge": len(surface.edges), "face": surface.n_faces, "xyz": 3, "one": 1}
    volume = state.scene.volume
    if volume is not None:  # a volume's arrays: per node (the surface's vertices first), per tet, 3x3 tensors
        sizes.update(node=volume.n_nodes, tet=volume.n_tets, i3=3, j3=3)
    mask = state.scene.mask
    if mask is not None:
        sizes.update(zip(("i", "j", "k"), mask.labels.shape))
    elif set(var.dims) & {"i", "j", "k"}:
        return None
    try:
        return tuple(sizes[d] for d in var.dims)
    except KeyError as exc:
        if exc.args[0] in VOLUME_DIMS:
            raise PluginError(f"a plugin of this run keeps an array per {exc.args[0]}: it needs a volumetric scene, and "
                              f"scene '{state.scene.name}' is a surface only (give [scene] mesh = \"FILE.mesh\")") from None
        known = ", ".join(sizes)
        raise PluginError(f"a provided variable has dim {exc.args[0]!r}, which this run does not have "
                          f"(known: {known})") from None


def allocate_provided(state: "State", variables: dict[str, Variable]) -> None:
    """Make every provided array of ``variables`` in ``state.extra`` (kept if already there)."""
    for name, var in variables.items():
        if name in CORE_NAMES or name in state.extra or var.dims == ("time",):
            continue
        shape = shape_of(var, state)
        if shape is not None:
            state.extra[name] = np.full(shape, var.fill, dtype=var.dtype)


def setup_plugins(state: "State", plugins: Sequence, integrator=None) -> dict[str, Variable]:
    """What a simulation does before its first step, for ``plugins`` (forces then constraints, in
    spec order) on ``state``: check the declarations, allocate the provided arrays, then every
    plugin's ``setup``.  Returns every variable of the run by name.  (The integrator's own setup
    needs a step context and is the simulation's to call.)"""
    variables = check_declarations(plugins, integrator)
    allocate_provided(state, variables)
    for plugin in plugins:
        plugin.setup(state)
    return variables
