"""``foldframe plugins --traceback`` and the global ``foldframe --traceback``: for plugin authors
debugging, the full traceback instead of the one line a user gets."""
from __future__ import annotations

import importlib.metadata as md

import pytest

from foldframe.cli import main
from foldframe.core.registry import discover
from foldframe.errors import FoldframeError

BROKEN_MODULE = '''"""A plugin module that fails at import."""
def helper():
    raise ValueError("boom: the plugin's own bug")
helper()
'''


@pytest.fixture
def broken_plugin(tmp_path, monkeypatch):
    """An entry point ``kit-broken`` whose module raises at line 3 on import; the registry rediscovered."""
    (tmp_path / "foldframe_kit_broken.py").write_text(BROKEN_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    real = md.entry_points

    def with_broken(group=None, **kw):
        eps = list(real(group=group, **kw))
        if group == "foldframe":
            eps.append(md.EntryPoint(name="kit-broken", value="foldframe_kit_broken", group="foldframe"))
        return eps

    monkeypatch.setattr(md, "entry_points", with_broken)
    discover(refresh=True)
    yield tmp_path / "foldframe_kit_broken.py"
    monkeypatch.undo()
    discover(refresh=True)


def test_plugins_lists_a_broken_plugin_in_one_line_and_its_traceback_on_request(broken_plugin, capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    line = next(line for line in out.splitlines() if line.startswith("broken kit-broken:"))
    assert "ValueError: boom: the plugin's own bug" in line and f"{broken_plugin}:3" in line
    assert "Traceback" not in out

    for argv in (["plugins", "--traceback"], ["--traceback", "plugins"]):
        assert main(argv) == 0
        out = capsys.readouterr().out
        after = out[out.index("broken kit-broken:"):]
        assert "Traceback (most recent call last)" in after
        assert f'File "{broken_plugin}", line 4' in after and f'File "{broken_plugin}", line 3, in helper' in after
        assert "elasticity" in out  # the other plugins are still listed


def test_the_global_flag_reraises_with_the_plugins_import_traceback(broken_plugin, write_spec, capsys):
    spec = write_spec(extra="[forces.kit-broken]\n")
    assert main(["run", str(spec), "--no-progress"]) == 2  # a user sees one line
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'kit-broken' failed to load: ValueError" in err

    with pytest.raises(FoldframeError, match="forces.kit-broken: .*'kit-broken' failed to load"):
        main(["--traceback", "run", str(spec), "--no-progress"])
    err = capsys.readouterr().err
    assert err.startswith("plugin 'kit-broken' failed to load:\nTraceback (most recent call last)")
    assert f'File "{broken_plugin}", line 3, in helper' in err


def test_the_global_flag_reraises_a_users_mistake_too(write_spec):
    spec = write_spec(extra="[forces.springz]\nk = 1\n")
    assert main(["run", str(spec), "--no-progress"]) == 2
    with pytest.raises(FoldframeError, match="unknown force plugin 'springz'"):
        main(["--traceback", "run", str(spec), "--no-progress"])
