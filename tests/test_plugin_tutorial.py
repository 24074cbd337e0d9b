"""The documented path "a user writes a new force plugin" (docs/write_a_force_plugin.md), end to end.

The example distribution ``docs/examples/foldframe-pressure`` is installed with pip
into a temporary folder (as a user's ``pip install`` would, but without touching
the environment), that folder is put on ``sys.path`` so that ``importlib.metadata``
sees its ``.dist-info``, and the plugin is then found through the ``foldframe``
entry-point group like any third-party plugin.  The tests check the discovery
(name, distribution, version), run the package's own tests
(``docs/examples/foldframe-pressure/tests``, written with :mod:`foldframe.testing`:
force = -grad energy, it adds, zero net force and torque, the stability bound) in a
fresh interpreter that sees the installed copy, check that the force acts in a run
(outward pressure encloses more volume, inward less), and that the tutorial's spec
loads and runs.
"""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from foldframe import Simulation, TimeSettings
from foldframe.errors import SpecError
from foldframe.experiments.experiment import run_experiment
from foldframe.core.registry import discover
from foldframe.io.scenes import builtin_scene
from foldframe.experiments.spec import read_spec_dict
from foldframe.experiments.spec_loader import spec_from_dict, spec_from_file as load_spec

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


# --- discovery -------------------------------------------------------------------------------
def test_found_through_the_entry_point_group(pressure):
    registry, module, target = pressure
    assert "pressure" not in registry.broken
    info = registry.force("pressure")
    assert (info.distribution, info.version, info.kind) == ("foldframe-pressure", "0.1.0", "force")
    assert module is not None and Path(module.__file__).resolve().is_relative_to(target.resolve())  # installed copy
    assert info.cls.Params.model_fields["p"].json_schema_extra["units"] == "force/mm^2"
    assert "elasticity" in registry.forces  # the standard plugins are still there


# --- the package's own tests (mechanics on a small mesh, with foldframe.testing) ------------
def test_the_packages_own_tests_pass(pressure):
    """``pytest docs/examples/foldframe-pressure/tests`` in a fresh interpreter that sees the installed
    copy (its folder on PYTHONPATH): force = -grad energy, it adds, momentum, stiffness rows, energy."""
    target = pressure[2]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), *filter(None, [os.environ.get("PYTHONPATH")])])}
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(EXAMPLE / "tests")],
                          capture_output=True, text=True, timeout=600, env=env, cwd=EXAMPLE)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert " passed" in done.stdout and "failed" not in done.stdout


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
