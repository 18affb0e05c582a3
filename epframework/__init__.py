"""epframework: elastoplastic models of amorphous solids from interchangeable plugins.

The user API (``docs/api.md``)::

    import epframework as ep
    r = ep.run("configs/picard2d.yaml", overrides={"lattice.shape": [32, 32]})
    r.summary()           # what `ep show --json` prints
    ds = r.to_xarray()    # named dimensions, coordinates, units

``import epframework`` is light: it loads no compiled code and no HDF5 library until a function
below is called. Plugin authors use :mod:`epframework.api` (the four interfaces).
"""
from __future__ import annotations

import sys
import types
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _dist_version
from typing import TYPE_CHECKING, Any

try:  # the installed distribution's version (set from git at install: pyproject's [tool.setuptools_scm])
    __version__ = _dist_version("epframework")
except PackageNotFoundError:  # pragma: no cover - a source tree on sys.path that was never installed
    __version__ = "0+unknown"
__all__ = ["run", "open", "sweep", "fss", "plot", "table", "Result", "__version__"]

if TYPE_CHECKING:  # pragma: no cover
    from .results import Result


def run(scene: Any, overrides: Any = None, output: Any = None, **kw: Any) -> Result:
    """Run a scene (a path, a YAML string or a dict) and return its :class:`~epframework.results.Result`.

    See :func:`epframework.results.run` for the keywords (``force``, ``progress``).
    """
    from .results import run as _run

    return _run(scene, overrides, output, **kw)


def open(path: Any) -> Result:  # noqa: A001 - ep.open mirrors xarray.open_dataset's spirit
    """Open a run file and return its :class:`~epframework.results.Result`."""
    from .results import open_run

    return open_run(path)


def plot(path: Any, out: Any, dpi: int = 150) -> list[str]:
    """Write the figure of a run file or a sweep directory to ``out`` (``.png``, ``.pdf``, ``.svg``); the paths
    written. See :func:`epframework.plotting.plot` (what ``ep plot`` does)."""
    from .plotting import plot as _plot

    return _plot(path, out, dpi=dpi)


def table(directory: Any, **kw: Any) -> dict[str, Any]:
    """The table of a sweep directory, whatever its protocol (what ``ep table DIR --json`` prints, with the
    runs of each row under ``"_runs"``). See :func:`epframework.tables.sweep_summary`."""
    from .tables import sweep_summary

    return sweep_summary(directory, **kw)


def _sweep(*args: Any, **kw: Any) -> list[Result]:
    from .results import sweep

    return sweep(*args, **kw)


def _fss(*args: Any, **kw: Any) -> dict[str, Any]:
    from .results import fss

    return fss(*args, **kw)


# ``ep.sweep`` and ``ep.fss`` are the modules epframework.sweep and epframework.fss made callable as
# epframework.results.sweep / .fss: the names cannot be functions of the package, or ``from epframework
# import sweep`` (how the core imports its module) would get the function
_ENTRY = {"epframework.sweep": _sweep, "epframework.fss": _fss}


class _CallableModule(types.ModuleType):
    """The modules ``epframework.sweep`` and ``epframework.fss``, callable as ``ep.sweep(...)`` and ``ep.fss(...)``."""

    def __call__(self, *args: Any, **kw: Any) -> Any:
        return _ENTRY[self.__name__](*args, **kw)


class _Package(types.ModuleType):
    """The package's module type: when the submodule ``epframework.sweep`` (or ``fss``) is imported it
    replaces the function ``ep.sweep`` as the package's attribute; it is then made callable as that
    function, so ``ep.sweep(...)`` and ``from epframework import sweep; sweep.run_sweep(...)`` both work."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in ("sweep", "fss") and isinstance(value, types.ModuleType) and value.__name__ in _ENTRY:
            value.__class__ = _CallableModule
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> Any:
    """Load ``Result``, ``sweep`` and ``fss`` lazily (``ep.Result``, ``ep.sweep(...)``, ``ep.fss(...)``)."""
    if name == "Result":
        from .results import Result

        return Result
    if name in ("sweep", "fss"):
        import importlib

        return importlib.import_module(f"{__name__}.{name}")  # made callable by _Package.__setattr__
    raise AttributeError(f"module 'epframework' has no attribute {name!r}")
