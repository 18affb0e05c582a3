"""Progress is shown by default where a person is watching (a terminal, a Jupyter kernel), not in batch."""
import sys
import types

import epframework as ep
from epframework import results

BASE = {"lattice": {"shape": [8, 8]}, "kernel": {"name": "eshelby"}, "rule": {"name": "picard"},
        "driver": {"name": "quasistatic", "avalanches": 30, "transient_strain": 0.0}}


def test_batch_is_not_watched(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    monkeypatch.delitem(sys.modules, "ipykernel", raising=False)
    assert not results.watched()


def test_a_jupyter_kernel_is_watched(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    shell = types.SimpleNamespace(kernel=object())
    monkeypatch.setitem(sys.modules, "IPython", types.SimpleNamespace(get_ipython=lambda: shell))
    monkeypatch.setitem(sys.modules, "ipykernel", types.ModuleType("ipykernel"))
    assert results.watched()


def test_default_progress_follows_the_watcher(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(results, "watched", lambda: True)
    ep.run(BASE, output=tmp_path / "a.h5")
    assert "aval" in capsys.readouterr().err  # tqdm's bar
    monkeypatch.setattr(results, "watched", lambda: False)
    ep.run(BASE, output=tmp_path / "b.h5")
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(results, "watched", lambda: True)
    ep.run(BASE, output=tmp_path / "c.h5", progress=False)
    assert capsys.readouterr().err == ""
