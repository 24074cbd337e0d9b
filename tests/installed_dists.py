"""A plugin distribution installed for a test as pip leaves one: its modules and a
``NAME-VERSION.dist-info`` folder (``METADATA``, ``entry_points.txt``) in a folder put on
``sys.path``, where ``importlib.metadata`` finds it.  Much faster than running pip, and the
distribution is found through the ``foldframe`` entry-point group like any installed one."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest


def install_distribution(monkeypatch: pytest.MonkeyPatch, folder: Path, name: str, version: str,
                         modules: dict[str, str], entry_points: dict[str, str]) -> Path:
    """Write ``modules`` (module name -> source) and the dist-info of ``name`` ``version`` whose
    ``foldframe`` entry points are ``entry_points`` (entry-point name -> module) into ``folder``,
    and put ``folder`` first on ``sys.path`` until ``monkeypatch`` is undone.  The modules leave
    ``sys.modules`` then too."""
    folder.mkdir(parents=True, exist_ok=True)
    for module, source in modules.items():
        (folder / f"{module}.py").write_text(source)
        monkeypatch.delitem(sys.modules, module, raising=False)
        monkeypatch.setitem(sys.modules, module, None)  # recorded, so that undo removes it ...
        monkeypatch.delitem(sys.modules, module)        # ... and absent now, so it is imported afresh
    info = folder / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(
        "[foldframe]\n" + "".join(f"{ep} = {module}\n" for ep, module in entry_points.items()))
    monkeypatch.syspath_prepend(str(folder))
    return folder
