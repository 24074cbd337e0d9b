"""Everything a spec says is checked when it loads: one line ``file:line: key: what is wrong``,
and nothing runs (no store, no results folder)."""
import re
import types

import pytest

from foldframe.cli import main
from foldframe.core.hookspecs import hookimpl
from foldframe.core.integrator_api import Integrator
from foldframe.core.plugin_api import Params, param
from foldframe.core.registry import PluginRegistry
from foldframe.errors import SpecError
from foldframe.experiments.spec_loader import load_plan, spec_from_file, spec_from_dict

SWEEP_K = '[sweep.grid]\n"forces.logistic-growth.k" = [3.0, 4.0]\n'


def claim(left: str, right: str, measure: str = "gyrification_index", op: str = ">", **extra: str) -> str:
    lines = ["[[claims]]", f'measure = "{measure}"', f"left = {left}", f'op = "{op}"', f"right = {right}"]
    return "\n".join([*lines, *(f"{k} = {v}" for k, v in extra.items())]) + "\n"


MAP_CLAIM = dict(measure="mean_curvature", op="!=")
# extra TOML appended to the small spec, the text on the line the error must name, and the error after it
BAD_SPECS = {
    "claim: unknown coordinate": (
        SWEEP_K + claim("{ k = 4.0 }", "{ k = 3.0 }"), "left = { k",
        "claims.0.left.k: no run of the sweep has the coordinate 'k'; coordinates: logistic_growth_k"),
    "claim: a value no run has": (
        SWEEP_K + claim("{ logistic_growth_k = 4.0 }", "{ logistic_growth_k = 3.0 }")
        + claim("{ logistic_growth_k = 0.5 }", "{ logistic_growth_k = 3.0 }"), "left = { logistic_growth_k = 0.5",
        "claims.1.left.logistic_growth_k: no run has logistic_growth_k = 0.5; its values: 3.0, 4.0"),
    "claim: a string where the runs have numbers": (
        SWEEP_K + claim("{ logistic_growth_k = 4.0 }", '{ logistic_growth_k = "3.0" }'), "right =",
        "claims.0.right.logistic_growth_k: no run has logistic_growth_k = '3.0'; its values: 3.0, 4.0"),
    "claim: no sweep, so no coordinates": (
        claim('{ skull_mode = "static" }', '{ skull_mode = "none" }'), "left =",
        "claims.0.left.skull_mode: no run of the sweep has the coordinate 'skull_mode'; coordinates: none"),
    "claim: a run name no run has": (
        SWEEP_K + claim('"logistic_growth_k=5.0"', "{ logistic_growth_k = 3.0 }"), "left =",
        "claims.0.left: no run is named 'logistic_growth_k=5.0'; runs: logistic_growth_k=3.0, logistic_growth_k=4.0"),
    "claim: a time after the end": (
        SWEEP_K + claim("{ logistic_growth_k = 4.0 }", "{ logistic_growth_k = 3.0 }", at="50.0"), "at = 50",
        "claims.0.at: 50 is outside the runs' model time 0..4"),
    "map claim: no seed noise to compare with": (
        '[sweep.variants]\na = {}\nb = { "forces.logistic-growth.m" = 0.004 }\n'
        + claim('{ variant = "b" }', '{ variant = "a" }', **MAP_CLAIM), 'right = { variant = "a" }',
        "claims.0.right: no run differs from 'a' only in its seed, so the seed noise is unknown; add sweep.seeds"),
    "grid: a string for a float": (
        '[sweep.grid]\n"forces.logistic-growth.k" = ["0", "0.05"]\n', '"forces.logistic-growth.k"',
        "sweep run 'logistic_growth_k=0': forces.logistic-growth.k: Input should be a valid number (got '0')"),
    "variant: a string for a float": (
        '[sweep.variants]\na = {}\nb = { "forces.elasticity.Kc" = "4" }\n', "b = {",
        "sweep run 'b': forces.elasticity.Kc: Input should be a valid number (got '4')"),
    "grid: a string for a core float": (
        '[sweep.grid]\n"time.dt" = [0.05, "0.025"]\n', '"time.dt"',
        "sweep run 'time_dt=0.025': time.dt: Input should be a valid number (got '0.025')"),
    "region: a plugin's": (
        '[forces.regional-growth]\nregion = "centrall"\nfactor = 0.5\n', 'region = "centrall"',
        "forces.regional-growth.region: no region 'centrall' in scene 'fetal22'; known: central, left, right"),
    "region: a plugin's, swept": (
        '[forces.regional-growth]\nregion = "central"\nfactor = 0.5\n'
        '[sweep.variants]\nc = {}\nr = { "forces.regional-growth.region" = "rigth" }\n', "r = {",
        "sweep run 'r': forces.regional-growth.region: no region 'rigth' in scene 'fetal22'; known: central, "),
    "region: axon-tension's second region": (
        '[forces.axon-tension]\nrule = "pairs"\nregion = "left"\nto_region = "Right"\n', 'to_region = "Right"',
        "forces.axon-tension.to_region: no region 'Right' in scene 'fetal22'; known: central, left, right"),
    "region: the push": (
        '[scene.push]\nregion = "central "\ndepth = 1.0\n', 'region = "central "',
        "scene.push.region: no region 'central ' in scene 'fetal22'; known: central, left, right"),
    "region: a map claim's": (
        "[sweep]\nseeds = [0, 1]\n" + claim("{ seed = 1 }", "{ seed = 0 }", region='"occipital"', where='"inside"',
                                             **MAP_CLAIM), 'region = "occipital"',
        "claims.0.region: no region 'occipital' in scene 'fetal22'; known: central, left, right"),
    "integrator parameter: a string for a float": (
        "", "gamma =", "integrator.gamma: Input should be a valid number (got '0.5')"),
    "scene parameter: a string for an integer": (
        "", "params = {", "scene.params.subdivisions: Input should be a valid integer (got '3')"),
    "scene parameter: unknown": (
        "", "params = {", "scene.params.subdivision: scene 'fetal22' takes no parameter 'subdivision'; it takes "
        "subdivisions, voxel_size, skull_gap"),
    "scene parameter: a vertex order it does not know": (
        "", "params = {", "scene.params.vertex_order: Input should be 'as-built' or 'rcm' (got 'hilbert')"),
}
# the cases above written in the spec's own tables rather than appended
IN_PLACE = {
    "integrator parameter: a string for a float": ("gamma = 0.5", 'gamma = "0.5"'),
    "scene parameter: a string for an integer": ("subdivisions = 3", 'subdivisions = "3"'),
    "scene parameter: unknown": ("subdivisions = 3", "subdivision = 3"),
    "scene parameter: a vertex order it does not know": ("subdivisions = 3", 'subdivisions = 3, vertex_order = "hilbert"'),
}


def bad_spec(write_spec, case: str):
    extra, where, expected = BAD_SPECS[case]
    text = write_spec(t_end=4.0, extra=extra).read_text()
    if case in IN_PLACE:
        text = text.replace(*IN_PLACE[case])
    path = write_spec(text)
    line = next(i for i, text in enumerate(path.read_text().splitlines(), start=1) if text.startswith(where))
    return path, f"{path}:{line}: ", expected


@pytest.mark.parametrize("case", list(BAD_SPECS))
def test_a_mistake_is_refused_at_load_in_one_line_naming_file_line_and_key(write_spec, case):
    path, where, expected = bad_spec(write_spec, case)
    with pytest.raises(SpecError) as info:
        spec_from_file(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(where), message
    assert expected in message, message


@pytest.mark.parametrize("case", ["claim: unknown coordinate", "claim: a value no run has",
                                  "grid: a string for a float", "region: a plugin's"])
def test_run_refuses_the_mistake_before_any_run_and_check_exits_2(write_spec, tmp_path, monkeypatch, capsys, case):
    path, where, expected = bad_spec(write_spec, case)
    monkeypatch.chdir(tmp_path)
    for args in (["run", str(path), "--no-progress"], ["run", str(path), "--check"]):
        assert main(args) == 2
        out, err = capsys.readouterr()
        assert out == "" and err.count("\n") == 1 and err.startswith(f"foldframe: error: {where}"), err
        assert expected in err
    assert not (tmp_path / "results").exists()  # no store, no sweep folder: nothing ran


def test_check_prints_the_number_of_runs_and_writes_nothing(write_spec, tmp_path, monkeypatch, capsys):
    path = write_spec(t_end=4.0, extra=SWEEP_K + "[sweep]\nseeds = [0, 1]\n"
                      + claim("{ logistic_growth_k = 4.0 }", "{ logistic_growth_k = 3.0 }"))
    monkeypatch.chdir(tmp_path)
    before = sorted(tmp_path.iterdir())
    assert main(["run", str(path), "--check"]) == 0
    assert capsys.readouterr().out == f"{path}: ok (4 runs)\n"
    assert sorted(tmp_path.iterdir()) == before


def test_a_key_inherited_from_a_base_spec_is_named_in_the_base_file(write_spec):
    base_text = write_spec().read_text() + '[forces.regional-growth]\nregion = "centre"\nfactor = 0.5\n'
    base = write_spec(base_text, name="base.toml")
    child = write_spec('extends = "base.toml"\nname = "child"\n', name="child.toml")
    line = base_text.splitlines().index('region = "centre"') + 1
    expected = rf"^{re.escape(str(base))}:{line}: forces\.regional-growth\.region: no region 'centre'"
    with pytest.raises(SpecError, match=expected):
        spec_from_file(child)


def test_regions_of_a_scene_from_files_are_read_from_its_region_file(write_spec, tmp_path):
    from foldframe.io.scene_files import write_scene
    from foldframe.io.scenes import builtin_scene

    write_scene(builtin_scene("fetal22", subdivisions=3), tmp_path / "scene")
    text = write_spec().read_text().replace('builtin = "fetal22"\nparams = { subdivisions = 3 }',
                                            'surface = "scene/surface.gii"\nregions = "scene/regions.label.gii"')
    good = write_spec(text + '[forces.regional-growth]\nregion = "central"\nfactor = 0.5\n', name="good.toml")
    assert spec_from_file(good).scene.regions == "scene/regions.label.gii"  # relative to the spec's folder
    bad = write_spec(text + '[forces.regional-growth]\nregion = "centre"\nfactor = 0.5\n', name="bad.toml")
    with pytest.raises(SpecError, match="no region 'centre' in scene 'scene/surface.gii'; known: central, left, right"):
        spec_from_file(bad)
    missing = write_spec(text.replace("scene/regions.label.gii", "scene/nope.label.gii"), name="missing.toml")
    with pytest.raises(SpecError, match=r"missing\.toml:\d+: scene\.regions: file not found: .*nope\.label\.gii"):
        spec_from_file(missing)


class Still(Integrator):
    """A third-party integrator that only this test's registry knows."""

    name = "still"

    class Params(Params):
        wobble: float = param(0.0, "mm", "a move proposed each step", ge=0)


def test_the_integrator_is_checked_against_the_registry_given():
    registry = PluginRegistry()
    registry.add_module(types.SimpleNamespace(foldframe_register_plugins=hookimpl(lambda: [Still])), "my-dist")
    data = {"integrator": {"name": "still", "wobble": 0.1}}
    assert spec_from_dict(data, "d", registry).integrator.params == {"wobble": 0.1}
    with pytest.raises(SpecError, match=r"^d: integrator\.wobble: Input should be greater than or equal to 0"):
        spec_from_dict({"integrator": {"name": "still", "wobble": -1.0}}, "d", registry)
    with pytest.raises(SpecError, match=r"^d: integrator\.name: unknown integrator plugin 'still'; known: .*newmark"):
        spec_from_dict(data, "d")  # the installed plugins: no 'still'


def test_every_run_of_a_good_sweep_is_returned_with_its_coordinates(write_spec):
    plan = load_plan(write_spec(t_end=4.0, extra=SWEEP_K + claim("{ logistic_growth_k = 4.0 }",
                                                                 "{ logistic_growth_k = 3 }")))
    assert [r.coords for r in plan.runs] == [{"logistic_growth_k": 3.0}, {"logistic_growth_k": 4.0}]
    assert plan.coords == {"logistic_growth_k": "forces.logistic-growth.k"}
    assert plan.spec.claims[0].right == {"logistic_growth_k": 3}  # an integer matches the runs' 3.0


def test_an_infinite_parameter_survives_the_sweep_the_stores_json_and_the_workers_pickle(write_spec):
    import pickle

    from foldframe.experiments.spec import Spec

    text = write_spec().read_text().replace("Kc = 1.0", "Kc = 1.0\ntau_ce = inf")  # inf: no plasticity
    for run in load_plan(write_spec(text, extra=SWEEP_K)).runs:
        assert run.spec.forces["elasticity"]["tau_ce"] == float("inf")
        assert Spec.model_validate_json(run.spec.model_dump_json()).forces["elasticity"]["tau_ce"] == float("inf")
        assert pickle.loads(pickle.dumps(run.spec)) == run.spec  # what a worker gets (sweep_runner.RunTask)
