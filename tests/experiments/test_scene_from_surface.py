"""`foldframe scene from-surface`: a scene folder a spec extends and a continuum spec that loads."""
import tomllib

import numpy as np
import pytest

from foldframe.cli import main
from foldframe.experiments.scene_from_surface import nice_step, to_toml
from foldframe.experiments.spec_loader import load_plan
from foldframe.io.scene_files import write_label_gifti
from foldframe.io.surface_files import save_gifti
from foldframe.testing import hemisphere_surface


@pytest.fixture(scope="module")
def surface_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("surface")
    vertices, faces, wall = hemisphere_surface(3, half_axes=(24.0, 34.0, 28.0))
    save_gifti(folder / "lh.surf.gii", vertices, faces)
    write_label_gifti(folder / "wall.label.gii", {"Medial_wall": wall})
    return folder


def test_the_command_writes_a_scene_folder_whose_continuum_spec_loads(surface_files, tmp_path, capsys):
    out = tmp_path / "scene"
    code = main(["scene", "from-surface", str(surface_files / "lh.surf.gii"), "--out", str(out),
                 "--edge-length", "3", "--skull-gap", "2", "--core-depth", "8", "--mask-voxel-size", "1.5",
                 "--medial-wall", str(surface_files / "wall.label.gii")])
    printed = capsys.readouterr().out
    assert code == 0
    for line in ("units:", "remeshed:", "medial wall:", "mask:", "time step:", "next: foldframe run"):
        assert line in printed
    scene = tomllib.loads((out / "scene.toml").read_text())
    assert scene["scene"] == {"surface": "surface.gii", "noise": 0.01, "noise_length": 2.0, "mask": "mask.nii.gz",
                              "regions": "regions.label.gii"}
    assert 0 < scene["time"]["dt"] <= 0.05
    plan = load_plan(out / "continuum.toml")        # the regions, the mask, the plugins: all checked
    assert plan.spec.forces["regional-growth"] == {"region": "medial_wall", "m": 0.0}
    assert list(plan.spec.forces).index("regional-growth") > list(plan.spec.forces).index("logistic-growth")
    assert plan.spec.time.dt == scene["time"]["dt"]


def test_a_built_in_scene_still_writes_by_its_name(tmp_path, capsys):
    assert main(["scene", "fetal22", "--out", str(tmp_path / "f"), "--subdivisions", "3"]) == 0
    assert (tmp_path / "f" / "surface.gii").is_file()


def test_from_surface_without_a_file_is_one_line(tmp_path, capsys):
    assert main(["scene", "from-surface", "--out", str(tmp_path / "x")]) == 2
    assert "give the surface file" in capsys.readouterr().err


def test_a_spec_prepares_the_surface_as_the_command_does(surface_files, tmp_path):
    spec = tmp_path / "own.toml"
    from foldframe.experiments.paper_model import hypotheses_dir

    spec.write_text(f'extends = "{hypotheses_dir() / "continuum" / "base.toml"}"\nname = "own"\n[scene]\n'
                    f'surface = "{surface_files / "lh.surf.gii"}"\nedge_length = 3.0\nskull_gap = 2.0\n'
                    f'core_depth = 8.0\nmask_voxel_size = 1.5\nmedial_wall = "auto"\n'
                    '[forces.regional-growth]\nregion = "medial_wall"\nm = 0.0\n')
    plan = load_plan(spec)
    assert plan.spec.scene.edge_length == 3.0


def test_a_surface_option_without_a_surface_is_refused(tmp_path):
    from foldframe.errors import SpecError

    spec = tmp_path / "bad.toml"
    spec.write_text('name = "bad"\n[scene]\nbuiltin = "fetal22"\nedge_length = 1.0\n')
    with pytest.raises(SpecError, match="prepare a surface: give surface = FILE"):
        load_plan(spec)


def test_steps_divide_the_snapshot_interval_and_toml_round_trips():
    assert nice_step(0.06, 10.0) == 0.05 and nice_step(0.03, 10.0) == 0.025
    data = {"name": "x", "forces": {"a-b": {"m": 0.5, "v": [1, 2]}, "c": {"s": "t", "f": np.inf}}}
    assert tomllib.loads(to_toml(data)) == data


def test_a_built_in_scene_with_a_surface_file_is_one_line(tmp_path, capsys):
    assert main(["scene", "fetal22", "lh.pial", "--out", str(tmp_path / "x")]) == 2
    assert "a built-in scene takes no surface file (lh.pial)" in capsys.readouterr().err


def test_without_mask_options_the_command_builds_the_default_skull_and_inner_tissue(surface_files, tmp_path, capsys):
    out = tmp_path / "scene"
    assert main(["scene", "from-surface", str(surface_files / "lh.surf.gii"), "--out", str(out),
                 "--mask-voxel-size", "1.5", "--no-dt"]) == 0
    assert "skull" in capsys.readouterr().out and "(2.0 mm outside), inner tissue" in (out / "scene.toml").read_text()
    assert tomllib.loads((out / "scene.toml").read_text())["scene"]["mask"] == "mask.nii.gz"
    assert main(["scene", "from-surface", str(surface_files / "lh.surf.gii"), "--out", str(tmp_path / "bare"),
                 "--no-mask", "--no-dt"]) == 0
    assert "mask" not in tomllib.loads((tmp_path / "bare" / "scene.toml").read_text())["scene"]
