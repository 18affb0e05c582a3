"""Numba's disk cache of the engine is keyed by every engine source file (epframework/engine/_cache.py): an
edit of one engine module recompiles the functions of the others that inline it, instead of serving their
stale machine code."""
import importlib
import pkgutil
import shutil

from numba.core.dispatcher import Dispatcher

import epframework.engine as engine
from epframework.engine import _cache


def engine_dispatchers():
    for m in pkgutil.walk_packages(engine.__path__, "epframework.engine."):
        mod = importlib.import_module(m.name)
        for name, obj in vars(mod).items():
            if isinstance(obj, Dispatcher) and obj.__module__ == mod.__name__ and obj._cache is not None \
                    and hasattr(obj._cache, "_impl"):
                yield f"{m.name}.{name}", obj


def test_every_cached_engine_function_is_stamped_with_the_engine_digest():
    assert _cache.INSTALLED
    found = dict(engine_dispatchers())
    assert "epframework.engine.local.add_columns" in found and "epframework.engine.propagator.add_column" in found
    bad = [n for n, d in found.items() if not isinstance(d._cache._impl.locator, _cache.EngineStamp)
           or d._cache._impl.locator.get_source_stamp()[1] != _cache.engine_digest()]
    assert not bad, bad


def test_functions_outside_the_engine_keep_numbas_stamp():
    from ep_plugins import _walker_loops

    d = next(v for v in vars(_walker_loops).values() if isinstance(v, Dispatcher) and v._cache is not None
             and hasattr(v._cache, "_impl") and v.py_func.__module__ == _walker_loops.__name__)
    stamp = d._cache._impl.locator.get_source_stamp()
    assert not (isinstance(stamp, tuple) and len(stamp) == 2 and stamp[1] == _cache.engine_digest())


def test_the_digest_changes_with_any_byte_of_any_engine_source(tmp_path, monkeypatch):
    copy = tmp_path / "engine"
    shutil.copytree(_cache.HERE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(_cache, "HERE", copy)
    _cache.engine_digest.cache_clear()
    try:
        d0 = _cache.engine_digest()
        p = copy / "schemes" / "event_template.py"
        p.write_bytes(p.read_bytes() + b" ")
        _cache.engine_digest.cache_clear()
        assert _cache.engine_digest() != d0
    finally:
        _cache.engine_digest.cache_clear()
