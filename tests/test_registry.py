"""Plugins are found through the entry-point group; a broken one is reported and the rest work."""
import types

import pytest

from foldframe.errors import PluginError
from foldframe.core.hookspecs import hookimpl
from foldframe.core.plugin_api import Force, Params, param
from foldframe.core.registry import PluginRegistry, discover

STANDARD_FORCES = {"elasticity", "bending", "logistic-growth", "regional-growth", "damping", "axon-tension"}


def test_standard_plugins_are_found_like_any_third_party_plugin():
    registry = discover(refresh=True)
    assert STANDARD_FORCES <= set(registry.forces)
    assert {"skull", "self-intersection"} <= set(registry.constraints)
    assert registry.force("elasticity").distribution == "foldframe"


def test_a_module_registered_by_hand_adds_its_force():
    class Pull(Force):
        name = "pull"

        class Params(Params):
            strength: float = param(1.0, "force", "pull strength")

        def add_force(self, state):
            state.force[:, 2] += self.params.strength

    module = types.SimpleNamespace(foldframe_register_plugins=hookimpl(lambda: [Pull]))
    registry = PluginRegistry()
    registry.add_module(module, "my-dist", "1.2")
    assert registry.force("pull").cls is Pull and registry.force("pull").version == "1.2"


def test_unknown_and_broken_plugins_give_one_line_errors():
    registry = PluginRegistry()
    registry.broken["fancy"] = "ImportError: no module named fancy_dep (from fancy-dist)"
    with pytest.raises(PluginError, match="unknown force plugin 'nope'"):
        registry.force("nope")
    with pytest.raises(PluginError, match="'fancy' failed to load: ImportError"):
        registry.force("fancy")


def test_a_plugin_that_fails_to_import_does_not_take_the_others_down(monkeypatch):
    import importlib.metadata as md

    real = md.entry_points

    def with_broken(group=None, **kw):
        eps = list(real(group=group, **kw))
        eps.append(md.EntryPoint(name="broken-one", value="foldframe_no_such_module", group="foldframe"))
        return eps

    monkeypatch.setattr(md, "entry_points", with_broken)
    registry = discover(refresh=True)
    assert "broken-one" in registry.broken and "ModuleNotFoundError" in registry.broken["broken-one"]
    assert STANDARD_FORCES <= set(registry.forces)
    discover(refresh=True)


def test_a_hook_returning_a_non_plugin_is_refused():
    module = types.SimpleNamespace(foldframe_register_plugins=hookimpl(lambda: [int]))
    with pytest.raises(PluginError, match="not a subclass of Force, Constraint or Integrator"):
        PluginRegistry().add_module(module, "bad-dist")


def test_a_plugin_with_a_syntax_error_is_reported_at_its_own_file_and_line(monkeypatch, tmp_path):
    import importlib.metadata as md
    import sys

    (tmp_path / "foldframe_typo_plugin.py").write_text("x = 1\ndef broken(:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    real = md.entry_points

    def with_typo(group=None, **kw):
        return [*real(group=group, **kw),
                md.EntryPoint(name="typo", value="foldframe_typo_plugin", group="foldframe")]

    monkeypatch.setattr(md, "entry_points", with_typo)
    registry = discover(refresh=True)
    assert "foldframe_typo_plugin.py:2: " in registry.broken["typo"]
    assert "SyntaxError" in registry.tracebacks["typo"]
    sys.modules.pop("foldframe_typo_plugin", None)
    discover(refresh=True)
