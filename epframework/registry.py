"""Plugin discovery: pluggy over the ``epframework.plugins`` entry-point group."""
from __future__ import annotations

import importlib
import os
import sys
from dataclasses import dataclass
from importlib import metadata
from typing import TYPE_CHECKING, Any, Callable, Literal, cast, overload

import pluggy

from . import hookspecs
from .errors import PluginError
from .interfaces import FAMILIES, ActivationRule, Driver, Kernel, Observable, Plugin

if TYPE_CHECKING:  # pragma: no cover
    pass

DISABLE_ENV = "EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD"
EXPLICIT_ENV = "EPFRAMEWORK_PLUGINS"
BUILTIN_DIST = "epframework"


@dataclass(frozen=True)
class PluginInfo:
    """A registered plugin: its class, family, name and where it comes from."""
    cls: type[Plugin]
    family: str
    name: str
    source: str  # entry point / module that registered it
    distribution: str
    version: str


class Registry:
    """Plugin classes by family and name, with where each came from."""

    def __init__(self) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self._info: dict[str, dict[str, PluginInfo]] = {f: {} for f in FAMILIES}
        self._derived: dict[str, Any] = {}  # what is built from the plugins (the scene model), until one is added
        self._synced: list[Any] = []  # pluggy plugins whose classes are in _info
        self._origin: dict[int, tuple[str, str]] = {}  # id(plugin) -> (distribution, version)
        self.broken: dict[str, str] = {}  # third-party packages that failed to load -> the one-line reason

    # ------------------------------------------------------------------ registration
    def register_module(self, module: Any, source: str, distribution: str = "", version: str = "") -> None:
        """Register the hook implementations of ``module`` (a module or any object with ``@hookimpl``
        methods) and the classes they return."""
        if self.pm.is_registered(module):
            return
        self._origin[id(module)] = (distribution, version)
        self.pm.register(module, name=source)
        self._sync()

    def _sync(self) -> None:
        """Add the classes of every plugin registered on the pluggy manager since the last call, so that
        an object registered directly with ``registry.pm.register(obj)`` works like an entry point."""
        plugins = [p for p in self.pm.get_plugins() if not any(p is q for q in self._synced)]
        if not plugins:
            return
        self.pm.check_pending()
        for impl in self.pm.hook.ep_register_plugins.get_hookimpls():
            if not any(impl.plugin is p for p in plugins):
                continue
            source = self.pm.get_name(impl.plugin) or repr(impl.plugin)
            dist, version = self._origin.get(id(impl.plugin), ("", ""))
            for cls in cast(list[type], impl.function() or []):  # the hookspec's return type
                self.add(cls, source=source, distribution=dist or source, version=version)
        self._synced.extend(plugins)
        self._derived.clear()

    def add(self, cls: type, source: str = "<direct>", distribution: str = "", version: str = "") -> None:
        """Register one plugin class (its family from its base class, its name from its config)."""
        family = next((f for f, base in FAMILIES.items() if isinstance(cls, type) and issubclass(cls, base)), None)
        if family is None or not issubclass(cls, Plugin):  # (every family's base is a Plugin)
            raise PluginError(f"{source}: {cls!r} is not a Kernel, ActivationRule, Driver or Observable")
        try:
            name = cls.plugin_name()
        except (TypeError, AttributeError) as e:
            raise PluginError(f"{source}: {cls.__qualname__}: {e}") from None
        abstract = getattr(cls, "__abstractmethods__", None)
        if abstract:
            raise PluginError(f"{source}: {family} plugin {name!r} leaves abstract methods: {', '.join(sorted(abstract))}")
        have = self._info[family].get(name)
        if have is not None and have.cls is not cls:
            raise PluginError(
                f"duplicate {family} plugin name {name!r}: registered by {have.source} ({have.cls.__module__}."
                f"{have.cls.__qualname__}) and by {source} ({cls.__module__}.{cls.__qualname__})"
            )
        self._info[family][name] = PluginInfo(cls, family, name, source, distribution, version)
        self._derived.clear()

    def load_entry_points(self, autoload: bool | None = None) -> None:
        """Load the built-ins and (unless disabled by ``EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD``) every
        other package of the entry-point group; then the modules named in ``EPFRAMEWORK_PLUGINS``."""
        if autoload is None:
            autoload = not os.environ.get(DISABLE_ENV)
        for ep in metadata.entry_points(group=hookspecs.ENTRY_POINT_GROUP):
            dist = ep.dist.name if ep.dist is not None else ""
            if not autoload and dist != BUILTIN_DIST:
                continue
            try:
                module = ep.load()
            except Exception as e:  # a broken third-party plugin must say who it is, and block nothing else
                if dist == BUILTIN_DIST:
                    raise PluginError(f"entry point {ep.name} = {ep.value} ({dist}) failed to load: {e}") from e
                msg = (f"plugin package {dist or ep.value} (entry point {ep.name} = {ep.value}) failed to load and "
                       f"is left out: {type(e).__name__}: {' '.join(str(e).split())} (fix or uninstall it; "
                       f"{DISABLE_ENV}=1 loads the built-in plugins only)")
                self.broken[dist or ep.value] = msg
                print(f"epframework: {msg}", file=sys.stderr)
                continue
            version = ep.dist.version if ep.dist is not None else ""
            self.register_module(module, source=f"entry point {ep.name} ({dist})", distribution=dist, version=version)
        for modname in filter(None, (m.strip() for m in os.environ.get(EXPLICIT_ENV, "").split(","))):
            try:
                module = importlib.import_module(modname)
            except ImportError as e:
                raise PluginError(f"{EXPLICIT_ENV}: cannot import {modname!r}: {e}") from None
            self.register_module(module, source=f"module {modname}", distribution=modname)

    # ------------------------------------------------------------------ lookup
    # the family names the base class of what plugins, get and build return (for type checkers only)
    @overload
    def plugins(self, family: Literal["kernel"]) -> dict[str, type[Kernel]]:
        """The kernel plugin classes, by name."""
    @overload
    def plugins(self, family: Literal["rule"]) -> dict[str, type[ActivationRule]]:
        """The rule plugin classes, by name."""
    @overload
    def plugins(self, family: Literal["driver"]) -> dict[str, type[Driver]]:
        """The driver plugin classes, by name."""
    @overload
    def plugins(self, family: Literal["observable"]) -> dict[str, type[Observable]]:
        """The observable plugin classes, by name."""
    @overload
    def plugins(self, family: str) -> dict[str, type[Plugin]]:
        """The plugin classes, by name."""

    def plugins(self, family: str) -> dict[str, Any]:
        """The plugin classes of one family, by name."""
        self._sync()
        return {n: i.cls for n, i in sorted(self._info[family].items())}

    def infos(self) -> list[PluginInfo]:
        """Every registered plugin, family by family."""
        self._sync()
        return [i for f in FAMILIES for _, i in sorted(self._info[f].items())]

    def info(self, family: str, name: str) -> PluginInfo:
        """The registration of one plugin; a one-line error listing the available names if unknown."""
        self._sync()
        try:
            return self._info[family][name]
        except KeyError:
            avail = ", ".join(sorted(self._info[family])) or "none"
            broken = f" (left out, failed to load: {', '.join(sorted(self.broken))})" if self.broken else ""
            raise PluginError(f"unknown {family} plugin {name!r}; available: {avail}{broken}") from None

    @overload
    def get(self, family: Literal["kernel"], name: str) -> type[Kernel]:
        """The class of one kernel plugin."""
    @overload
    def get(self, family: Literal["rule"], name: str) -> type[ActivationRule]:
        """The class of one rule plugin."""
    @overload
    def get(self, family: Literal["driver"], name: str) -> type[Driver]:
        """The class of one driver plugin."""
    @overload
    def get(self, family: Literal["observable"], name: str) -> type[Observable]:
        """The class of one observable plugin."""
    @overload
    def get(self, family: str, name: str) -> type[Plugin]:
        """The class of one plugin."""

    def get(self, family: str, name: str) -> type[Plugin]:
        """The class of one plugin."""
        return self.info(family, name).cls

    @overload
    def build(self, family: Literal["kernel"], config: Any) -> Kernel:
        """A kernel plugin built from its config section."""
    @overload
    def build(self, family: Literal["rule"], config: Any) -> ActivationRule:
        """A rule plugin built from its config section."""
    @overload
    def build(self, family: Literal["driver"], config: Any) -> Driver:
        """A driver plugin built from its config section."""
    @overload
    def build(self, family: Literal["observable"], config: Any) -> Observable:
        """A observable plugin built from its config section."""
    @overload
    def build(self, family: str, config: Any) -> Plugin:
        """A plugin built from its config section."""

    def build(self, family: str, config: Any) -> Plugin:
        """Instantiate the plugin a validated config section names."""
        return self.get(family, config.name)(config)

    def derived(self, key: str, build: Callable[[Registry], Any]) -> Any:
        """``build(self)``, made once and kept until another plugin is registered (the scene model of
        :func:`epframework.config.scene_model` is kept here)."""
        self._sync()
        if key not in self._derived:
            self._derived[key] = build(self)
        return self._derived[key]


_REGISTRY: Registry | None = None


def get_registry(refresh: bool = False) -> Registry:
    """The process-wide registry, loaded from entry points on first use."""
    global _REGISTRY
    if _REGISTRY is None or refresh:
        reg = Registry()
        reg.load_entry_points()
        _REGISTRY = reg
    return _REGISTRY
