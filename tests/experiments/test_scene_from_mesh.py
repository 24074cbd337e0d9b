"""`[scene] mesh = "FILE.mesh"`: a spec's volumetric scene, built from a tet mesh file."""
import os

import numpy as np
import pytest

from foldframe.cli import main
from foldframe.errors import SpecError
from foldframe.experiments.experiment import build_scene, scene_for, scene_key
from foldframe.experiments.spec_loader import spec_from_file
from foldframe.io.tet_mesh_files import write_mesh

# an octahedron (mm): 6 tips 10 mm around a centre node at (50, 50, 50), 8 tets, every tip on the surface
OCTAHEDRON = np.array([[0.0, 0, 0], [10, 0, 0], [-10, 0, 0], [0, 10, 0], [0, -10, 0], [0, 0, 10], [0, 0, -10]]) + 50.0
OCTAHEDRON_TETS = np.array([[0, x, y, z] for x in (1, 2) for y in (3, 4) for z in (5, 6)])


def mesh_spec(write_spec, tmp_path, scene_lines: str, name: str = "spec.toml"):
    """The small spec with its scene replaced by ``scene_lines`` (files relative to the spec's folder)."""
    text = write_spec().read_text().replace('builtin = "fetal22"\nparams = { subdivisions = 3 }', scene_lines)
    text = text.replace('[constraints.skull]\nmode = "static"\n', "")  # no mask in a mesh scene
    return write_spec(text, name=name)


def test_a_mesh_scene_is_a_volume_with_its_boundary_as_the_surface(write_spec, tmp_path):
    (tmp_path / "meshes").mkdir()
    write_mesh(tmp_path / "meshes" / "octahedron.mesh", OCTAHEDRON, OCTAHEDRON_TETS)
    spec = spec_from_file(mesh_spec(write_spec, tmp_path, 'mesh = "meshes/octahedron.mesh"\nnormalise = true'))
    assert spec.scene.builtin is None and spec.scene.normalise
    scene = build_scene(spec, tmp_path)
    assert scene.name == "octahedron" and scene.volume.n_tets == 8 and scene.volume.n_surface == 6
    assert scene.surface.n_vertices == 6 and scene.surface.n_faces == 8
    # normalised: the centre node at the mean of the nodes, the tips at distance 1 along their axis
    assert np.allclose(np.abs(scene.volume.nodes).max(axis=0), 1.0)
    assert np.allclose(scene.volume.nodes.mean(axis=0), 0.0)
    assert np.allclose(scene.volume.tet_volumes(), 1.0 / 6.0)
    as_written = build_scene(spec_from_file(mesh_spec(write_spec, tmp_path, 'mesh = "meshes/octahedron.mesh"',
                                                      name="raw.toml")), tmp_path)
    assert np.allclose(as_written.volume.nodes.max(axis=0), 60.0)


def test_the_scene_is_rebuilt_when_the_file_or_normalise_changes(write_spec, tmp_path):
    path = write_mesh(tmp_path / "octahedron.mesh", OCTAHEDRON, OCTAHEDRON_TETS)
    raw = spec_from_file(mesh_spec(write_spec, tmp_path, 'mesh = "octahedron.mesh"'))
    normalised = spec_from_file(mesh_spec(write_spec, tmp_path, 'mesh = "octahedron.mesh"\nnormalise = true',
                                          name="n.toml"))
    key = scene_key(raw, tmp_path)
    assert scene_key(normalised, tmp_path) != key
    first = scene_for(raw, tmp_path)
    assert scene_for(raw, tmp_path) is first  # one per process while the file is unchanged
    write_mesh(path, OCTAHEDRON * 2.0, OCTAHEDRON_TETS)
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))
    assert scene_key(raw, tmp_path) != key
    assert np.allclose(scene_for(raw, tmp_path).volume.nodes.max(axis=0), 120.0)


def test_check_reports_a_bad_mesh_file_in_one_line(write_spec, tmp_path, monkeypatch, capsys):
    path = write_mesh(tmp_path / "bad.mesh", OCTAHEDRON, OCTAHEDRON_TETS)
    lines = path.read_text().splitlines()
    lines[9] = "1 1 2 4"  # the first tet record (line 10) lost a corner
    path.write_text("\n".join(lines) + "\n")
    spec = mesh_spec(write_spec, tmp_path, 'mesh = "bad.mesh"')
    line = spec.read_text().splitlines().index('mesh = "bad.mesh"') + 1
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(spec), "--check"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1, err
    assert err.startswith(f"foldframe: error: {spec}:{line}: scene.mesh: {tmp_path / 'bad.mesh'}:10: "
                          "expected a tet record 'label n1 n2 n3 n4' (5 numbers), found 4"), err


def test_a_mesh_with_a_surface_or_normalise_on_a_surface_file_is_refused(write_spec, tmp_path):
    write_mesh(tmp_path / "octahedron.mesh", OCTAHEDRON, OCTAHEDRON_TETS)
    both = mesh_spec(write_spec, tmp_path, 'mesh = "octahedron.mesh"\nsurface = "brain.gii"')
    with pytest.raises(SpecError, match="give either surface = FILE or mesh = FILE.mesh, not both"):
        spec_from_file(both)
    surface = mesh_spec(write_spec, tmp_path, 'surface = "brain.gii"\nnormalise = true', name="surface.toml")
    with pytest.raises(SpecError, match="normalise = true applies to a volumetric scene"):
        spec_from_file(surface)
    missing = mesh_spec(write_spec, tmp_path, 'mesh = "nope.mesh"', name="missing.toml")
    with pytest.raises(SpecError, match=r"missing\.toml:\d+: scene\.mesh: file not found: .*nope\.mesh"):
        spec_from_file(missing)
