"""Declared variables are checked when a simulation is built: one line naming plugin and variable."""
import numpy as np
import pytest

from foldframe.core.declarations import check_declarations, setup_plugins
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.core.state import State
from foldframe.io.scenes import builtin_scene
from foldframe.plugin import Force, PluginError, Variable


def force(name, reads=(), writes=(), provides=None, runs_after=()):
    attrs = {"name": name, "reads": tuple(reads), "writes": tuple(writes), "provides": provides or {},
             "runs_after": tuple(runs_after), "add_force": lambda self, state: None}
    return type(name.title().replace("-", ""), (Force,), attrs)(None)


def test_reading_what_nobody_provides_is_refused_naming_both():
    with pytest.raises(PluginError, match=r"^plugin 'tether' reads 'anchor': no core variable and no plugin"):
        check_declarations([force("tether", reads=["anchor"])])


def test_reading_what_a_later_plugin_provides_is_refused():
    anchors = force("anchors", provides={"anchor": Variable(("vertex", "xyz"), "mm", "anchor points")})
    tether = force("tether", reads=["anchor"])
    with pytest.raises(PluginError, match="provided by 'anchors', listed after 'tether'"):
        check_declarations([tether, anchors])
    assert "anchor" in check_declarations([anchors, tether])


def test_two_writers_of_a_variable_that_is_not_shared_are_refused():
    with pytest.raises(PluginError, match=r"'growth-a' and 'growth-b' both write 'mass', which is not shared"):
        check_declarations([force("growth-a", writes=["mass"]), force("growth-b", writes=["mass"])])
    check_declarations([force("a", writes=["growth_rate"]), force("b", writes=["growth_rate"])])  # shared


def test_a_force_may_not_write_positions():
    with pytest.raises(PluginError, match="force plugin 'pusher' writes 'position'"):
        check_declarations([force("pusher", writes=["position"])])


def test_a_name_provided_twice_or_a_core_name_provided_is_refused():
    var = Variable(("one",), "", "a counter")
    with pytest.raises(PluginError, match="'a' and 'b' both provide 'counter'"):
        check_declarations([force("a", provides={"counter": var}), force("b", provides={"counter": var})])
    with pytest.raises(PluginError, match="provides 'mass', which is a core variable"):
        check_declarations([force("a", provides={"mass": var})])


def test_the_core_allocates_provided_arrays_from_their_declaration():
    scene = builtin_scene("fetal22", subdivisions=3)
    state = State.initial(scene)
    provider = force("p", provides={"per_edge": Variable(("edge",), "mm", "x", fill=2.5),
                                    "per_voxel": Variable(("i", "j", "k"), "", "y", dtype="uint8"),
                                    "flags": Variable(("vertex",), "", "z", dtype="bool")})
    setup_plugins(state, [provider])
    assert state.extra["per_edge"].shape == (len(scene.surface.edges),) and np.all(state.extra["per_edge"] == 2.5)
    assert state.extra["per_voxel"].shape == scene.mask.labels.shape and state.extra["per_voxel"].dtype == np.uint8
    assert state.extra["flags"].dtype == bool
    assert "per_edge" in state.arrays()  # so checkpoints hold it


def test_a_simulation_is_refused_before_any_setup_runs():
    ran = []

    class Tether(Force):
        name = "tether"
        reads = ("anchor",)

        def setup(self, state):
            ran.append(True)

    with pytest.raises(PluginError, match="'tether' reads 'anchor'"):
        Simulation(builtin_scene("fetal22", subdivisions=3), [Tether(None)], [], time_settings=TimeSettings(t_end=1))
    assert not ran


def test_every_standard_plugin_declares_what_it_touches():
    from foldframe.core.registry import discover

    registry = discover()
    for info in [*registry.forces.values(), *registry.constraints.values()]:
        cls = info.cls
        plugin = cls.__new__(cls)
        check_declarations([plugin] if not cls.runs_after else [
            registry.force(name).cls.__new__(registry.force(name).cls) for name in cls.runs_after] + [plugin])
