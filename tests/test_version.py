"""The version has one source: git (pyproject's ``[tool.setuptools_scm]``), read back from the installed
distribution's metadata; a run resumed by another commit says so and goes on."""
import json
import logging
import re
import tomllib
from importlib.metadata import version

import h5py
import pytest
from reliability_helpers import small_scene
from test_repository import ROOT, repo_files

import ep_plugins
import epframework
from epframework.config import validate_scene
from epframework.simulation import Simulation, resume_run


class Stop(BaseException):
    """Stands for a crash at a chosen avalanche."""


def stop_at(n):
    def progress(sim):
        if sim.state.counters["avalanches"] == n:
            raise Stop

    return progress


# a version written into a file of the distribution (epframework, its built-in plugins, the project files)
LITERAL = re.compile(r"""__version__\s*=\s*["']\d+\.\d|^version\s*[=:]\s*["']?\d+\.\d""", re.MULTILINE)


def test_version_is_the_installed_distributions():
    assert epframework.__version__ == version("epframework")
    assert ep_plugins.__version__ == epframework.__version__  # the built-ins ship in the same distribution


def test_the_version_is_written_nowhere():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert "fallback_version" in project["tool"]["setuptools_scm"]
    assert any(r.startswith("setuptools-scm") for r in project["build-system"]["requires"])
    examples = ROOT / "docs" / "examples"  # the example plugins are distributions of their own
    bad = [str(p.relative_to(ROOT)) for p in repo_files()
           if p.suffix in (".py", ".toml", ".cff") and examples not in p.parents and LITERAL.search(p.read_text())]
    assert not bad, f"a version written by hand in {bad}"


def test_resume_by_another_commit_warns_and_continues(tmp_path, caplog):
    """A run file records the version that wrote it; resuming it with a different one (here: a development
    version of another commit) is allowed, with a warning that names both versions."""
    p = tmp_path / "r.h5"
    with pytest.raises(Stop):
        Simulation(validate_scene(small_scene(p, avalanches=60))).run(progress=stop_at(30))
    other = "0.2.0.dev3+gabc1234"
    with h5py.File(p, "r+") as f:
        v = json.loads(f.attrs["versions"])
        assert v["epframework"] == epframework.__version__
        f.attrs["versions"] = json.dumps({**v, "epframework": other})
    with caplog.at_level(logging.WARNING, logger="epframework"):
        sim = resume_run(p)
    assert sim is not None and sim.state.counters["measured"] == 60
    warned = [r.getMessage() for r in caplog.records if "written with epframework" in r.getMessage()]
    assert len(warned) == 1 and other in warned[0] and epframework.__version__ in warned[0], warned
    with h5py.File(p) as f:
        assert bool(f.attrs["complete"])
