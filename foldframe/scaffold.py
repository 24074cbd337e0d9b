"""``foldframe new-plugin NAME``: write a working force-plugin package from the templates shipped
in ``foldframe/templates/force_plugin/`` (``string.Template`` files, ``$name`` placeholders).

The package written for ``NAME = "my-force"``::

    foldframe-my-force/
        pyproject.toml                 # the entry point: my-force = "foldframe_my_force"
        README.md
        foldframe_my_force/__init__.py # MyForceParams, one @njit kernel, MyForce, the hook
        tests/test_my_force.py         # checks from foldframe.testing
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from string import Template

from foldframe.errors import FoldframeError

TEMPLATES = "templates/force_plugin"
NAME_PATTERN = re.compile(r"[a-z][a-z0-9]*(-[a-z0-9]+)*")


@dataclass(frozen=True)
class PluginNames:
    """The names derived from a plugin name: ``my-force`` gives distribution ``foldframe-my-force``,
    module ``foldframe_my_force``, class ``MyForce`` and function stem ``my_force``."""

    name: str
    distribution: str
    module: str
    cls: str
    function: str


def plugin_names(name: str) -> PluginNames:
    """Check ``name`` (lower-case words joined by hyphens; a leading ``foldframe-`` is dropped)."""
    base = name.removeprefix("foldframe-")
    if not NAME_PATTERN.fullmatch(base):
        raise FoldframeError(f"new-plugin: name {name!r}: expected lower-case letters and digits in words joined "
                             "by '-', starting with a letter (e.g. 'pressure' or 'radial-glia')")
    words = base.split("-")
    return PluginNames(name=base, distribution=f"foldframe-{base}", module="foldframe_" + "_".join(words),
                       cls="".join(w.capitalize() for w in words), function="_".join(words))


def write_force_plugin(name: str, out: Path | None = None) -> list[Path]:
    """Write the package for plugin ``name`` into ``out`` (default ``./foldframe-NAME``); return the files.

    ``out`` must not exist or be an empty folder (a FoldframeError otherwise: nothing is overwritten).
    """
    import foldframe

    names = plugin_names(name)
    out = Path(out) if out is not None else Path(names.distribution)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FoldframeError(f"new-plugin: {out} already exists and is not an empty folder; choose another --out")
    values = {"name": names.name, "distribution": names.distribution, "module": names.module, "cls": names.cls,
              "function": names.function, "foldframe_version": foldframe.__version__}
    layout = {
        "pyproject.toml.tmpl": Path("pyproject.toml"),
        "README.md.tmpl": Path("README.md"),
        "module.py.tmpl": Path(names.module) / "__init__.py",
        "test_module.py.tmpl": Path("tests") / f"test_{names.function}.py",
    }
    templates = resources.files("foldframe").joinpath(TEMPLATES)
    texts = {out / relative: Template(templates.joinpath(template).read_text(encoding="utf-8")).substitute(values)
             for template, relative in layout.items()}  # all rendered before anything is written
    for path, text in texts.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return list(texts)
