"""Shared helpers of the engine's tests: the Eshelby kernel in Fourier space, one avalanche by hand, and
the two-process cache probe."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

from epframework.lattice import lattice_q2


def eshelby_gq(shape, kappa=1.0):
    """The 2D/3D Eshelby kernel in Fourier space (as ``kernel.eshelby``)."""
    q2s = lattice_q2(shape)
    if len(shape) == 2:
        qx2, qy2 = q2s
        num, q2 = 4.0 * qx2 * qy2, qx2 + qy2
    else:
        qx2, qy2, qz2 = q2s
        q2 = qx2 + qy2 + qz2
        num = 4.0 * qx2 * qy2 + qz2 * q2
    with np.errstate(invalid="ignore", divide="ignore"):
        g = -num / (q2 * q2)
    g.flat[0] = -kappa
    return g


def step(sim):
    """One load + avalanche by hand (what the run loop does, without observables): (load, event)."""
    load = sim.driver.load(sim.state, sim.rule)
    ev = sim.rule.relax(sim.state, sim.op, load)
    sim.state.counters["avalanches"] += 1
    return load, ev


def slow_dispatch_calls(sim, warm=30, n=50):
    """The calls to numba's ``Dispatcher._compile_for_args`` (its slow path, taken when the fast type match
    fails, ~1 ms a call) during ``n`` avalanches of ``sim`` after ``warm`` of warm-up: their functions' names."""
    from numba.core.dispatcher import Dispatcher

    for _ in range(warm):
        step(sim)
    calls = []
    orig = Dispatcher._compile_for_args

    def counting(self, *a, **kw):
        calls.append(self.py_func.__name__)
        return orig(self, *a, **kw)

    Dispatcher._compile_for_args = counting
    try:
        for _ in range(n):
            step(sim)
    finally:
        Dispatcher._compile_for_args = orig
    return calls


def cache_probe_twice(probe: str, tmp_path, files: bool = False):
    """Run the Python source ``probe`` (its argument: a fresh folder) in two fresh processes sharing one
    empty scheme cache (``EPFRAMEWORK_CACHE_DIR``); the JSON each prints on its last line, and (``files``)
    the cache's file names after each."""
    env = dict(os.environ, EPFRAMEWORK_CACHE_DIR=str(tmp_path / "cache"))
    stats, names = [], []
    for i in range(2):
        (tmp_path / f"run{i}").mkdir()
        r = subprocess.run([sys.executable, "-c", probe, str(tmp_path / f"run{i}")], capture_output=True, text=True,
                           env=env)
        assert r.returncode == 0, r.stderr
        stats.append(json.loads(r.stdout.strip().splitlines()[-1]))
        names.append(sorted(p.name for p in (tmp_path / "cache").rglob("*") if p.is_file()))
    return (stats, names) if files else stats


def run_scene(d):
    """Run a scene dict to its end (overwriting its output) and return the Simulation."""
    from epframework.config import validate_scene
    from epframework.simulation import Simulation

    sim = Simulation(validate_scene(d))
    sim.run(force=True)
    return sim


def stored_series(path, group, name):
    """The dataset ``observables/<group>/<name>`` of a run file, as an array."""
    import numpy as np

    from epframework.storage import read_run

    with read_run(path) as f:
        return np.asarray(f[f"observables/{group}/{name}"][()])
