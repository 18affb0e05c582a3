"""The installed example package: found through its entry point, its scene runs from the command line,
a failing site releases a fraction of its stress between fraction_min and fraction_max."""
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

HERE = Path(__file__).resolve().parent.parent


def test_found_through_its_entry_point():
    from epframework.registry import Registry

    reg = Registry()
    reg.load_entry_points(autoload=True)
    assert reg.info("rule", "random_drop").distribution == "ep-random-drop"


def test_one_failure_releases_a_fraction_in_range():
    import yaml

    from epframework.api import Load
    from epframework.config import validate_scene
    from epframework.simulation import Simulation

    d = yaml.safe_load((HERE / "scene.yaml").read_text())
    d["lattice"]["shape"] = [8, 8]
    d["rule"].update(fraction_min=0.3, fraction_max=0.6)
    sim = Simulation(validate_scene(d))
    sim.build()
    s = sim.state
    for i in range(20):
        s["threshold"][:] = 1e9
        before = float(s["sigma"][i])
        ev = sim.rule.relax(s, sim.op, Load(amount=0.0, trigger=i, steady=True, x_min=0.0))
        f = ev.extra["plastic_strain"] / before
        assert ev.size == 1 and 0.3 <= f <= 0.6
        assert abs(s["sigma"][i] - (1 - f) * before) < 1e-12  # G_ii = −1: lands at (1 − f) Σ_i


def test_the_scene_runs(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD"}
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "run", str(HERE / "scene.yaml"), "--set",
                        "driver.avalanches=300", "-o", str(tmp_path / "r.h5")], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "r.h5") as f:
        sigma, thr = f["checkpoint/state/sigma"][()], f["checkpoint/state/threshold"][()]
        assert f["observables/avalanches/plastic_strain"].shape == (300,)
    assert np.all(np.abs(sigma) < thr)
