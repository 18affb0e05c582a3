"""Plugin discovery through the entry-point group, as a third-party package would do it."""
import os
import subprocess
import sys

import pytest

from epframework.config import scene_model
from epframework.errors import PluginError
from epframework.registry import Registry

FAKE = '''
from typing import Literal
import numpy as np
from epframework.api import FourierKernel, PluginConfig, hookimpl

class FlatConfig(PluginConfig):
    name: Literal["flat_test"] = "flat_test"
    kappa: float = 1.0

class Flat(FourierKernel):
    """A test kernel: G_q = -kappa for every q (purely local relaxation)."""
    Config = FlatConfig
    def fourier(self, shape, rng):
        return np.full(shape, -self.config.kappa)

@hookimpl
def ep_register_plugins():
    return [Flat]
'''


@pytest.fixture
def fake_dist(tmp_path, monkeypatch):
    """A third-party distribution on sys.path: a module plus dist-info with the entry point."""
    (tmp_path / "fake_ep_plugin.py").write_text(FAKE)
    info = tmp_path / "fake_ep_plugin-0.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-ep-plugin\nVersion: 0.3\n")
    (info / "entry_points.txt").write_text("[epframework.plugins]\nflat = fake_ep_plugin\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_third_party_plugin_found_and_usable(fake_dist, tmp_path):
    reg = Registry()
    reg.load_entry_points(autoload=True)
    info = reg.info("kernel", "flat_test")
    assert info.distribution == "fake-ep-plugin" and info.version == "0.3"
    assert "eshelby" in reg.plugins("kernel")  # built-ins are there too
    # usable in a scene and in a run
    from conftest import picard_scene

    from epframework.simulation import Simulation

    data = picard_scene(shape=(8, 8), avalanches=50, transient=0.0, kernel={"name": "flat_test", "kappa": 1.0},
                        path=tmp_path / "flat.h5")
    scene = scene_model(reg).model_validate(data)
    sim = Simulation(scene, registry=reg)
    sim.run()
    assert sim.state.counters["measured"] == 50
    assert sim.versions()["plugins"]["kernel.flat_test"]["distribution"] == "fake-ep-plugin"


def test_autoload_can_be_disabled(fake_dist):
    reg = Registry()
    reg.load_entry_points(autoload=False)
    assert "flat_test" not in reg.plugins("kernel")
    assert "eshelby" in reg.plugins("kernel")


@pytest.mark.slow
def test_env_var_disables_autoload_in_cli(fake_dist):
    env = dict(os.environ, PYTHONPATH=str(fake_dist) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", None)
    out = subprocess.run([sys.executable, "-m", "epframework.cli", "plugins"], env=env, capture_output=True, text=True)
    assert "flat_test" in out.stdout, out.stderr
    env["EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD"] = "1"
    out = subprocess.run([sys.executable, "-m", "epframework.cli", "plugins"], env=env, capture_output=True, text=True)
    assert "flat_test" not in out.stdout and "eshelby" in out.stdout


def test_duplicate_and_unknown_names(fake_dist):
    import fake_ep_plugin

    reg = Registry()
    reg.load_entry_points(autoload=False)

    class Other(fake_ep_plugin.Flat):
        pass

    reg.add(fake_ep_plugin.Flat, source="a")
    with pytest.raises(PluginError, match="duplicate kernel plugin name 'flat_test'"):
        reg.add(Other, source="b")
    with pytest.raises(PluginError, match=r"unknown rule plugin 'nope'; available: (\w+, )*picard(, |$)"):
        reg.get("rule", "nope")


def test_abstract_plugin_is_refused():
    from typing import Literal

    from epframework.api import Kernel, PluginConfig

    class C(PluginConfig):
        name: Literal["half"] = "half"

    class Half(Kernel):
        Config = C

    with pytest.raises(PluginError, match="abstract methods: operator"):
        Registry().add(Half)
