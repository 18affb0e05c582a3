"""A third-party plugin package that fails to import is left out in one line naming it and the switch
that turns autoloading off; the built-in plugins and every command that does not need it still work."""
from types import SimpleNamespace

import pytest

from epframework import registry as reg_module
from epframework.errors import PluginError


class _Broken:
    name, value, group = "bad", "badplug", "epframework.plugins"
    dist = SimpleNamespace(name="badplug", version="0.0.1")

    def load(self):
        raise RuntimeError("this plugin is broken\non purpose")


@pytest.fixture
def with_broken(monkeypatch):
    real = reg_module.metadata.entry_points

    def entry_points(**kw):
        return [*real(**kw), _Broken()] if kw.get("group") == "epframework.plugins" else real(**kw)

    monkeypatch.setattr(reg_module.metadata, "entry_points", entry_points)
    monkeypatch.delenv(reg_module.DISABLE_ENV, raising=False)


def test_a_broken_plugin_is_left_out_in_one_line(with_broken, capsys):
    reg = reg_module.Registry()
    reg.load_entry_points()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "badplug" in err and reg_module.DISABLE_ENV in err and "on purpose" in err
    assert "picard" in reg.plugins("rule")  # the built-ins are there
    with pytest.raises(PluginError, match="left out, failed to load: badplug"):
        reg.info("rule", "bad_rule")


def test_autoload_off_does_not_even_try(with_broken, capsys, monkeypatch):
    monkeypatch.setenv(reg_module.DISABLE_ENV, "1")
    reg = reg_module.Registry()
    reg.load_entry_points()
    assert capsys.readouterr().err == "" and not reg.broken


def test_a_broken_builtin_still_stops(monkeypatch):
    class _BadBuiltin(_Broken):
        dist = SimpleNamespace(name=reg_module.BUILTIN_DIST, version="0")

    monkeypatch.setattr(reg_module.metadata, "entry_points", lambda **kw: [_BadBuiltin()])
    with pytest.raises(PluginError, match="failed to load"):
        reg_module.Registry().load_entry_points()
