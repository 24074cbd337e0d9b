"""The embedded anatomical scene: a 22-week-sized real hemisphere, its medial wall marked and held."""
import numpy as np

from foldframe.experiments.paper_model import hypotheses_dir
from foldframe.experiments.spec_loader import load_plan
from foldframe.geometry.intersections import has_self_intersections
from foldframe.io.scenes import builtin_region_names, builtin_scene


def test_it_is_a_fetal_sized_hemisphere_with_its_medial_wall_on_the_medial_side():
    scene = builtin_scene("anatomical22")
    vertices, faces = scene.surface.vertices, scene.surface.faces
    assert len(vertices) == 6091
    assert abs(np.ptp(vertices[:, 1]) - 65.0) < 0.05              # mm, fetal22's fronto-occipital length
    assert 20.0 < np.ptp(vertices[:, 0]) < 30.0                   # one hemisphere's width
    wall = scene.regions["medial_wall"]
    assert 0.05 < wall.mean() < 0.15
    assert np.median(vertices[wall, 0]) > np.percentile(vertices[:, 0], 80)   # medial side faces +x
    assert not has_self_intersections(vertices, faces)
    assert not scene.mask.lookup(vertices).any()
    assert builtin_region_names("anatomical22") == ["medial_wall"]


def test_its_continuum_preset_loads_with_the_wall_not_growing():
    plan = load_plan(hypotheses_dir() / "continuum" / "anatomical22.toml")
    assert plan.spec.scene.builtin == "anatomical22"
    assert plan.spec.forces["regional-growth"] == {"region": "medial_wall", "m": 0.0}
