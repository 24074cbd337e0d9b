"""A scene from a surface file: units refused or fixed, remeshed, the medial wall carried over, masks built."""
import numpy as np
import pytest

from foldframe.errors import FoldframeError, SurfaceError
from foldframe.io.scene_files import write_label_gifti
from foldframe.io.surface_files import save_gifti
from foldframe.io.surface_scene import MEDIAL_WALL, SurfaceOptions, prepare_surface_scene
from foldframe.testing import hemisphere_surface


@pytest.fixture(scope="module")
def hemisphere(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hemisphere")
    vertices, faces, wall = hemisphere_surface(3, half_axes=(24.0, 34.0, 28.0))
    save_gifti(folder / "lh.surf.gii", vertices, faces)
    save_gifti(folder / "lh_m.surf.gii", vertices / 1000.0, faces[:, ::-1])   # metres, inward
    write_label_gifti(folder / "wall.label.gii", {"Medial_wall": wall, "precentral": ~wall})
    return folder, wall


def test_a_surface_in_metres_is_refused_naming_the_fix(hemisphere):
    folder, _ = hemisphere
    with pytest.raises(SurfaceError, match=r'lh_m.surf.gii: .* likely metres; set \[scene\] units = "m"'):
        prepare_surface_scene(folder / "lh_m.surf.gii", SurfaceOptions())


def test_units_fix_it_and_the_surface_is_turned_outward(hemisphere):
    folder, _ = hemisphere
    prepared = prepare_surface_scene(folder / "lh_m.surf.gii", SurfaceOptions(units="m", no_mask=True))
    extent = np.ptp(prepared.scene.surface.vertices, axis=0).max()
    assert 60.0 < extent < 75.0                                   # mm: a 24 x 34 x 28 mm half-axes hemisphere
    assert "flipped to point outward" in " ".join(prepared.report)


def test_remeshing_carries_the_medial_wall_label_and_the_mask_keeps_the_surface_free(hemisphere):
    folder, wall = hemisphere
    options = SurfaceOptions(edge_length=2.5, skull_gap=2.0, core_depth=8.0, mask_voxel_size=1.5,
                             medial_wall="wall.label.gii")
    prepared = prepare_surface_scene(folder / "lh.surf.gii", options, base_dir=folder)
    scene = prepared.scene
    assert prepared.hausdorff < 0.8        # mm: 2.5 mm chords across the 2 mm-radius bend sag h^2 / 8r = 0.4 mm
    region = scene.regions[MEDIAL_WALL]
    assert abs(region.mean() - wall.mean()) < 0.05               # about the same share of the vertices
    assert np.all(scene.surface.vertices[region, 0] < -0.6 * 24.0)   # and on the flat medial side
    assert not scene.mask.lookup(scene.surface.vertices).any()
    assert any(line.startswith("medial wall:") for line in prepared.report)


def test_a_medial_wall_label_that_is_not_there_lists_the_labels(hemisphere):
    folder, _ = hemisphere
    options = SurfaceOptions(medial_wall=str(folder / "wall.label.gii"), medial_wall_label="cingulate")
    with pytest.raises(FoldframeError, match="no label 'cingulate' for the medial wall; labels: Medial_wall, precentral"):
        prepare_surface_scene(folder / "lh.surf.gii", options)


def test_two_unit_options_are_refused(hemisphere):
    folder, _ = hemisphere
    with pytest.raises(FoldframeError, match="give one of units, voxel_size, affine"):
        prepare_surface_scene(folder / "lh.surf.gii", SurfaceOptions(units="mm", voxel_size=0.5))


def test_holding_the_wall_needs_a_wall(hemisphere):
    folder, _ = hemisphere
    with pytest.raises(FoldframeError, match="wall_gap holds the medial wall: give medial_wall too"):
        prepare_surface_scene(folder / "lh.surf.gii", SurfaceOptions(skull_gap=2.0, wall_gap=1.0))


def test_without_a_mask_asked_for_the_default_skull_and_inner_tissue_are_built(hemisphere):
    folder, _ = hemisphere
    prepared = prepare_surface_scene(folder / "lh.surf.gii", SurfaceOptions(edge_length=2.5, mask_voxel_size=1.5))
    counts = prepared.scene.mask.counts()
    assert counts[1] > 0 and counts[4] > 0                      # skull and inner tissue
    assert "skull" in prepared.report[-1] and "(2.0 mm outside)" in prepared.report[-1]
    assert "the default" in prepared.report[-1]
    assert prepare_surface_scene(folder / "lh.surf.gii", SurfaceOptions(no_mask=True)).scene.mask is None


def test_freesurfers_cortex_label_gives_the_medial_wall_as_the_rest(hemisphere):
    folder, wall = hemisphere
    cortex = np.flatnonzero(~wall)
    lines = [f"{i} 0.0 0.0 0.0 0.0" for i in cortex]          # FreeSurfer's ASCII label: vertex, x, y, z, value
    (folder / "lh.cortex.label").write_text(f"#!ascii label\n{len(cortex)}\n" + "\n".join(lines) + "\n")
    prepared = prepare_surface_scene(folder / "lh.surf.gii", SurfaceOptions(medial_wall="lh.cortex.label",
                                                                            no_mask=True), base_dir=folder)
    assert np.array_equal(prepared.scene.regions[MEDIAL_WALL], wall)
    assert "the vertices its cortex label leaves out" in prepared.report[-2]
