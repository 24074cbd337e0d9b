"""Finding plugins: the ``foldframe`` entry-point group, through pluggy.

The core never imports ``plugins/`` by name: the standard plugins are found
like any third-party one.  A plugin module that fails to import is recorded in
:attr:`PluginRegistry.broken` (name and one-line reason) and the others still work.

One hook registers every kind (``foldframe_register_plugins``); each class says its own
``kind``: forces, constraints and integrators.  The core's
explicit :class:`~foldframe.core.newmark.NewmarkIntegrator` (``"newmark"``) is in every
registry, discovered or built by hand, so the default spec always runs.
"""
from __future__ import annotations

import importlib.metadata as metadata
import traceback
from dataclasses import dataclass, field

import pluggy

from foldframe.core import hookspecs
from foldframe.errors import PluginError
from foldframe.core.integrator_api import Integrator
from foldframe.core.plugin_api import Constraint, Force, Plugin

ENTRY_POINT_GROUP = "foldframe"


@dataclass(frozen=True)
class PluginInfo:
    """A registered plugin class (force, constraint or integrator) and where it came from."""

    cls: type[Plugin] | type[Integrator]
    distribution: str
    version: str

    @property
    def name(self) -> str:
        return self.cls.name

    @property
    def kind(self) -> str:
        return self.cls.kind


def _builtin_integrators() -> dict[str, PluginInfo]:
    """The core's own integrator, ``newmark``, present in every registry."""
    import foldframe
    from foldframe.core.newmark import NewmarkIntegrator

    return {NewmarkIntegrator.name: PluginInfo(cls=NewmarkIntegrator, distribution="foldframe",
                                               version=foldframe.__version__)}


@dataclass
class PluginRegistry:
    """All plugins found, by kind and name."""

    forces: dict[str, PluginInfo] = field(default_factory=dict)
    constraints: dict[str, PluginInfo] = field(default_factory=dict)
    integrators: dict[str, PluginInfo] = field(default_factory=_builtin_integrators)
    broken: dict[str, str] = field(default_factory=dict)
    tracebacks: dict[str, str] = field(default_factory=dict)
    """The full traceback of each broken plugin (``foldframe plugins --traceback``)."""
    plugin_manager: pluggy.PluginManager = field(default_factory=lambda: plugin_manager(), repr=False)
    """The one manager the registered modules live on."""

    def all(self) -> list[PluginInfo]:
        return [*self.forces.values(), *self.constraints.values(), *self.integrators.values()]

    def force(self, name: str) -> PluginInfo:
        return self._get(self.forces, name, "force")

    def constraint(self, name: str) -> PluginInfo:
        return self._get(self.constraints, name, "constraint")

    def integrator(self, name: str) -> PluginInfo:
        return self._get(self.integrators, name, "integrator")

    def _get(self, table: dict[str, PluginInfo], name: str, kind: str) -> PluginInfo:
        if name in table:
            return table[name]
        if name in self.broken:
            raise PluginError(f"{kind} plugin '{name}' failed to load: {self.broken[name]}")
        raise PluginError(f"unknown {kind} plugin '{name}'; known: {', '.join(sorted(table)) or 'none'}")

    def add_module(self, module: object, distribution: str = "(registered)", version: str = "") -> None:
        """Register the plugin classes that ``module``'s ``foldframe_register_plugins`` returns
        (used by tests, too).  Each class goes to the table of its ``kind``."""
        if not self.plugin_manager.is_registered(module):
            self.plugin_manager.register(module)
        impl = getattr(module, "foldframe_register_plugins", None)
        if impl is None:
            return
        for cls in impl():
            self._add(cls, distribution, version)

    def _add(self, cls: type, dist: str, version: str) -> None:
        kind = getattr(cls, "kind", None) if isinstance(cls, type) else None
        base = {"force": Force, "constraint": Constraint, "integrator": Integrator}.get(kind)
        if base is None or not issubclass(cls, base):
            raise PluginError(f"plugin from {dist}: {cls!r} is not a subclass of Force, Constraint or Integrator")
        table = {"force": self.forces, "constraint": self.constraints, "integrator": self.integrators}[kind]
        table[cls.name] = PluginInfo(cls=cls, distribution=dist, version=version)


def _where(exc: BaseException) -> str:
    """``file:line: `` of the innermost frame of ``exc`` outside the import machinery ("" if none);
    for a syntax error, the offending line of the plugin's file."""
    if isinstance(exc, SyntaxError) and exc.filename:
        return f"{exc.filename}:{exc.lineno}: "
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "importlib" not in f.filename]
    return f"{frames[-1].filename}:{frames[-1].lineno}: " if frames else ""


def plugin_manager() -> pluggy.PluginManager:
    """A pluggy manager with foldframe's hook specifications."""
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    return pm


_DISCOVERED: PluginRegistry | None = None


def discover(refresh: bool = False) -> PluginRegistry:
    """Load every entry point of the ``foldframe`` group (cached; ``refresh`` reloads)."""
    global _DISCOVERED
    if _DISCOVERED is not None and not refresh:
        return _DISCOVERED
    registry = PluginRegistry()
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = ep.dist.name if ep.dist is not None else "?"
        version = ep.dist.version if ep.dist is not None else ""
        try:
            module = ep.load()
            registry.add_module(module, dist, version)
        except Exception as exc:  # a broken third-party plugin must not take the host down
            registry.broken[ep.name] = f"{type(exc).__name__}: {exc}".splitlines()[0] + f" ({_where(exc)}from {dist})"
            registry.tracebacks[ep.name] = "".join(traceback.format_exception(exc))
    _DISCOVERED = registry
    return registry
