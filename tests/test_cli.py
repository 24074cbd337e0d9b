"""The command line: real output for good input, one line and exit 2 for a user's mistake."""
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from foldframe.cli import main
from foldframe.experiments.spec import read_spec_dict


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *fragments):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("foldframe: error: "), err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def test_plugins_lists_every_standard_plugin_with_parameters(capsys):
    code, out, _ = run_cli(capsys, "plugins")
    assert code == 0
    for name in ("elasticity", "bending", "logistic-growth", "regional-growth", "damping", "axon-tension",
                 "skull", "self-intersection"):
        assert f" {name}  (foldframe " in out
    assert "Kc = 1.0 [force/mm]" in out and "m = 0.002 [1/time]" in out


def test_run_writes_a_result_and_prints_a_summary(capsys, write_spec, tmp_path):
    out_path = tmp_path / "r.zarr"
    code, out, _ = run_cli(capsys, "run", write_spec(t_end=2.0), "--out", out_path, "--no-progress")
    assert code == 0 and "complete, 3 snapshots" in out and "gyrification index" in out
    import xarray as xr
    assert xr.open_zarr(out_path).sizes["time"] == 3


def test_unknown_plugin_name(capsys, write_spec):
    spec = write_spec(extra="[forces.springz]\nk = 1\n")
    assert_one_line_error(*run_cli(capsys, "run", spec, "--no-progress")[::2], "forces.springz",
                          "unknown force plugin 'springz'")


def test_negative_time_step(capsys, write_spec):
    text = write_spec().read_text().replace("dt = 0.05", "dt = -0.05")
    assert_one_line_error(*run_cli(capsys, "run", write_spec(text), "--no-progress")[::2], "time.dt",
                          "greater than 0")


def test_non_manifold_surface_file(capsys, write_spec, tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=20.0)
    faces = np.vstack([mesh.faces, [[mesh.faces[0, 0], mesh.faces[0, 1], len(mesh.vertices)],
                                    [mesh.faces[0, 1], mesh.faces[0, 0], len(mesh.vertices) + 1]]])
    vertices = np.vstack([mesh.vertices, [[0, 0, 30.0], [0, 0, 31.0]]])
    bad = tmp_path / "fin.ply"
    trimesh.Trimesh(vertices, faces, process=False).export(bad)
    spec = write_spec(f"""
        [scene]
        surface = "{bad}"
        [forces.elasticity]
        """)
    assert_one_line_error(*run_cli(capsys, "run", spec, "--no-progress")[::2], str(bad), "not 2-manifold")


def test_mask_whose_affine_does_not_cover_the_surface(capsys, write_spec, tmp_path):
    from foldframe.io.scene_files import write_scene
    from foldframe.io.scenes import builtin_scene
    import nibabel as nib

    paths = write_scene(builtin_scene("fetal22", subdivisions=3), tmp_path / "scene")
    img = nib.load(str(paths["mask"]))
    shifted = img.affine.copy()
    shifted[:3, 3] += 200.0  # a mask in another space
    bad_mask = tmp_path / "shifted_mask.nii.gz"
    nib.save(nib.Nifti1Image(np.asarray(img.dataobj), shifted), str(bad_mask))
    spec = write_spec(f"""
        [scene]
        surface = "{paths['surface']}"
        mask = "{bad_mask}"
        [forces.elasticity]
        [constraints.skull]
        mode = "static"
        """)
    assert_one_line_error(*run_cli(capsys, "run", spec, "--no-progress")[::2], "shifted_mask.nii.gz",
                          "does not cover")


def test_missing_spec_file(capsys, tmp_path):
    assert_one_line_error(*run_cli(capsys, "run", tmp_path / "nope.toml")[::2], "nope.toml", "not found")


def test_schema_is_json(capsys):
    code, out, _ = run_cli(capsys, "schema")
    schema = json.loads(out)
    assert code == 0 and "forces" in schema["properties"] and "time" in schema["properties"]


def test_schema_lists_every_plugins_parameters_with_units(capsys):
    from foldframe.core.registry import discover

    schema = json.loads(run_cli(capsys, "schema")[1])

    def resolve(node):
        return schema["$defs"][node["$ref"].split("/")[-1]] if "$ref" in node else node

    forces = resolve(schema["properties"]["forces"])
    constraints = resolve(schema["properties"]["constraints"])
    assert set(forces["properties"]) == set(discover().forces) and forces["additionalProperties"] is False
    assert set(constraints["properties"]) == set(discover().constraints)
    elasticity = resolve(forces["properties"]["elasticity"])["properties"]
    assert elasticity["Kc"]["units"] == "force/mm" and elasticity["Kc"]["default"] == 1.0
    assert elasticity["tau_ce"]["units"] == "time" and elasticity["tau_ce"]["description"]
    region = resolve(forces["properties"]["regional-growth"])["properties"]["region"]
    assert {"type": "string", "format": "scene-region"} in region["anyOf"]
    integrators = [resolve(arm) for arm in schema["properties"]["integrator"]["anyOf"]]
    quasi_static = next(i for i in integrators if i["properties"]["name"].get("const") == "quasi-static")
    assert quasi_static["properties"]["tol"]["units"] == "mm/time^2"


HYPOTHESES_DIR = Path(__file__).parents[1] / "hypotheses"
#: fit specs ([fit]) are checked by `foldframe fit --check`, once their target is made (tests/experiments/test_fit_loader.py)
HYPOTHESES = sorted(p for p in HYPOTHESES_DIR.glob("**/*.toml") if "fit" not in read_spec_dict(p))


@pytest.mark.parametrize("path", HYPOTHESES, ids=lambda p: p.relative_to(HYPOTHESES_DIR).as_posix())
def test_check_passes_every_hypothesis_and_runs_nothing(capsys, tmp_path, monkeypatch, path):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli(capsys, "run", path, "--check")
    assert code == 0 and err == "", err
    assert re.fullmatch(rf"{re.escape(str(path))}: ok \(\d+ runs?\)\n", out), out
    assert list(tmp_path.iterdir()) == []


def test_check_counts_the_runs_of_table_1(capsys):
    path = Path(__file__).parents[1] / "hypotheses" / "table1.toml"
    assert run_cli(capsys, "run", path, "--check")[1].endswith(": ok (21 runs)\n")  # 3 skull modes x 7 variants


def test_bench_json_has_the_documented_fields(capsys):
    code, out, _ = run_cli(capsys, "bench", "--json", "--steps", "20", "--subdivisions", "3")
    result = json.loads(out)
    assert code == 0
    for key in ("n_vertices", "n_steps", "ms_per_step", "components", "yardstick_ms_per_step",
                "paper_forces_over_yardstick", "whole_model_over_yardstick"):
        assert key in result
    assert result["n_vertices"] == 642 and result["n_steps"] == 20
    assert {"force:pass:edges[elasticity+logistic-growth+damping]+hinges[bending+logistic-growth+damping]", "integrator", "constraint:skull"} <= set(result["components"])
    assert all(v >= 0 for v in result["components"].values())


def test_bench_runs_every_row_on_the_scene_in_the_vertex_order_asked_for(capsys):
    from foldframe.studies import simulations

    code, out, _ = run_cli(capsys, "bench", "--steps", "10", "--subdivisions", "3", "--no-continuum",
                           "--vertex-order", "rcm")
    assert code == 0 and out.startswith("default scene, 642 vertices in the rcm vertex order,")
    assert simulations.VERTEX_ORDER == {"vertex_order": "as-built"}  # restored for whatever runs next


def test_plugins_lists_declarations_and_each_integrators_step(capsys):
    from foldframe.cli import main

    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "one step: constrain -> rest-update -> forces" in out  # the default newmark
    assert "runs after: logistic-growth" in out
    assert "reports intracranial_volume(time) [mm^3]" in out


def test_a_run_needs_no_dask_which_is_optional(write_spec, tmp_path):
    """`pip install .` brings no dask (it is the `distributed` extra): a run and its summary must not need it.
    A new interpreter, dask hidden before anything is imported (xarray remembers whether dask is there)."""
    spec = write_spec(t_end=0.2, snapshot_every=0.1)
    hide_dask = ("import sys; sys.modules['dask'] = None; from foldframe.cli import main; "
                 "sys.exit(main(sys.argv[1:]))")
    done = subprocess.run([sys.executable, "-c", hide_dask, "run", str(spec), "--out", str(tmp_path / "run.zarr"),
                           "--no-progress", "--no-view"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "complete, 3 snapshots" in done.stdout
