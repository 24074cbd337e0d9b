"""The documented path "a user writes a new force plugin" (docs/write_a_force_plugin.md), end to end.

The example distribution ``docs/examples/foldframe-pressure`` is installed with pip
into a temporary folder (as a user's ``pip install`` would, but without touching
the environment), that folder is put on ``sys.path`` so that ``importlib.metadata``
sees its ``.dist-info``, and the plugin is then found through the ``foldframe``
entry-point group like any third-party plugin.  The tests check the discovery
(name, distribution, version), the mechanics (force = -grad energy, zero net force
and torque, the stability bound) and that the force acts in a run (outward
pressure encloses more volume, inward less), and that the tutorial's spec loads
and runs.
"""
from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from foldframe import Simulation, TimeSettings
from foldframe.errors import SpecError
from foldframe.experiments.experiment import run_experiment
from foldframe.core.registry import discover
from foldframe.core.scene import Scene
from foldframe.io.scenes import builtin_scene
from foldframe.experiments.spec import read_spec_dict
from foldframe.experiments.spec_loader import load_spec, spec_from_dict
from foldframe.core.state import State
from foldframe.core.surface import Surface

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "foldframe-pressure"
EXAMPLE_SPEC = ROOT / "docs" / "examples" / "pressure.toml"
MODULE = "foldframe_pressure"


def pip_install_target(target: Path) -> None:
    """``pip install --no-deps --target TARGET docs/examples/foldframe-pressure``.

    Offline when the build backend (hatchling) is importable here: then the build
    uses this environment (``--no-build-isolation``).  Otherwise pip builds in an
    isolated environment, fetching hatchling from the package index.
    """
    command = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-input", "--disable-pip-version-check",
               "--quiet", "--target", str(target)]
    if importlib.util.find_spec("hatchling") is not None:
        command.append("--no-build-isolation")
    command.append(str(EXAMPLE))
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        how = "offline (--no-build-isolation)" if "--no-build-isolation" in command else \
            "with build isolation (hatchling is not installed here, so pip needs the package index)"
        pytest.fail(f"pip could not install {EXAMPLE} {how}:\n{done.stderr[-2000:]}")


@pytest.fixture(scope="module")
def pressure(tmp_path_factory):
    """The registry with the example plugin installed (module ``foldframe_pressure`` is returned).

    On teardown its folder leaves ``sys.path``, its module leaves ``sys.modules`` and the
    registry is discovered again, so other tests see the plugins they saw before.
    """
    target = tmp_path_factory.mktemp("site")
    pip_install_target(target)
    sys.modules.pop(MODULE, None)
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(target))
        registry = discover(refresh=True)
        module = sys.modules.get(MODULE)
        yield registry, module, target
    sys.modules.pop(MODULE, None)
    discover(refresh=True)


def small_state(seed: int = 0) -> State:
    """A 42-vertex icosphere of radius 10 mm with its vertices jittered (seeded)."""
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=10.0)
    rng = np.random.default_rng(seed)
    vertices = np.array(mesh.vertices) + 0.8 * rng.uniform(-1.0, 1.0, mesh.vertices.shape)
    return State.initial(Scene(surface=Surface.from_arrays(vertices, mesh.faces), regions={}))


def pressure_plugin(registry, state: State, p: float):
    cls = registry.force("pressure").cls
    plugin = cls(cls.Params(p=p))
    plugin.setup(state)
    return plugin


def forces_of(plugin, state: State) -> np.ndarray:
    state.force[:] = 0.0
    plugin.add_force(state)
    return state.force.copy()


# --- discovery -------------------------------------------------------------------------------
def test_found_through_the_entry_point_group(pressure):
    registry, module, target = pressure
    assert "pressure" not in registry.broken
    info = registry.force("pressure")
    assert (info.distribution, info.version, info.kind) == ("foldframe-pressure", "0.1.0", "force")
    assert module is not None and Path(module.__file__).resolve().is_relative_to(target.resolve())  # installed copy
    assert info.cls.Params.model_fields["p"].json_schema_extra["units"] == "force/mm^2"
    assert "elasticity" in registry.forces  # the standard plugins are still there


# --- mechanics on a small mesh ---------------------------------------------------------------
def test_force_is_minus_the_energy_gradient(pressure):
    registry = pressure[0]
    state = small_state()
    plugin = pressure_plugin(registry, state, p=0.37)
    f = forces_of(plugin, state)
    grad = np.empty_like(f)
    x, h = state.position.reshape(-1), 1e-5
    for k in range(x.size):  # central differences of the energy, one coordinate at a time
        keep = x[k]
        x[k] = keep + h
        up = plugin.energy(state)
        x[k] = keep - h
        down = plugin.energy(state)
        x[k] = keep
        grad.reshape(-1)[k] = (up - down) / (2 * h)
    assert np.abs(f + grad).max() <= 1e-6 * np.abs(f).max()


def test_energy_is_minus_p_times_the_enclosed_volume(pressure):
    registry, module, _ = pressure
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    state = State.initial(Scene(surface=Surface.from_arrays(mesh.vertices, mesh.faces), regions={}))
    plugin = pressure_plugin(registry, state, p=0.002)
    assert plugin.energy(state) == pytest.approx(-0.002 * mesh.volume, rel=1e-12)
    assert plugin.report(state)["enclosed_volume"] == pytest.approx(mesh.volume, rel=1e-12)
    assert mesh.volume == pytest.approx(4 / 3 * np.pi * 1000.0, rel=0.02)


@pytest.mark.parametrize("p", [0.01, -0.01])
def test_net_force_and_torque_vanish_and_outward_means_outward(pressure, p):
    registry = pressure[0]
    state = small_state(seed=1)
    f = forces_of(pressure_plugin(registry, state, p), state)
    scale = np.abs(f).max() * len(f)
    assert np.abs(f.sum(axis=0)).max() <= 1e-13 * scale
    torque = np.cross(state.position - state.position.mean(axis=0), f).sum(axis=0)
    assert np.abs(torque).max() <= 1e-12 * scale * 10.0
    radial = np.einsum("ij,ij->i", f, state.position - state.position.mean(axis=0))
    assert np.all(np.sign(radial) == np.sign(p))  # p > 0 pushes every vertex of a sphere outwards


def test_force_adds_into_state_force(pressure):
    registry = pressure[0]
    state = small_state()
    plugin = pressure_plugin(registry, state, p=0.05)
    alone = forces_of(plugin, state)
    state.force[:] = 1.0
    plugin.add_force(state)
    np.testing.assert_allclose(state.force, alone + 1.0, rtol=0, atol=1e-15)


def test_stiffness_rows_bound_the_highest_frequency(pressure):
    """The Gershgorin rows of add_stiffness bound the largest |eigenvalue| of the mass-normalised
    Hessian, assembled here by central differences of the force."""
    registry = pressure[0]
    state = small_state(seed=2)
    plugin = pressure_plugin(registry, state, p=-0.3)
    x, h = state.position.reshape(-1), 1e-6
    hessian = np.empty((x.size, x.size))
    for k in range(x.size):
        keep = x[k]
        x[k] = keep + h
        up = forces_of(plugin, state).reshape(-1)
        x[k] = keep - h
        down = forces_of(plugin, state).reshape(-1)
        x[k] = keep
        hessian[:, k] = -(up - down) / (2 * h)
    assert np.abs(hessian - hessian.T).max() <= 1e-6 * np.abs(hessian).max()  # a conservative force
    scale = 1.0 / np.sqrt(np.repeat(state.mass, 3))
    true = np.abs(np.linalg.eigvalsh(scale[:, None] * hessian * scale[None, :])).max()
    rows = np.zeros(state.surface.n_vertices)
    plugin.add_stiffness(state, rows)
    bound = float(np.max(2.0 * rows / state.mass))
    assert true <= bound * (1 + 1e-6)
    assert bound < 4.0 * true  # useful, not only valid


# --- in a run --------------------------------------------------------------------------------
def test_outward_pressure_encloses_more_volume(pressure):
    registry, module, _ = pressure
    scene = builtin_scene("fetal22", subdivisions=3)
    faces = scene.surface.faces
    elasticity, pressure_cls = registry.force("elasticity").cls, registry.force("pressure").cls
    start = module.enclosed_volume(scene.surface.vertices, faces)
    volumes = {}
    for p in (-0.002, 0.0, 0.002):
        forces = [elasticity(elasticity.Params())]
        if p != 0.0:
            forces.append(pressure_cls(pressure_cls.Params(p=p)))
        sim = Simulation(scene, forces, time_settings=TimeSettings(t_end=5.0, dt=0.05))
        sim.run(progress=False)
        volumes[p] = module.enclosed_volume(sim.state.position, faces)
        # elasticity and pressure both conserve momentum: the net force stays ~0
        assert np.abs(sim.state.force.sum(axis=0)).max() <= 1e-12 * np.abs(sim.state.force).max() * len(faces)
    assert volumes[0.0] == pytest.approx(start, rel=1e-9)  # at rest without pressure
    assert volumes[0.002] > volumes[0.0] * 1.001
    assert volumes[-0.002] < volumes[0.0] / 1.001


def test_tutorial_spec_loads_and_runs(pressure, tmp_path):
    registry = pressure[0]
    spec = load_spec(EXAMPLE_SPEC, registry)  # extends ../../hypotheses/base.toml; validates p
    assert spec.forces["pressure"] == {"p": 0.001}
    assert "elasticity" in spec.forces and spec.time.t_end <= 50.0
    data = read_spec_dict(EXAMPLE_SPEC)
    data["scene"]["params"] = {"subdivisions": 3}  # a small mesh, a short run
    data["time"].update(t_end=1.0, snapshot_every=0.5)
    result = run_experiment(spec_from_dict(data, str(EXAMPLE_SPEC), registry), tmp_path / "run.zarr",
                            progress=False, registry=registry)
    assert result.status == "complete"
    import xarray as xr

    ds = xr.open_zarr(result.path)
    assert ds.sizes["time"] == 3 and "enclosed_volume" in ds
    versions = ds.attrs["plugin_versions"]  # stored as JSON text in the zarr attrs
    versions = json.loads(versions) if isinstance(versions, str) else versions
    assert versions["pressure"] == "foldframe-pressure 0.1.0"
    data["forces"]["pressure"] = {"P": 0.001}
    with pytest.raises(SpecError, match="unknown parameter of 'pressure'; allowed: p"):
        spec_from_dict(data, str(EXAMPLE_SPEC), registry)
