"""The plugin contract (pluggy hook specifications).

A plugin package exposes, in the entry-point group ``epframework.plugins``, a module (or object)
with functions marked ``@hookimpl``. The built-in plugins (package ``ep_plugins``) register through
the very same group. Example ``pyproject.toml`` of a third-party package::

    [project.entry-points."epframework.plugins"]
    mykernels = "mykernels.register"

and in ``mykernels/register.py``::

    from epframework.api import hookimpl
    from .kernel import MyKernel

    @hookimpl
    def ep_register_plugins():
        return [MyKernel]

Set ``EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD=1`` to load only the built-ins (reproducible runs, like
pytest's ``PYTEST_DISABLE_PLUGIN_AUTOLOAD``); ``EPFRAMEWORK_PLUGINS=mod1,mod2`` then registers
chosen modules explicitly.
"""
import pluggy

PROJECT = "epframework"
ENTRY_POINT_GROUP = "epframework.plugins"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def ep_register_plugins() -> list[type]:  # type: ignore[empty-body]  # a spec: pluggy never calls this body
    """Return the plugin classes this package provides.

    Each class derives from one of :class:`~epframework.interfaces.Kernel`,
    :class:`~epframework.interfaces.ActivationRule`, :class:`~epframework.interfaces.Driver`,
    :class:`~epframework.interfaces.Observable`, and has a nested ``Config`` (a
    :class:`~epframework.interfaces.PluginConfig`) whose ``name`` literal is the name used in
    scenes. Names are unique within a family.
    """
