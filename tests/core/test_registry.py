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


# --- the contract across plugin API versions -------------------------------------------------
FIRST_RELEASE_MODULE = '''"""A force plugin as the first release (plugin API 1) documented it."""
from foldframe import Force, Params, hookimpl, param


class OldPull(Force):
    """Pulls every vertex up."""

    name = "old-pull"

    class Params(Params):
        strength: float = param(1.0, "force", "pull per vertex")

    def add_force(self, state):
        state.force[:, 2] += self.params.strength


@hookimpl
def foldframe_register_forces():
    return [OldPull]
'''

MISSPELT_HOOK_MODULE = '''"""A force plugin whose hook name lacks its last letter."""
from foldframe.plugin import Force, hookimpl


class TypoPull(Force):
    name = "typo-pull"

    def add_force(self, state):
        state.force[:, 2] += 1.0


@hookimpl
def foldframe_register_plugin():
    return [TypoPull]
'''


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """``installed(name, module, source)``: a distribution NAME 1.0 whose entry point NAME is the
    module ``module`` with ``source``; the registry is discovered again without it afterwards."""
    from installed_dists import install_distribution

    def install(name: str, module: str, source: str) -> None:
        install_distribution(monkeypatch, tmp_path / name, name, "1.0", {module: source}, {name: module})

    yield install
    monkeypatch.undo()
    discover(refresh=True)


def test_a_first_release_package_is_listed_with_a_warning_naming_it_and_the_new_hook(installed, capsys):
    from foldframe.cli import main
    from foldframe.errors import PluginDeprecationWarning

    installed("foldframe-old-pull", "foldframe_old_pull", FIRST_RELEASE_MODULE)
    with pytest.warns(PluginDeprecationWarning) as caught:
        registry = discover(refresh=True)
    messages = [str(w.message) for w in caught]
    assert ("plugin foldframe-old-pull (module 'foldframe_old_pull') implements foldframe_register_forces, the "
            "hook of plugin API 1; rename it foldframe_register_plugins (API 2): foldframe_register_forces "
            "stops working in the next release") in messages
    assert any(m.startswith("foldframe.Force is plugin API 1; import it from foldframe.plugin") for m in messages)
    info = registry.force("old-pull")
    assert (info.distribution, info.version, info.kind) == ("foldframe-old-pull", "1.0", "force")

    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "force old-pull  (foldframe-old-pull 1.0)" in out and "strength = 1.0 [force]  pull per vertex" in out
    deprecated = [line for line in out.splitlines() if line.startswith("deprecated: ")]
    assert len(deprecated) == 1 and "foldframe-old-pull" in deprecated[0]
    assert "foldframe_register_plugins" in deprecated[0]


def _run_with(folder, *argv: str):
    """Run a fresh interpreter with ``folder`` on its path and Python's default warning filters."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")])}
    env.pop("PYTHONWARNINGS", None)
    done = subprocess.run([sys.executable, *argv], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def test_a_first_release_package_warns_under_pythons_default_warning_filters(installed, tmp_path):
    """A FutureWarning is shown by default; a DeprecationWarning raised in foldframe would not be."""
    installed("foldframe-old-pull", "foldframe_old_pull", FIRST_RELEASE_MODULE)
    done = _run_with(tmp_path / "foldframe-old-pull", "-c",
                     "from foldframe.core.registry import discover; print(sorted(discover().forces))")
    assert "'old-pull'" in done.stdout
    assert "PluginDeprecationWarning: plugin foldframe-old-pull (module 'foldframe_old_pull') implements " \
           "foldframe_register_forces" in done.stderr


def test_the_command_line_says_it_in_one_line(installed, tmp_path):
    installed("foldframe-old-pull", "foldframe_old_pull", FIRST_RELEASE_MODULE)
    done = _run_with(tmp_path / "foldframe-old-pull", "-m", "foldframe.cli", "schema")
    assert '"old-pull": {' in done.stdout  # its parameters are in the spec's schema
    assert done.stderr.splitlines() == [
        "foldframe: warning: foldframe.Force is plugin API 1; import it from foldframe.plugin (from foldframe.plugin "
        "import Force): foldframe.Force goes in the next release",
        "foldframe: warning: foldframe.Params is plugin API 1; import it from foldframe.plugin (from foldframe.plugin "
        "import Params): foldframe.Params goes in the next release",
        "foldframe: warning: foldframe.hookimpl is plugin API 1; import it from foldframe.plugin (from "
        "foldframe.plugin import hookimpl): foldframe.hookimpl goes in the next release",
        "foldframe: warning: foldframe.param is plugin API 1; import it from foldframe.plugin (from foldframe.plugin "
        "import param): foldframe.param goes in the next release",
        "foldframe: warning: plugin foldframe-old-pull (module 'foldframe_old_pull') implements "
        "foldframe_register_forces, the hook of plugin API 1; rename it foldframe_register_plugins (API 2): "
        "foldframe_register_forces stops working in the next release"]


def test_a_misspelt_hook_is_refused_in_one_line_naming_the_distribution_and_the_hook(installed, capsys):
    from foldframe.cli import main

    installed("foldframe-typo-pull", "foldframe_typo_pull", MISSPELT_HOOK_MODULE)
    registry = discover(refresh=True)
    assert registry.broken["foldframe-typo-pull"] == (
        "plugin foldframe-typo-pull (module 'foldframe_typo_pull') implements unknown hook "
        "'foldframe_register_plugin' (did you mean 'foldframe_register_plugins'?); foldframe's hooks: "
        "foldframe_register_plugins, foldframe_stage_done")
    assert "typo-pull" not in registry.forces and STANDARD_FORCES <= set(registry.forces)
    with pytest.raises(PluginError, match="unknown force plugin 'typo-pull'; .*failed to load: foldframe-typo-pull"):
        registry.force("typo-pull")

    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    [line] = [line for line in out.splitlines() if "typo" in line]
    assert line == f"broken foldframe-typo-pull: {registry.broken['foldframe-typo-pull']}"


def test_a_refused_module_leaves_no_hook_on_the_manager():
    module = types.ModuleType("foldframe_stage_typo")
    module.foldframe_stage_dnoe = hookimpl(lambda simulation, stage, name, seconds: None)
    registry = PluginRegistry()
    with pytest.raises(PluginError, match=r"foldframe-stage-typo .*unknown hook 'foldframe_stage_dnoe' "
                                          r"\(did you mean 'foldframe_stage_done'\?\)"):
        registry.add_module(module, "foldframe-stage-typo")
    assert not registry.plugin_manager.is_registered(module)
    registry.plugin_manager.check_pending()  # nothing of the refused module is pending


def test_a_hook_with_arguments_foldframe_does_not_pass_is_refused_in_one_line():
    module = types.ModuleType("foldframe_args")
    module.foldframe_register_plugins = hookimpl(lambda registry: [])
    with pytest.raises(PluginError) as caught:
        PluginRegistry().add_module(module, "foldframe-args")
    message = str(caught.value)
    assert message.startswith("plugin foldframe-args (module 'foldframe_args'): ") and "'registry'" in message
    assert "\n" not in message


def test_an_api_1_hook_returning_another_kind_is_refused():
    from foldframe.errors import PluginDeprecationWarning
    from foldframe.plugin import Constraint

    class Wall(Constraint):
        name = "wall"

    module = types.ModuleType("foldframe_wall")
    module.foldframe_register_forces = hookimpl(lambda: [Wall])
    with pytest.warns(PluginDeprecationWarning), pytest.raises(PluginError, match="Wall is a constraint"):
        PluginRegistry().add_module(module, "foldframe-wall")


def test_plugins_prints_the_plugin_api_version_and_what_changed(capsys):
    from foldframe.cli import main
    from foldframe.plugin import API_VERSION

    assert main(["plugins"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"plugin API {API_VERSION}; changed from API {API_VERSION - 1}:" and API_VERSION == 2
    assert "foldframe_register_plugins, replaces foldframe_register_forces" in lines[1]
