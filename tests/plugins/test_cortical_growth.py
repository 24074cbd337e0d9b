"""cortical-growth: the tangential growth tensor of a cortical layer, one step late, with the nodal rest
volumes and masses that follow it."""
import numpy as np
import pytest
from pydantic import ValidationError

from foldframe.core.declarations import setup_plugins
from foldframe.core.state import State
from foldframe.testing import make_volume_scene
from foldframe_plugins.cortical_growth import CorticalGrowth, CorticalGrowthParams, tallinen_mask
from foldframe_plugins._tet_kernels import rest_shape_inverses
from foldframe_plugins.neo_hookean import NeoHookean, NeoHookeanParams


def grown(**params):
    state = State.initial(make_volume_scene(3), density=0.01)
    neo, growth = NeoHookean(NeoHookeanParams()), CorticalGrowth(CorticalGrowthParams(mask="none", **params))
    setup_plugins(state, [neo, growth])
    growth.neo = neo  # the force sum that follows an update (rest volumes, then masses)
    return state, growth


def sum_forces(state, growth):
    """The two plugins' force sum, in spec order: neo-hookean sums the grown rest volumes, growth sets the masses."""
    growth.neo.add_force(state)
    growth.add_force(state)


def rest_shape_inverse(state):
    """``Ar^-1 = (G Ar0)^-1`` of every tet from the growth stretches and directions the plugin wrote."""
    extra = state.extra
    return rest_shape_inverses(extra["reference_position"], state.scene.volume.tets, extra["growth_direction"],
                               extra["growth_tangential"], extra["growth_normal"])


def expected_inverse(state, growth, t_then):
    """``(G Ar0)^-1`` from the docstring's formula, with numpy, at the earlier time's amount and fraction."""
    x = state.extra["reference_position"]
    tets = state.scene.volume.tets
    ar0 = np.stack([x[tets[:, k]] - x[tets[:, 0]] for k in (1, 2, 3)], axis=2)
    h = growth.thickness(t_then)
    gm = growth.mean_mask / (1 + np.exp(growth.params.sharpness * (growth.mean_depth / h - 1)))
    n = growth.normal
    s = gm * growth.amount(t_then)
    c = growth.params.core_ratio * (1 - gm) * growth.amount(t_then)
    g = (1 + c + s)[:, None, None] * np.eye(3) - s[:, None, None] * n[:, :, None] * n[:, None, :]
    return np.linalg.inv(g @ ar0), np.linalg.det(g @ ar0)


@pytest.mark.parametrize("core_ratio", [0.0, 0.5])
def test_the_update_from_t_grows_the_rest_shapes_by_the_amount_at_t(core_ratio):
    state, growth = grown(rate=1.829, thickness=0.5, core_ratio=core_ratio)
    state.t = 0.29
    growth.update(state, 0.01)  # reaches t = 0.3: the fractions of H(0.3), which the next update grows with
    state.t = 0.3
    growth.update(state, 0.01)
    inverse, det = expected_inverse(state, growth, 0.3)
    assert np.abs(rest_shape_inverse(state) - inverse).max() < 1e-12
    sum_forces(state, growth)
    assert state.extra["rest_node_volume"].sum() == pytest.approx(det.sum() / 6, rel=1e-12)
    assert np.allclose(state.mass, 0.01 * state.extra["rest_node_volume"], rtol=1e-15)
    # and the shear moduli of the later time
    h = growth.thickness(0.31)
    fraction = growth.mean_mask / (1 + np.exp(10 * (growth.mean_depth / h - 1)))
    assert np.allclose(state.extra["cortical_fraction"], fraction, rtol=1e-14)


def test_the_growth_is_tangential_near_the_surface_and_none_deep_inside():
    state, growth = grown(rate=1.0, thickness=0.2, sharpness=50.0)
    state.t = 1.0
    growth.update(state, 0.0)
    growth.update(state, 0.0)  # the second grows with the fractions of t = 1
    x = state.extra["reference_position"]
    tets = state.scene.volume.tets
    ar0 = np.stack([x[tets[:, k]] - x[tets[:, 0]] for k in (1, 2, 3)], axis=2)
    g = np.linalg.inv(ar0 @ rest_shape_inverse(state))  # Ar0 Ar^-1 = G^-1
    # each tet grows by 1 + gm a in the plane normal to its growth normal and not along it
    unit = np.linalg.norm(growth.normal, axis=1) > 0.5  # (a tet whose corners' normals cancel grows isotropically)
    along = np.einsum("ei,eij,ej->e", growth.normal, g, growth.normal)
    assert unit.mean() > 0.8 and np.allclose(along[unit], 1.0, atol=1e-12)
    shallow = unit & (growth.mean_depth < 0.5 * 0.2)
    deep = unit & (growth.mean_depth > 2 * 0.2)
    assert shallow.any() and deep.any()
    assert (np.linalg.det(g[shallow]) > 3.5).all()  # (1 + a)^2 = 4 where gm ~ 1
    assert np.allclose(np.linalg.det(g[deep]), 1.0, atol=1e-6)


def test_the_first_force_sum_sees_no_growth():
    state, growth = grown(rate=1.829)
    sum_forces(state, growth)
    x = state.extra["reference_position"]
    assert np.allclose(state.extra["rest_node_volume"], state.scene.volume.nodal_volumes(x), rtol=1e-14)


def test_the_laws():
    assert CorticalGrowth(CorticalGrowthParams(rate=2.0)).amount(0.25) == 0.5
    logistic = CorticalGrowth(CorticalGrowthParams(law="logistic", rate=10.0, amount=2.0, midpoint=0.5))
    assert logistic.amount(0.0) == pytest.approx(0.0, abs=1e-15)
    assert logistic.amount(0.5) == pytest.approx(2.0 * (0.5 - 1 / (1 + np.exp(5.0))))
    table = CorticalGrowth(CorticalGrowthParams(law="table", times=(0.0, 1.0), amounts=(0.0, 3.0)))
    assert table.amount(0.5) == 1.5
    with pytest.raises(ValidationError, match="increasing"):
        CorticalGrowthParams(law="table", times=(0.0, 0.0), amounts=(0.0, 1.0))


def test_the_presets_mask_is_zero_near_the_basal_ganglia_and_one_outside():
    x = np.array([[-0.1, 0.0, 0.05], [-0.1, 0.55, 0.05], [0.0, 0.9, 0.0]])
    assert tallinen_mask(x) == pytest.approx([0.0, 1.0 - 10.0 * (0.6 - 0.55), 1.0])
