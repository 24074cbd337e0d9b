"""Finding plugins: the ``foldframe`` entry-point group, through pluggy.

The core never imports ``plugins/`` by name: the standard plugins are found
like any third-party one.  A plugin module that fails to import is recorded in
:attr:`PluginRegistry.broken` (name and one-line reason) and the others still work.

One hook registers every kind (``foldframe_register_plugins``); each class says its own
``kind``: forces, constraints and integrators.  The core's explicit
:class:`~foldframe.core.newmark.NewmarkIntegrator` (``"newmark"``) is in every registry,
discovered or built by hand, so the default spec always runs.

A module implementing a hook foldframe does not have is refused with a
:class:`~foldframe.errors.PluginError` naming its distribution and the hook (it is then one of
the broken plugins: ``foldframe plugins`` lists it).  A module of plugin API 1
(``foldframe_register_forces`` & co., :data:`~foldframe.core.hookspecs.API_1_HOOKS`) is
registered, with a :class:`~foldframe.errors.PluginDeprecationWarning` naming its distribution
and the new hook (kept in :attr:`PluginRegistry.deprecations`).
"""
from __future__ import annotations

import difflib
import importlib.metadata as metadata
import traceback
import warnings
from dataclasses import dataclass, field

import pluggy

from foldframe.core import hookspecs
from foldframe.errors import PluginDeprecationWarning, PluginError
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
    deprecations: list[str] = field(default_factory=list)
    """One line per registered module that uses a name of an older plugin API."""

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
        broken = (f"; failed to load: {', '.join(sorted(self.broken))} (foldframe plugins says why)"
                  if self.broken else "")
        raise PluginError(f"unknown {kind} plugin '{name}'; known: {', '.join(sorted(table)) or 'none'}{broken}")

    def add_module(self, module: object, distribution: str = "(registered)", version: str = "") -> None:
        """Register the plugin classes that ``module``'s ``foldframe_register_plugins`` returns
        (used by tests, too).  Each class goes to the table of its ``kind``.

        Raises PluginError, and registers nothing of ``module``, if it implements a hook foldframe
        does not have or implements one with the wrong arguments."""
        where = f"{distribution} (module {getattr(module, '__name__', module)!r})"
        if not self.plugin_manager.is_registered(module):
            try:
                self.plugin_manager.register(module)
            except pluggy.PluginValidationError as exc:
                raise PluginError(f"plugin {where}: " + "; ".join(str(exc).splitlines())) from exc
            self._refuse_unknown_hooks(module, where)
        impl = getattr(module, "foldframe_register_plugins", None)
        if impl is not None:
            for cls in impl():
                self._add(cls, distribution, version)
        for old, kind in hookspecs.API_1_HOOKS.items():
            impl = getattr(module, old, None)
            if impl is None:
                continue
            message = (f"plugin {where} implements {old}, the hook of plugin API 1; rename it "
                       f"foldframe_register_plugins (API {hookspecs.API_VERSION}): {old} stops working "
                       f"in the next release")
            self.deprecations.append(message)
            warnings.warn(message, PluginDeprecationWarning, stacklevel=2)
            for cls in impl():
                self._add(cls, distribution, version, expected_kind=kind)

    def _refuse_unknown_hooks(self, module: object, where: str) -> None:
        """pluggy's check that every hook implementation has a specification, for ``module``
        just registered; unregisters it and raises PluginError naming the hook if not."""
        try:
            self.plugin_manager.check_pending()
        except pluggy.PluginValidationError as exc:
            unknown = sorted(c.name for c in self.plugin_manager.get_hookcallers(module) or [] if not c.has_spec())
            self.plugin_manager.unregister(module)
            if not unknown:
                raise PluginError(f"plugin {where}: {exc}") from None
            known = sorted(n for n, caller in vars(self.plugin_manager.hook).items()
                           if not n.startswith("_") and caller.has_spec() and n not in hookspecs.API_1_HOOKS)
            close = difflib.get_close_matches(unknown[0], known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise PluginError(f"plugin {where} implements unknown hook {', '.join(map(repr, unknown))}{hint}; "
                              f"foldframe's hooks: {', '.join(known)}") from None

    def _add(self, cls: type, dist: str, version: str, expected_kind: str | None = None) -> None:
        kind = getattr(cls, "kind", None) if isinstance(cls, type) else None
        base = {"force": Force, "constraint": Constraint, "integrator": Integrator}.get(kind)
        if base is None or not issubclass(cls, base):
            raise PluginError(f"plugin from {dist}: {cls!r} is not a subclass of Force, Constraint or Integrator")
        if expected_kind is not None and kind != expected_kind:
            raise PluginError(f"plugin from {dist}: {cls.__name__} is a {kind}, returned by the hook of "
                              f"{expected_kind}s; return it from foldframe_register_plugins")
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
    pm.add_hookspecs(hookspecs.API1Hookspecs)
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
        except PluginError as exc:  # the message names the distribution and what is wrong
            registry.broken[ep.name] = str(exc)
            registry.tracebacks[ep.name] = "".join(traceback.format_exception(exc))
        except Exception as exc:  # a broken third-party plugin must not take the host down
            registry.broken[ep.name] = f"{type(exc).__name__}: {exc}".splitlines()[0] + f" ({_where(exc)}from {dist})"
            registry.tracebacks[ep.name] = "".join(traceback.format_exception(exc))
    _DISCOVERED = registry
    return registry
