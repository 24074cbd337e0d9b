"""Regional growth: a different growth rate on the faces of one region (hypothesis 3)."""
from __future__ import annotations

import math

import nibabel as nib
import numpy as np
import pydantic
import pytest

from foldframe.core.declarations import check_declarations
from foldframe.errors import PluginError
from foldframe.core.registry import PluginRegistry
from foldframe_plugins import regional_growth
from foldframe_plugins.logistic_growth import LogisticGrowth, LogisticGrowthParams
from foldframe_plugins.regional_growth import RegionalGrowth, RegionalGrowthParams
from foldframe.core.declarations import setup_plugins


@pytest.fixture
def top_state(make_state):
    """A state whose scene has a region 'top' (z > 5 mm) and 'bottom' (z < -5 mm)."""
    state = make_state()
    z = state.position[:, 2]
    state.scene.regions.update(top=z > 5.0, bottom=z < -5.0)
    return state


def grown(state, **params) -> RegionalGrowth:
    """logistic-growth (m = 0.002) then regional-growth, in spec order."""
    plugin = RegionalGrowth(RegionalGrowthParams(**params))
    setup_plugins(state, [LogisticGrowth(LogisticGrowthParams(m=0.002)), plugin])
    return plugin


def majority_faces(state, vertex_mask):
    return vertex_mask[state.surface.faces].sum(axis=1) >= 2


def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(regional_growth)
    assert registry.force("regional-growth").cls is RegionalGrowth


def test_factor_halves_the_rate_in_a_scene_region(top_state):
    plugin = grown(top_state, region="top", factor=0.5)
    inside = majority_faces(top_state, top_state.scene.regions["top"])
    np.testing.assert_array_equal(plugin.region_vertices, top_state.scene.regions["top"])
    np.testing.assert_array_equal(plugin.region_faces, inside)
    assert 0 < inside.sum() < len(inside)
    np.testing.assert_array_equal(top_state.growth_rate[inside], 0.001)
    np.testing.assert_array_equal(top_state.growth_rate[~inside], 0.002)


def test_a_face_needs_two_of_its_vertices_in_the_region(top_state):
    faces = top_state.surface.faces
    count = top_state.scene.regions["top"][faces].sum(axis=1)
    plugin = grown(top_state, region="top", m=0.01)
    assert np.any(count == 1) and not plugin.region_faces[count == 1].any()
    assert plugin.region_faces[count >= 2].all()


def test_region_grows_by_its_own_closed_form(top_state):
    plugin = grown(top_state, region="top", factor=0.5)
    growth = LogisticGrowth(LogisticGrowthParams(m=0.002))  # already set up by grown()
    for _ in range(4000):
        growth.update(top_state, 0.05)
    inside = plugin.region_faces
    np.testing.assert_allclose(top_state.growth[inside], 3 / (1 + 2 * math.exp(-0.001 * 200)), atol=1e-12)
    np.testing.assert_allclose(top_state.growth[~inside], 3 / (1 + 2 * math.exp(-0.002 * 200)), atol=1e-12)


def test_sphere_selector(top_state):
    top = top_state.position[np.argmax(top_state.position[:, 2])]
    plugin = grown(top_state, sphere={"centre": top.tolist(), "radius": 4.0}, m=0.004)
    np.testing.assert_array_equal(plugin.region_vertices, np.linalg.norm(top_state.position - top, axis=1) <= 4.0)
    np.testing.assert_array_equal(top_state.growth_rate[plugin.region_faces], 0.004)


def test_slab_selector(top_state):
    plugin = grown(top_state, slab={"point": [0, 0, 0], "normal": [0, 0, 2], "half_width": 2.0}, factor=2.0)
    np.testing.assert_array_equal(plugin.region_vertices, np.abs(top_state.position[:, 2]) <= 2.0)
    np.testing.assert_allclose(top_state.growth_rate[plugin.region_faces], 0.004)


def test_npy_files(top_state, tmp_path):
    top = top_state.scene.regions["top"]
    np.save(tmp_path / "top.npy", top)
    np.testing.assert_array_equal(grown(top_state, file=tmp_path / "top.npy", factor=0.5).region_vertices, top)
    labels = np.where(top, 7, np.where(top_state.scene.regions["bottom"], 3, 0))
    np.save(tmp_path / "labels.npy", labels)
    plugin = grown(top_state, file=str(tmp_path / "labels.npy"), label=3, factor=0.5)
    np.testing.assert_array_equal(plugin.region_vertices, top_state.scene.regions["bottom"])
    with pytest.raises(PluginError, match=r"labels.npy holds several nonzero values.*known: 3, 7"):
        grown(top_state, file=tmp_path / "labels.npy", factor=0.5)


def test_gifti_label_file(top_state, tmp_path):
    keys = np.where(top_state.scene.regions["top"], 2, np.where(top_state.scene.regions["bottom"], 5, 0))
    table = nib.gifti.GiftiLabelTable()
    for key, name in [(0, "???"), (2, "central"), (5, "occipital")]:
        label = nib.gifti.GiftiLabel(key=key)
        label.label = name
        table.labels.append(label)
    image = nib.gifti.GiftiImage(labeltable=table, darrays=[
        nib.gifti.GiftiDataArray(keys.astype(np.int32), intent="NIFTI_INTENT_LABEL", datatype="NIFTI_TYPE_INT32")])
    path = tmp_path / "lh.regions.label.gii"
    nib.save(image, path)
    plugin = grown(top_state, file=path, label="occipital", factor=0.5)
    np.testing.assert_array_equal(plugin.region_vertices, top_state.scene.regions["bottom"])
    by_key = grown(top_state, file=path, label=2, factor=0.5)
    np.testing.assert_array_equal(by_key.region_vertices, top_state.scene.regions["top"])
    with pytest.raises(PluginError, match=r"unknown label 'frontal' in .*label.gii; known: 0='\?\?\?', 2='central'"):
        grown(top_state, file=path, label="frontal", factor=0.5)


def test_freesurfer_annot_and_label_files(top_state, tmp_path):
    top = top_state.scene.regions["top"]
    annot = tmp_path / "lh.aparc.annot"
    ctab = np.array([[25, 5, 25, 0, 0], [220, 20, 10, 0, 0]], dtype=np.int32)
    nib.freesurfer.write_annot(str(annot), top.astype(np.int32), ctab, [b"unknown", b"precentral"],
                               fill_ctab=True)
    np.testing.assert_array_equal(grown(top_state, file=annot, label="precentral", factor=0.5).region_vertices, top)
    np.testing.assert_array_equal(grown(top_state, file=annot, factor=0.5).region_vertices, top)  # one label besides 0
    vertices = np.flatnonzero(top)
    label = tmp_path / "lh.top.label"
    rows = "\n".join(f"{v} {x:.3f} {y:.3f} {z:.3f} 0.0" for v, (x, y, z) in zip(vertices, top_state.position[vertices]))
    label.write_text(f"#!ascii label\n{len(vertices)}\n{rows}\n")
    np.testing.assert_array_equal(grown(top_state, file=label, factor=0.5).region_vertices, top)


def test_errors_name_the_value_and_the_known_ones(top_state, tmp_path):
    with pytest.raises(PluginError, match=r"unknown region 'central' .*known: bottom, top$"):
        grown(top_state, region="central", factor=0.5)
    with pytest.raises(PluginError, match=r"label file .*missing.npy not found"):
        grown(top_state, file=tmp_path / "missing.npy", factor=0.5)
    np.save(tmp_path / "short.npy", np.zeros(10, dtype=bool))
    with pytest.raises(PluginError, match=r"short.npy has 10 values, expected one per vertex \(162\)"):
        grown(top_state, file=tmp_path / "short.npy", factor=0.5)
    with pytest.raises(PluginError, match=r"unknown label file kind"):
        grown(top_state, file=tmp_path / "regions.nii", factor=0.5)
    with pytest.raises(PluginError, match=r"holds no face"):
        grown(top_state, sphere={"centre": [100, 0, 0], "radius": 1.0}, factor=0.5)


def test_must_come_after_logistic_growth():
    regional = RegionalGrowth(RegionalGrowthParams(region="top", factor=0.5))
    logistic = LogisticGrowth(LogisticGrowthParams(m=0.002))
    with pytest.raises(PluginError, match="'regional-growth' needs 'logistic-growth' in the run"):
        check_declarations([regional])
    with pytest.raises(PluginError, match="'regional-growth' must be listed after 'logistic-growth'"):
        check_declarations([regional, logistic])
    check_declarations([logistic, regional])


@pytest.mark.parametrize("bad", [
    {"factor": 0.5},                                              # no selector
    {"region": "top", "sphere": {"centre": [0, 0, 0], "radius": 1}, "factor": 0.5},
    {"region": "top"},                                            # no rate
    {"region": "top", "factor": 0.5, "m": 0.001},
    {"region": "top", "label": "x", "factor": 0.5},               # label without file
    {"sphere": {"centre": [0, 0], "radius": 1}, "factor": 0.5},
    {"sphere": {"centre": [0, 0, 0], "radius": -1}, "factor": 0.5},
    {"slab": {"point": [0, 0, 0], "normal": [0, 0, 0], "half_width": 1}, "factor": 0.5},
    {"region": "top", "factor": -0.5},
    {"region": "top", "factor": 0.5, "colour": "red"},
])
def test_bad_params_are_refused(bad):
    with pytest.raises(pydantic.ValidationError):
        RegionalGrowthParams(**bad)


def test_selector_message_is_clear():
    with pytest.raises(pydantic.ValidationError, match="exactly one of region, file, sphere, slab.*got region, sphere"):
        RegionalGrowthParams(region="top", sphere={"centre": [0, 0, 0], "radius": 1}, factor=0.5)
