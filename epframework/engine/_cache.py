"""Numba's disk cache of the engine's own compiled functions, keyed by every engine source file.

Numba keys the cached machine code of an ``@njit(cache=True)`` function by its own source file only. The
engine's functions inline helpers of other engine modules (``inline="always"``, and LLVM inlines plain
calls), so an edit of ``propagator.py`` alone left, for example, ``local.py``'s compiled column pass
serving the old helper: silently stale code in an editable install. :func:`install` makes the cache
stamp of every function defined in ``epframework/engine`` include a digest of all the engine's source
files, so that any edit there recompiles every engine function on its next use (the generated scheme
loops are already named by such a digest: :mod:`epframework.engine.codegen`). Functions outside the
engine keep numba's own stamp.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

HERE = Path(__file__).resolve().parent


@lru_cache(maxsize=1)
def engine_digest() -> bytes:
    """SHA-256 of the engine's source files (their paths relative to the package and their bytes)."""
    h = hashlib.sha256()
    for p in sorted(HERE.rglob("*.py")):
        h.update(p.relative_to(HERE).as_posix().encode())
        h.update(p.read_bytes())
    return h.digest()


class EngineStamp:
    """Mixin of numba's source-file cache locators: an engine file's stamp also holds :func:`engine_digest`."""

    _py_file: str

    def get_source_stamp(self):
        """Numba's stamp of the function's file, with the engine's digest for a file of the engine."""
        stamp = super().get_source_stamp()  # type: ignore[misc]
        try:
            inside = Path(self._py_file).resolve().is_relative_to(HERE)
        except (OSError, ValueError):
            inside = False
        return (stamp, engine_digest()) if inside else stamp


def install() -> bool:
    """Put the engine-aware locators in front of numba's (once, before any engine module compiles);
    returns whether numba's cache layout was the one expected (if not, numba's own stamps stay)."""
    import numba.core.caching as nc

    impl = getattr(nc, "CacheImpl", None) or getattr(nc, "_CacheImpl", None)
    mixin = getattr(nc, "_SourceFileBackedLocatorMixin", None)
    classes = getattr(impl, "_locator_classes", None)
    if mixin is None or not isinstance(classes, list):
        return False
    for k, cls in enumerate(classes):
        if issubclass(cls, mixin) and not issubclass(cls, EngineStamp):
            classes[k] = type(f"Engine{cls.__name__.lstrip('_')}", (EngineStamp, cls), {"__module__": __name__})
    return True


INSTALLED = install()
